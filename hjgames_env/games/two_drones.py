"""Case 4: two near-hover quadrotors crossing paths (paper §IV-D), state (px, py, pz, vx, vy, vz) each.

Player 2 flies in a frame mirrored in x and y: its global position is (Rx - px2, Ry - py2, pz2).
"""

from __future__ import annotations

import dataclasses
from typing import ClassVar

from .core import Array, Box, norm, per_player, per_player_reach, stack_last
from .presets import SolverPreset
from .separation import (separation_collision_margin, separation_constraint, separation_interaction_class,
                         separation_penalty)
from .validation import check_parameters
from .vehicles import GRAVITY, drone_dynamics, drone_effort, drone_optimal_control, drone_reach


@dataclasses.dataclass(frozen=True)
class TwoDrones:
    """p' = v, vx' = g tan theta, vy' = -g tan phi, vz' = thrust - g; |theta|, |phi| <= 0.05, thrust in [7.81, 11.81].

    l_i = k tan^2 theta + k tan^2 phi + (thrust - g)^2 + b S(gamma (eta - s)),
    s = ||(Rx - px2 - px1, Ry - py2 - py1, pz2 - pz1)||; g_i = -mu (px_i + py_i) + pz_i^2 + |v_i|^2.
    """

    offset_x: float = 5.0  # Rx
    offset_y: float = 5.0  # Ry
    threshold: float = 0.9
    tilt_weight: float = 100.0
    penalty_weight: float = 1e4
    penalty_slope: float = 5.0
    progress_weight: float = 1e-6
    horizon: float = 4.0
    control_low: tuple[float, ...] = (-0.05, -0.05, GRAVITY - 2.0)
    control_high: tuple[float, ...] = (0.05, 0.05, GRAVITY + 2.0)

    name: ClassVar[str] = "two_drones"
    #: Interaction classes (the side of passage at the closest approach), indexed as interaction_class returns them.
    interaction_classes: ClassVar[tuple[str, ...]] = ("player_1 passes above", "player_1 passes below")
    #: Class k of this game is class swapped_classes[k] of the players-exchanged game (an order or a side
    #: between the players flips when they trade places).
    swapped_classes: ClassVar[tuple[int, ...]] = (1, 0)
    interaction_axis: ClassVar[int] = 2  # the relative-position component whose sign decides the class
    player_state_names: ClassVar[tuple[str, ...]] = ("px", "py", "pz", "vx", "vy", "vz")
    control_names: ClassVar[tuple[str, ...]] = ("pitch", "roll", "thrust")
    symmetric: ClassVar[bool] = True
    costate_reference: ClassVar[float] = 20.0  # costate norm beyond which the relative costate loss counts relative
    # training settings changed from the methods' defaults ({method: {field: value}}): EL's level range z
    learning_presets: ClassVar[dict[str, dict]] = {"el": {"level_low": -2e-4, "level_high": 300.0}}
    bvp_preset: ClassVar[SolverPreset] = SolverPreset(
        guess_levels=(1, 1, 3),
        # uncapped, a bad guess can grow the screening mesh to the full max_nodes (several GB, CPU-minutes)
        coarse_max_nodes=1000,
        # two passing classes of nine guesses each are too coarse to find the cheapest equilibrium by
        every_guess=True,
        # where one drone starts below the other, every constant-thrust rollout that lifts it over collides, yet the
        # equilibrium passing over can be the cheapest: each side is searched until it has a collision-free one
        skip_within_class=True,
    )

    def __post_init__(self) -> None:
        check_parameters(self, positive=("threshold", "tilt_weight", "penalty_slope"), nonnegative=("penalty_weight", "progress_weight"))

    @property
    def domains(self) -> dict[str, Box]:
        gt = Box((0.0, 0.0, -0.1, 2.0, 2.0, 0.0), (1.0, 1.0, 0.1, 4.0, 4.0, 0.1))
        hj = Box((0.0, 0.0, -1.8, 0.3, 0.3, -1.8), (15.5, 15.5, 2.0, 4.5, 4.5, 1.8))
        return {"gt": Box.product(gt, gt), "hj": Box.product(hj, hj)}

    def global_positions(self, x: Array) -> tuple[Array, Array]:
        """Both drones' positions in player 1's frame, p1 and (Rx - px2, Ry - py2, pz2): ``(..., 12) -> ((..., 3), (..., 3))``."""
        second = stack_last([self.offset_x - x[..., 6], self.offset_y - x[..., 7], x[..., 8]])
        return x[..., 0:3], second

    def relative_position(self, x: Array) -> Array:
        """Drone 2's position relative to drone 1's in drone 1's frame: ``(..., 12) -> (..., 3)``."""
        first, second = self.global_positions(x)
        return second - first

    def separation(self, x: Array) -> Array:
        """||(Rx - px2 - px1, Ry - py2 - py1, pz2 - pz1)||: ``(..., 12) -> (...)``."""
        return norm(self.relative_position(x))

    penalty = separation_penalty
    constraint = separation_constraint
    collision_margin = separation_collision_margin
    interaction_class = separation_interaction_class
    optimal_control = drone_optimal_control

    def dynamics(self, x: Array, u: Array) -> Array:
        return per_player(drone_dynamics, x, u)

    def reach(self, box: Box) -> Box:
        """A box holding every state reached within the horizon from ``box`` (:func:`~.vehicles.drone_reach`)."""
        return per_player_reach(drone_reach, self, box)

    def control_cost(self, u: Array) -> Array:
        return drone_effort(u, self.tilt_weight)

    def terminal_cost(self, x: Array) -> Array:
        px, py, pz = x[..., 0::6], x[..., 1::6], x[..., 2::6]
        vx, vy, vz = x[..., 3::6], x[..., 4::6], x[..., 5::6]
        return -self.progress_weight * (px + py) + pz**2 + vx**2 + vy**2 + vz**2

    def swapped(self) -> "TwoDrones":
        return self
