"""Pieces shared by every game: array namespace, boxes, the Hamiltonian, the zero-order-hold step.

Conventions (one place, used everywhere):
- joint state ``x`` has shape ``(..., n)`` with ``x = (x_1, x_2)``, each player owning ``n // 2`` entries;
- controls ``u`` have shape ``(..., 2, m)``: ``u[..., i, :]`` is player ``i``'s control;
- costates ``p`` have shape ``(..., 2, n)``: ``p[..., i, :] = dV_i/dx`` over the *joint* state;
- per-player scalars (costs, values, Hamiltonians) have shape ``(..., 2)``;
- costs, not utilities: player ``i`` minimises ``J_i = int l_i dt + g_i(x(T))``, ``H_i = l_i + p_i . f``.

Every game method is written once against an array namespace (``numpy`` or ``torch``) chosen from its
inputs, so the environments (numpy, float64) and training (torch, autograd) run the same equations.
"""

from __future__ import annotations

import dataclasses
import functools
from types import ModuleType
from typing import Any, NamedTuple, Protocol

import numpy as np

Array = Any  # numpy.ndarray or torch.Tensor


def namespace(*arrays: Array) -> ModuleType:
    """Return ``torch`` if any argument is a torch tensor, else ``numpy`` (both expose NumPy-2 names)."""
    for array in arrays:
        if type(array) is not np.ndarray and type(array).__module__.startswith("torch"):  # ndarray: fast path
            import torch

            return torch
    return np


def reversed_axes(array: Array) -> Array:
    """A C-ordered copy with every axis reversed, ``(a, ..., z) -> (z, ..., a)``: elementwise work on it (and on its
    broadcasts over new leading axes) runs in one loop over the former leading axes."""
    if type(array) is np.ndarray:
        return np.ascontiguousarray(array.T)
    return array.permute(*range(array.ndim - 1, -1, -1)).contiguous()


def stack_last(arrays: list[Array]) -> Array:
    """Stack same-shaped arrays along a new last axis (concatenate of expanded views: 3x faster than np.stack)."""
    return namespace(arrays[0]).concatenate([array[..., None] for array in arrays], axis=-1)


#: Largest exponent :func:`clipped_exp` takes: exp(40) ~ 2.4e17, so a product of four (1 + e) factors stays
#: finite in float64 and two in float32, and 1 / (1 + e) < 5e-18 is the flat tail past it.
EXPONENT_LIMIT = 40.0
_EXPONENT_CAP = float(np.exp(EXPONENT_LIMIT))


def clipped_exp(z: Array) -> Array:
    """exp(min(z, 40)) (:data:`EXPONENT_LIMIT`): no overflow, and autograd gives 0 past the clip instead of inf
    x 0. Complex-step inputs pass through NumPy's complex exp (exact to rounding, about 3x the real exp)."""
    xp = namespace(z)
    if xp is np:
        return np.exp(np.minimum(z, EXPONENT_LIMIT))
    return xp.exp(xp.clamp(z, max=EXPONENT_LIMIT))


def clipped_exp_times(z: Array, factor: Array) -> Array:
    """exp(min(z + log factor, 40)) for factors >= 1 broadcast against ``z``, from the one exponential exp(min(z, 40)):
    min(exp(min(z, 40)) factor, exp(40)), equal to rounding, so a family of exponents z + c_k (c_k >= 0) costs one
    exp. Intermediates stay below exp(40) max(factor) (finite in float32 for factors up to exp(48))."""
    scaled = clipped_exp(z) * factor
    if type(scaled) is np.ndarray:
        return np.minimum(scaled, _EXPONENT_CAP)
    return scaled.clamp(max=_EXPONENT_CAP)


def sigmoid(z: Array) -> Array:
    """Logistic function 1 / (1 + exp(-z)), with :func:`clipped_exp` (flat at 4.2e-18 below z = -40)."""
    return 1.0 / (1.0 + clipped_exp(-z))


def as_array_like(values: Array, like: Array) -> Array:
    """Constants ``values`` as an array of ``like``'s namespace, dtype and device."""
    if namespace(like) is np:
        dtype = np.asarray(like).dtype
        return np.asarray(values, dtype=dtype if dtype.kind == "f" else np.float64)
    import torch

    return torch.as_tensor(values, dtype=like.dtype, device=like.device)


@dataclasses.dataclass(frozen=True)
class Box:
    """Axis-aligned box ``low <= x <= high`` over a state vector."""

    low: tuple[float, ...]
    high: tuple[float, ...]

    def __post_init__(self) -> None:
        if len(self.low) != len(self.high):
            raise ValueError(f"Box bounds differ in length: {len(self.low)} vs {len(self.high)}")
        if any(lo > hi for lo, hi in zip(self.low, self.high)):
            raise ValueError(f"Box has low > high: {self.low} / {self.high}")

    @property
    def dim(self) -> int:
        return len(self.low)

    @property
    def center(self) -> np.ndarray:
        return 0.5 * (np.asarray(self.low) + np.asarray(self.high))

    @property
    def half_width(self) -> np.ndarray:
        """Half-widths; a degenerate side gets 1 so normalisation never divides by zero."""
        half = 0.5 * (np.asarray(self.high) - np.asarray(self.low))
        return np.where(half > 0, half, 1.0)

    def contains(self, x: np.ndarray) -> np.ndarray:
        """Boolean ``(...)``: every coordinate of ``x (..., dim)`` within the box."""
        x = np.asarray(x)
        return np.all((x >= np.asarray(self.low)) & (x <= np.asarray(self.high)), axis=-1)

    def normalize(self, x: Array) -> Array:
        """Affine map of the box onto [-1, 1]^dim: (x - center) / half_width."""
        return (x - as_array_like(self.center, x)) / as_array_like(self.half_width, x)

    def denormalize(self, y: Array) -> Array:
        """Inverse of :meth:`normalize`."""
        return y * as_array_like(self.half_width, y) + as_array_like(self.center, y)

    @staticmethod
    def product(first: "Box", second: "Box") -> "Box":
        """Cartesian product of two boxes (player 1's box, then player 2's)."""
        return Box(first.low + second.low, first.high + second.high)


class Game(Protocol):
    """What every game declares (frozen dataclass of parameters with pure batched methods).

    Games are autonomous: none of the equations depend on time, only the horizon does.
    """

    name: str
    horizon: float
    player_state_names: tuple[str, ...]
    control_names: tuple[str, ...]
    control_low: tuple[float, ...]
    control_high: tuple[float, ...]
    domains: dict[str, Box]
    symmetric: bool

    def dynamics(self, x: Array, u: Array) -> Array:
        """Joint state derivative f(x, u): ``(..., n), (..., 2, m) -> (..., n)``."""

    def control_cost(self, u: Array) -> Array:
        """Each player's control effort: ``(..., 2, m) -> (..., 2)``."""

    def penalty(self, x: Array) -> Array:
        """Each player's smooth collision penalty b * sigmoid-shaped term: ``(..., n) -> (..., 2)``."""

    def terminal_cost(self, x: Array) -> Array:
        """Each player's terminal cost g_i(x(T)): ``(..., n) -> (..., 2)``."""

    def constraint(self, x: Array) -> Array:
        """Each player's hard state constraint c_i(x); c_i > 0 is a violation: ``(..., n) -> (..., 2)``."""

    def collision_margin(self, x: Array) -> Array:
        """Signed distance to the physical collision set (negative inside): ``(..., n) -> (...)``."""

    def optimal_control(self, x: Array, costate: Array) -> Array:
        """Closed-form argmin_u H_i for each player: ``(..., n), (..., 2, n) -> (..., 2, m)``."""

    def swapped(self) -> "Game":
        """The same game with the players' roles exchanged (so V_2(x) = V_1^swapped(swap_players(x)))."""


def state_dim(game: Game) -> int:
    """Joint state dimension n."""
    return 2 * len(game.player_state_names)


def control_dim(game: Game) -> int:
    """Per-player control dimension m."""
    return len(game.control_names)


def running_cost(game: Game, x: Array, u: Array) -> Array:
    """l_i(x, u) = control effort + smooth collision penalty: ``(..., n), (..., 2, m) -> (..., 2)``."""
    return game.control_cost(u) + game.penalty(x)


def hamiltonian(game: Game, x: Array, costate: Array, u: Array) -> Array:
    """H_i = l_i(x, u) + p_i . f(x, u) for both players: ``(..., n), (..., 2, n), (..., 2, m) -> (..., 2)``."""
    f = game.dynamics(x, u)
    return running_cost(game, x, u) + (costate * f[..., None, :]).sum(-1)


def control_hamiltonian(game: Game, x: Array, costate: Array, u: Array) -> Array:
    """H_i less the penalty, control cost + p_i . f(x, u): the part of H_i that depends on u, ``(..., 2)``.

    Comparisons of controls at one state (argmin, Boltzmann likelihoods) need only this part: the penalty depends
    on x alone, and dropping it keeps the differences exact where it is large."""
    f = game.dynamics(x, u)
    return game.control_cost(u) + (costate * f[..., None, :]).sum(-1)


def collided(game: Game, x: Array) -> Array:
    """Boolean ``(...)``: x lies in the physical collision set (collision margin < 0)."""
    return game.collision_margin(x) < 0


def split_players(x: Array) -> tuple[Array, Array]:
    """Joint state ``(..., n)`` -> (player 1's block, player 2's block), each ``(..., n // 2)``."""
    half = x.shape[-1] // 2
    return x[..., :half], x[..., half:]


def swap_players(x: Array) -> Array:
    """Exchange the players' blocks of a joint state: (x_1, x_2) -> (x_2, x_1)."""
    first, second = split_players(x)
    return namespace(x).concatenate([second, first], axis=-1)


def per_player(player_dynamics, x: Array, u: Array) -> Array:
    """Joint f(x, u) from one player's dynamics ``(..., n/2), (..., m) -> (..., n/2)`` applied to each."""
    # One call on the (..., 2, n/2) view: the player functions are batched over leading axes.
    return player_dynamics(x.reshape(*x.shape[:-1], 2, -1), u).reshape(x.shape)


def per_player_reach(player_reach, game: Game, box: Box) -> Box:
    """A box holding every state reached within the horizon from ``box`` under the control bounds, from one player's
    reach ``(low, high (..., n/2), control_low, control_high (m,), T) -> (low, high)`` applied to each block."""
    low, high = player_reach(np.reshape(box.low, (2, -1)), np.reshape(box.high, (2, -1)), np.asarray(game.control_low),
                             np.asarray(game.control_high), game.horizon)
    return Box(tuple(np.reshape(low, -1).tolist()), tuple(np.reshape(high, -1).tolist()))


def clip_control(game: Game, u: Array) -> Array:
    """Clip controls ``(..., 2, m)`` to the game's bounds."""
    if type(u) is np.ndarray:
        low, high = _numpy_bounds(game.control_low, game.control_high, u.dtype)
        return np.minimum(np.maximum(u, low), high)
    xp = namespace(u)
    low = as_array_like(game.control_low, u)
    high = as_array_like(game.control_high, u)
    return xp.minimum(xp.maximum(u, low), high)


@functools.lru_cache(maxsize=64)
def _numpy_bounds(low: tuple, high: tuple, dtype: Any) -> tuple[np.ndarray, np.ndarray]:
    """Read-only arrays of the bounds ``low``, ``high`` in ``dtype`` (float64 for a non-float dtype)."""
    dtype = dtype if np.dtype(dtype).kind == "f" else np.float64
    arrays = np.asarray(low, dtype=dtype), np.asarray(high, dtype=dtype)
    for array in arrays:
        array.flags.writeable = False
    return arrays


class Step(NamedTuple):
    """One zero-order-hold step: next state, each player's integrated running cost, least collision margin."""

    state: Array  # (..., n)
    cost: Array  # (..., 2): int_t^{t+dt} l_i dt
    margin: Array  # (...): least collision margin over the step's sample points
    control_cost: Array  # (..., 2): dt * control cost of the held u (the part of ``cost`` that is not penalty)


def step(game: Game, x: Array, u: Array, dt: float, samples: int = 8) -> Step:
    """Advance ``x (..., n)`` by ``dt`` under the held control ``u (..., 2, m)``.

    The state is advanced by one classical RK4 step (exact for the intersection's double integrator,
    error O((|omega| dt)^5) for the unicycle). The running cost is integrated and the collision set checked at
    ``samples + 1`` equispaced points of the cubic Hermite interpolant through (x, f(x)) and (x', f(x')),
    composite Simpson's rule for the cost; so nothing passes through the collision set between steps.
    ``samples`` must be even.
    """
    x_next, points, simpson = _held_points(game, x, u, dt, samples)
    penalty = game.penalty(points)  # (K, ..., 2)
    control_cost = dt * game.control_cost(u)
    cost = (simpson @ penalty.reshape(samples + 1, -1)).reshape(penalty.shape[1:]) + control_cost
    return Step(x_next, cost, _least_margin(game, points), control_cost)


def held_margin(game: Game, x: Array, u: Array, dt: float, samples: int = 8) -> Array:
    """Least collision margin over ``dt`` under the held control ``u``, as :func:`step` checks it: ``(...)``."""
    return _least_margin(game, _held_points(game, x, u, dt, samples)[1])


def _least_margin(game: Game, points: Array) -> Array:
    margin = game.collision_margin(points)
    return np.minimum.reduce(margin, axis=0) if type(margin) is np.ndarray else margin.min(0).values


def _held_points(game: Game, x: Array, u: Array, dt: float, samples: int) -> tuple[Array, Array, Array]:
    """RK4 state after ``dt`` ``(..., n)``, the Hermite sample points ``(K, ..., n)``, Simpson weights ``(K,)``."""
    if samples < 2 or samples % 2:
        raise ValueError(f"samples must be even and >= 2, got {samples}")
    xp = namespace(x, u)
    half, sixth = 0.5 * dt, dt / 6.0
    k1 = game.dynamics(x, u)
    k2 = game.dynamics(x + half * k1, u)
    k3 = game.dynamics(x + half * k2, u)
    k4 = game.dynamics(x + dt * k3, u)
    x_next = x + sixth * (k1 + k4 + 2.0 * (k2 + k3))
    f_next = game.dynamics(x_next, u)
    hermite, simpson = _step_weights(samples, float(dt), xp is np, x.dtype, None if xp is np else x.device)
    # Hermite points = H @ (x, k1, x', f(x')) with dt folded into H's derivative columns: (K, ..., n).
    nodes = np.array((x, k1, x_next, f_next)) if xp is np else xp.stack([x, k1, x_next, f_next])
    points = (hermite @ nodes.reshape(4, -1)).reshape((samples + 1,) + tuple(x.shape))
    return x_next, points, simpson


@functools.lru_cache(maxsize=64)
def _step_weights(samples: int, dt: float, is_numpy: bool, dtype: Any, device: Any) -> tuple[Array, Array]:
    """Cached Hermite basis ``(K, 4)`` (derivative columns times dt) and Simpson weights ``(K,)`` for step."""
    s = np.linspace(0.0, 1.0, samples + 1)
    hermite = np.stack(
        [2 * s**3 - 3 * s**2 + 1, dt * (s**3 - 2 * s**2 + s), -2 * s**3 + 3 * s**2, dt * (s**3 - s**2)], axis=-1
    )
    simpson = np.ones(samples + 1)
    simpson[1:-1:2] = 4.0
    simpson[2:-1:2] = 2.0
    simpson *= dt / (3.0 * samples)
    if is_numpy:
        dtype = dtype if np.dtype(dtype).kind == "f" else np.float64
        hermite, simpson = hermite.astype(dtype), simpson.astype(dtype)
        hermite.flags.writeable = simpson.flags.writeable = False
        return hermite, simpson
    import torch

    return torch.as_tensor(hermite, dtype=dtype, device=device), torch.as_tensor(simpson, dtype=dtype, device=device)


def both(value: Array) -> Array:
    """The same per-state quantity for both players: ``(...) -> (..., 2)``."""
    return stack_last([value, value])


def norm(vector: Array) -> Array:
    """Euclidean norm over the last axis, with a 1e-12 floor under the root so its gradient is finite at 0."""
    return namespace(vector).sqrt((vector**2).sum(-1) + 1e-12)
