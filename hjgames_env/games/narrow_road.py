"""Case 2: two unicycle cars meeting head-on on a narrow road (paper §IV-B), state (px, py, psi, v) each.

Player 2 drives in a frame mirrored along the road: its global position is (R - px2, py2).
"""

from __future__ import annotations

import dataclasses
import math
from typing import ClassVar

from .core import Array, Box, norm, per_player, per_player_reach, stack_last
from .presets import SolverPreset
from .separation import (separation_collision_margin, separation_constraint, separation_interaction_class,
                         separation_penalty)
from .validation import check_parameters
from .vehicles import unicycle_dynamics, unicycle_effort, unicycle_optimal_control, unicycle_reach


@dataclasses.dataclass(frozen=True)
class NarrowRoad:
    """Unicycles px' = v cos psi, py' = v sin psi, psi' = omega, v' = a; a in [-5, 10], omega in [-1, 1].

    l_i = a_i^2 + k omega_i^2 + b S(gamma c(x)), c = eta - ||(R - px2 - px1, py2 - py1)||;
    g_i = -mu px_i + (v_i - v_target)^2 + (py_i - py_target)^2.
    """

    road_length: float = 70.0  # R
    threshold: float = 1.5  # eta
    turn_weight: float = 100.0  # k
    penalty_weight: float = 1e4
    penalty_slope: float = 5.0
    progress_weight: float = 1e-6
    target_speed: float = 18.0
    target_lateral: float = 3.0
    horizon: float = 3.0
    control_low: tuple[float, ...] = (-5.0, -1.0)
    control_high: tuple[float, ...] = (10.0, 1.0)

    name: ClassVar[str] = "narrow_road"
    #: Interaction classes (the side of passage at the closest approach), indexed as interaction_class returns them.
    interaction_classes: ClassVar[tuple[str, ...]] = ("player_1 passes at greater y", "player_1 passes at smaller y")
    #: Class k of this game is class swapped_classes[k] of the players-exchanged game (an order or a side
    #: between the players flips when they trade places).
    swapped_classes: ClassVar[tuple[int, ...]] = (1, 0)
    interaction_axis: ClassVar[int] = 1  # the relative-position component whose sign decides the class
    player_state_names: ClassVar[tuple[str, ...]] = ("px", "py", "psi", "v")
    control_names: ClassVar[tuple[str, ...]] = ("acceleration", "turn_rate")
    symmetric: ClassVar[bool] = True
    costate_reference: ClassVar[float] = 20.0  # |p_v| beyond which a = -p_v / 2 saturates (relative costate loss)
    # training settings changed from the methods' defaults ({method: {field: value}}): EL's level range z
    learning_presets: ClassVar[dict[str, dict]] = {"el": {"level_low": -9e-5}}
    # some cheapest equilibria need over 1,000 nodes even at the screening tolerance
    bvp_preset: ClassVar[SolverPreset] = SolverPreset(guess_levels=(3, 3), coarse_max_nodes=1500)

    def __post_init__(self) -> None:
        check_parameters(self, positive=("road_length", "threshold", "turn_weight", "penalty_slope"),
                         nonnegative=("penalty_weight", "progress_weight"))

    @property
    def domains(self) -> dict[str, Box]:
        heading = math.pi / 180
        gt = Box((15.0, 2.25, -heading, 18.0), (20.0, 3.75, heading, 25.0))
        hj = Box((15.0, 0.0, -0.15, 18.0), (90.0, 6.0, 0.18, 25.0))
        return {"gt": Box.product(gt, gt), "hj": Box.product(hj, hj)}

    def global_positions(self, x: Array) -> tuple[Array, Array]:
        """Both cars' positions in player 1's road frame, (px1, py1) and (R - px2, py2): ``(..., 8) -> ((..., 2), (..., 2))``."""
        second = stack_last([self.road_length - x[..., 4], x[..., 5]])
        return x[..., 0:2], second

    def relative_position(self, x: Array) -> Array:
        """Player 2's position relative to player 1's in player 1's road frame: ``(..., 8) -> (..., 2)``."""
        first, second = self.global_positions(x)
        return second - first

    def separation(self, x: Array) -> Array:
        """||(R - px2 - px1, py2 - py1)||: ``(..., 8) -> (...)``."""
        return norm(self.relative_position(x))

    penalty = separation_penalty
    constraint = separation_constraint
    collision_margin = separation_collision_margin
    interaction_class = separation_interaction_class
    optimal_control = unicycle_optimal_control

    def dynamics(self, x: Array, u: Array) -> Array:
        return per_player(unicycle_dynamics, x, u)

    def reach(self, box: Box) -> Box:
        """A box holding every state reached within the horizon from ``box`` (:func:`~.vehicles.unicycle_reach`)."""
        return per_player_reach(unicycle_reach, self, box)

    def control_cost(self, u: Array) -> Array:
        return unicycle_effort(u, self.turn_weight)

    def terminal_cost(self, x: Array) -> Array:
        px, py, speed = x[..., 0::4], x[..., 1::4], x[..., 3::4]
        return (
            -self.progress_weight * px
            + (speed - self.target_speed) ** 2
            + (py - self.target_lateral) ** 2
        )

    def swapped(self) -> "NarrowRoad":
        return self
