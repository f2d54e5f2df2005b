"""Case 1: two cars crossing an uncontrolled intersection (paper §IV-A), state (d1, v1, d2, v2)."""

from __future__ import annotations

import dataclasses
import functools
from typing import ClassVar

import numpy as np

from .core import (Array, Box, as_array_like, clipped_exp, clipped_exp_times, namespace, per_player,
                   per_player_reach, reversed_axes)
from .presets import SolverPreset
from .validation import check_parameters
from .vehicles import (acceleration_control, acceleration_effort, both_players, double_integrator_dynamics,
                       double_integrator_reach)

#: Player types and their collision-box factor theta (paper: aggressive 1, non-aggressive 5).
TYPE_FACTORS = {"a": 1.0, "na": 5.0}

#: The four type pairs (theta_1, theta_2); pair index = 2 * type_1 + type_2 (a = 0, na = 1).
TYPE_PAIRS = (("a", "a"), ("a", "na"), ("na", "a"), ("na", "na"))


def _check_types(types: tuple[str, str]) -> tuple[str, str]:
    types = tuple(types)
    if len(types) != 2 or any(kind not in TYPE_FACTORS for kind in types):
        raise ValueError(f"types must be two of {sorted(TYPE_FACTORS)}, got {types!r}")
    return types


@dataclasses.dataclass(frozen=True)
class Intersection:
    """Uncontrolled intersection: d_i' = v_i, v_i' = u_i, u_i in [-5, 10] m/s^2.

    Running cost l_i = u_i^2 + b sigma(d_i, theta_i) sigma(d_j, 1) (``penalty_boxes="paper"``, the paper's text) or
    u_i^2 + b sigma(d_1, theta_1) sigma(d_2, theta_2) for both players (``"shared"``, the authors' code); terminal
    cost g_i = -mu d_i(T) + (v_i(T) - v_target)^2; sigma(d, theta) = S(gamma (d - R/2 + theta W/2)) *
    S(-gamma (d - (R + W)/2 - L)), S the logistic function.
    """

    types: tuple[str, str] = ("a", "a")
    road_length: float = 70.0  # R
    car_length: float = 3.0  # L
    car_width: float = 1.5  # W
    penalty_weight: float = 1e4  # b
    penalty_slope: float = 5.0  # gamma
    progress_weight: float = 1e-6  # mu
    target_speed: float = 18.0
    horizon: float = 3.0
    control_low: tuple[float, ...] = (-5.0,)
    control_high: tuple[float, ...] = (10.0,)
    penalty_boxes: str = "paper"  # "paper": own box grows with own type, the other's is aggressive; "shared"

    name: ClassVar[str] = "intersection"
    #: Interaction classes of an equilibrium (who passes first), indexed as :meth:`interaction_class` returns them.
    interaction_classes: ClassVar[tuple[str, ...]] = ("player_0 first", "player_1 first")
    #: Class k of this game is class swapped_classes[k] of the players-exchanged game (an order or a side
    #: between the players flips when they trade places).
    swapped_classes: ClassVar[tuple[int, ...]] = (1, 0)
    player_state_names: ClassVar[tuple[str, ...]] = ("d", "v")
    control_names: ClassVar[tuple[str, ...]] = ("acceleration",)
    costate_reference: ClassVar[float] = 20.0  # |p_v| beyond which u = -p_v / 2 saturates (relative costate loss)
    # training settings changed from the methods' defaults ({method: {field: value}}): EL's level range z
    learning_presets: ClassVar[dict[str, dict]] = {"el": {"level_low": -1.05e-4, "level_high": 300.0}}
    bvp_preset: ClassVar[SolverPreset] = SolverPreset(
        guess_levels=(6,),
        initial_nodes=32,  # converges in fewer mesh refinements than 16
        coarse_max_nodes=200,
        # the merged classes hold up to 18 guesses, and a cheapest class can converge only at its 6th
        class_tries=8,
        # a grazing equilibrium can be the cheapest: the non-aggressive player's larger penalty box makes
        # yielding costly, so colliding rollouts are searched too
        search_colliding=True,
        # colliding and collision-free rollouts of one passing order mostly reach the same equilibria
        pattern_classes=True,
    )

    def __post_init__(self) -> None:
        object.__setattr__(self, "types", _check_types(self.types))
        if self.penalty_boxes not in ("paper", "shared"):
            raise ValueError(f"penalty_boxes must be 'paper' or 'shared', got {self.penalty_boxes!r}")
        check_parameters(self, positive=("road_length", "car_length", "car_width", "penalty_slope"),
                         nonnegative=("penalty_weight", "progress_weight"))

    @property
    def penalty_factors(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """Box factors of each player's penalty: ((theta of d_1, theta of d_2) for player 1, the same for player 2)."""
        theta1, theta2 = self.type_factors
        if self.penalty_boxes == "shared":
            return (theta1, theta2), (theta1, theta2)
        return (theta1, 1.0), (1.0, theta2)

    @property
    def type_factors(self) -> tuple[float, float]:
        return TYPE_FACTORS[self.types[0]], TYPE_FACTORS[self.types[1]]

    @property
    def symmetric(self) -> bool:
        return self.types[0] == self.types[1]

    @property
    def domains(self) -> dict[str, Box]:
        box = lambda d, v: Box((d[0], v[0], d[0], v[0]), (d[1], v[1], d[1], v[1]))  # noqa: E731
        return {"gt": box((15, 20), (18, 25)), "xp": box((15, 30), (18, 25)), "hj": box((15, 105), (15, 32))}

    def box_edges(self, type_factor: float) -> tuple[float, float]:
        """Collision interval [R/2 - theta W/2, (R + W)/2 + L] of a car's position for factor theta."""
        return (
            self.road_length / 2 - type_factor * self.car_width / 2,
            (self.road_length + self.car_width) / 2 + self.car_length,
        )

    def _inside(self, position: Array, type_factor: float) -> Array:
        """Signed depth inside the interval (positive inside)."""
        return _depth(position, *self.box_edges(type_factor))

    def dynamics(self, x: Array, u: Array) -> Array:
        return per_player(double_integrator_dynamics, x, u)

    def reach(self, box: Box) -> Box:
        """A box holding every state reached within the horizon from ``box`` (``vehicles.double_integrator_reach``)."""
        return per_player_reach(double_integrator_reach, self, box)

    def control_cost(self, u: Array) -> Array:
        return acceleration_effort(u)

    @functools.cached_property
    def _penalty_edges(self) -> tuple[float, np.ndarray, float]:
        """gamma x the least lower box edge of the penalty's soft boxes; the factors exp(gamma (lower - least)) >= 1
        of each player's box on each car, ``(2, 2)`` [player, car] with :attr:`penalty_factors`; gamma x the common
        upper edge."""
        lower = self.penalty_slope * np.array([[self.box_edges(theta)[0] for theta in thetas]
                                               for thetas in self.penalty_factors])
        least = float(lower.min())
        return least, np.exp(lower - least), self.penalty_slope * self.box_edges(1.0)[1]

    def penalty(self, x: Array) -> Array:
        # b sigma(d1, .) sigma(d2, .) for each player with its penalty_factors: sigma(d) = S(gamma (d - lower))
        # S(gamma (upper - d)) with S(z) = 1 / (1 + exp(-z)), so each player's penalty is b over the product of its
        # two boxes' (1 + exp)(1 + exp) denominators. The boxes' lower edges differ by constants, so each car needs
        # two exponentials (clipped_exp_times); the arrays run car-first, so every operation is one loop over the
        # batch.
        least, factors, upper = self._penalty_edges
        scaled = self.penalty_slope * reversed_axes(x[..., 0::2])  # (2, ...): gamma d of each car
        factors = as_array_like(factors, x).reshape((2, 2) + (1,) * (scaled.ndim - 1))
        lower = 1.0 + clipped_exp_times(least - scaled, factors)  # (2, 2, ...) [player, car, ...]
        denominator = lower * (1.0 + clipped_exp(scaled - upper))  # 1 / sigma(d), car by car
        return reversed_axes(self.penalty_weight / (denominator[:, 0] * denominator[:, 1]))

    @functools.cached_property
    def _aggressive_box(self) -> tuple[float, float]:
        return self.box_edges(1.0)

    def collision_margin(self, x: Array) -> Array:
        # Physical collision: both cars inside the aggressive (theta = 1) box at once.
        depth = _depth(x[..., 0::2], *self._aggressive_box)  # (..., 2): each car's depth in the box
        return -namespace(x).minimum(depth[..., 0], depth[..., 1])

    def terminal_cost(self, x: Array) -> Array:
        position, speed = x[..., 0::2], x[..., 1::2]
        return -self.progress_weight * position + (speed - self.target_speed) ** 2

    def constraint(self, x: Array) -> Array:
        xp = namespace(x)
        first, second = x[..., 0], x[..., 2]
        factors = self.penalty_factors
        return xp.stack(
            [xp.minimum(self._inside(first, d1), self._inside(second, d2)) for d1, d2 in factors], axis=-1
        )

    def optimal_control(self, x: Array, costate: Array) -> Array:
        low, high = self.control_low[0], self.control_high[0]
        return both_players(lambda p: acceleration_control(p, low, high), costate)

    def interaction_class(self, times: np.ndarray, x: np.ndarray) -> np.ndarray:
        """Who passes first along trajectories ``(K,), (..., K, n) -> (...)`` int: 0 if player 1 leaves the aggressive
        box first, else 1. A car still short of the exit at T leaves at T + (exit - d(T)) / max(v(T), 0.1)."""
        exit_time = np.stack([_exit_time(times, x[..., 2 * player], x[..., 2 * player + 1], self._aggressive_box[1])
                              for player in (0, 1)], axis=-1)
        return (exit_time[..., 1] < exit_time[..., 0]).astype(int)

    def swapped(self) -> "Intersection":
        return dataclasses.replace(self, types=(self.types[1], self.types[0]))


def _exit_time(times: np.ndarray, position: np.ndarray, speed: np.ndarray, exit_edge: float) -> np.ndarray:
    """First time ``position (..., K)`` reaches ``exit_edge`` (linear between samples; extrapolated past T)."""
    reached = position >= exit_edge
    first = np.argmax(reached, axis=-1)
    previous = np.maximum(first - 1, 0)
    take = lambda values, index: np.take_along_axis(values, index[..., None], -1)[..., 0]  # noqa: E731
    before, after = take(position, previous), take(position, first)
    fraction = np.where(after > before, (exit_edge - before) / np.where(after > before, after - before, 1.0), 0.0)
    crossing = times[previous] + np.clip(fraction, 0.0, 1.0) * (times[first] - times[previous])
    late = times[-1] + (exit_edge - position[..., -1]) / np.maximum(speed[..., -1], 0.1)
    return np.where(reached.any(-1), crossing, late)


def _depth(position: Array, lower: float, upper: float) -> Array:
    """Signed depth of ``position`` inside [lower, upper] (positive inside)."""
    return namespace(position).minimum(position - lower, upper - position)
