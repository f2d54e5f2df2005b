"""Case 3: a double lane change of two unicycle cars driving the same way (paper §IV-C).

Player 1 starts in the lower lane and targets py = 6 m, player 2 the reverse (targets 2 m). Asymmetric:
:meth:`LaneChange.swapped` exchanges the targets and boxes.
"""

from __future__ import annotations

import dataclasses
import math
from typing import ClassVar

from .core import Array, Box, as_array_like, namespace, norm, per_player, per_player_reach
from .presets import SolverPreset
from .separation import (separation_collision_margin, separation_constraint, separation_interaction_class,
                         separation_penalty)
from .validation import check_parameters
from .vehicles import unicycle_dynamics, unicycle_effort, unicycle_optimal_control, unicycle_reach


@dataclasses.dataclass(frozen=True)
class LaneChange:
    """Unicycles as in the narrow road; collision ||(px2 - px1, py2 - py1)|| < eta (eta = 2.5 m, authors' code).

    l_i = a_i^2 + k omega_i^2 + b S(gamma c(x)); g_i = -mu px_i + (py_i - target_i)^2 + (v_i - v_target)^2
    + kappa psi_i^2.
    """

    threshold: float = 2.5
    turn_weight: float = 100.0
    heading_weight: float = 100.0  # kappa
    penalty_weight: float = 1e4
    penalty_slope: float = 5.0
    progress_weight: float = 1e-6
    target_speed: float = 18.0
    target_lanes: tuple[float, float] = (6.0, 2.0)
    start_lanes: tuple[tuple[float, float], tuple[float, float]] = ((1.25, 2.75), (5.25, 6.75))
    hj_lanes: tuple[tuple[float, float, float, float], ...] = ((0.0, 6.0, -0.15, 0.13), (2.0, 8.0, -0.13, 0.15))
    horizon: float = 4.0
    control_low: tuple[float, ...] = (-5.0, -1.0)
    control_high: tuple[float, ...] = (10.0, 1.0)

    name: ClassVar[str] = "lane_change"
    #: Interaction classes (the side of passage at the closest approach), indexed as interaction_class returns them.
    interaction_classes: ClassVar[tuple[str, ...]] = ("player_1 ahead", "player_0 ahead")
    #: Class k of this game is class swapped_classes[k] of the players-exchanged game (an order or a side
    #: between the players flips when they trade places).
    swapped_classes: ClassVar[tuple[int, ...]] = (1, 0)
    interaction_axis: ClassVar[int] = 0  # the relative-position component whose sign decides the class
    player_state_names: ClassVar[tuple[str, ...]] = ("px", "py", "psi", "v")
    control_names: ClassVar[tuple[str, ...]] = ("acceleration", "turn_rate")
    symmetric: ClassVar[bool] = False
    costate_reference: ClassVar[float] = 20.0  # |p_v| beyond which a = -p_v / 2 saturates (relative costate loss)
    # training settings changed from the methods' defaults ({method: {field: value}}): EL's level range z
    learning_presets: ClassVar[dict[str, dict]] = {"el": {"level_low": -9.5e-5, "level_high": 400.0}}
    bvp_preset: ClassVar[SolverPreset] = SolverPreset(guess_levels=(3, 3), coarse_max_nodes=200)

    def __post_init__(self) -> None:
        check_parameters(self, positive=("threshold", "turn_weight", "penalty_slope"),
                         nonnegative=("penalty_weight", "progress_weight", "heading_weight"))

    @property
    def domains(self) -> dict[str, Box]:
        heading = math.pi / 180
        gt = [Box((0.0, lane[0], -heading, 18.0), (3.0, lane[1], heading, 25.0)) for lane in self.start_lanes]
        hj = [Box((0.0, lo_y, lo_psi, 17.0), (95.0, hi_y, hi_psi, 26.0)) for lo_y, hi_y, lo_psi, hi_psi in self.hj_lanes]
        return {"gt": Box.product(*gt), "hj": Box.product(*hj)}

    def relative_position(self, x: Array) -> Array:
        """(px2 - px1, py2 - py1): ``(..., 8) -> (..., 2)``."""
        return namespace(x).stack([x[..., 4] - x[..., 0], x[..., 5] - x[..., 1]], axis=-1)

    def separation(self, x: Array) -> Array:
        """||(px2 - px1, py2 - py1)||: ``(..., 8) -> (...)``."""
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
        px, py, heading, speed = x[..., 0::4], x[..., 1::4], x[..., 2::4], x[..., 3::4]
        target = as_array_like(self.target_lanes, x)
        return (
            -self.progress_weight * px
            + (py - target) ** 2
            + (speed - self.target_speed) ** 2
            + self.heading_weight * heading**2
        )

    def swapped(self) -> "LaneChange":
        return dataclasses.replace(
            self,
            target_lanes=self.target_lanes[::-1],
            start_lanes=self.start_lanes[::-1],
            hj_lanes=self.hj_lanes[::-1],
        )
