"""A small two-player linear-quadratic game satisfying the game protocol (for controller and evaluation tests).

x' = A x + B_1 u_1 + B_2 u_2 with one state per player (B_i = e_i), l_i = x^T Q_i x + u_i^2, g_i = x^T G_i x.
Feedback Nash: V_i = x^T P_i(tau) x, dP_i/dtau = Q_i + K_i^T K_i + P_i A_cl + A_cl^T P_i, P_i(0) = G_i,
K_i = B_i^T P_i, A_cl = A - B_1 K_1 - B_2 K_2, u_i = -K_i x.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import ClassVar

import numpy as np
from scipy.integrate import solve_ivp

from hjgames_env.games import Box, namespace
from hjgames_env.games.core import as_array_like


@dataclasses.dataclass(frozen=True)
class LQGame:
    """Linear-quadratic game; ``collision_distance``: 'collision' when |x_1 - x_2| < it (for evaluation tests)."""

    drift: tuple = ((0.0, 0.3), (-0.2, 0.1))
    state_weights: tuple = (((1.0, 0.2), (0.2, 0.5)), ((0.4, -0.1), (-0.1, 1.0)))
    terminal_weights: tuple = (((2.0, 0.3), (0.3, 0.5)), ((0.6, -0.2), (-0.2, 1.5)))
    collision_distance: float = 0.0
    horizon: float = 2.0
    hj_low: tuple = (-2.0, -3.0)
    hj_high: tuple = (2.0, 1.0)
    control_low: tuple = (-np.inf,)
    control_high: tuple = (np.inf,)

    name: ClassVar[str] = "lq"
    player_state_names: ClassVar[tuple] = ("s",)
    control_names: ClassVar[tuple] = ("u",)
    symmetric: ClassVar[bool] = False

    @property
    def domains(self) -> dict:
        return {"hj": Box(self.hj_low, self.hj_high), "gt": Box((-1.0, -1.0), (1.0, 1.0))}

    def _quadratic(self, weights, x):
        matrices = as_array_like(weights, x)  # (2, n, n)
        return namespace(x).stack([((x @ matrices[i]) * x).sum(-1) for i in range(2)], axis=-1)

    def dynamics(self, x, u):
        return x @ as_array_like(self.drift, x).T + u[..., :, 0]

    def control_cost(self, u):
        return u[..., 0] ** 2

    def penalty(self, x):
        # the state cost x^T Q_i x rides in the penalty slot, so the shared step integrates l_i exactly
        return self._quadratic(self.state_weights, x)

    @classmethod
    def stationary(cls, **parameters) -> "LQGame":
        """The game whose Riccati solution is constant, P_i(tau) = G_i: Q_i = -(K_i^T K_i + G_i A_cl + A_cl^T G_i)."""
        game = cls(**parameters)
        drift, terminal = np.asarray(game.drift), np.asarray(game.terminal_weights)
        gains = np.stack([terminal[0][0], terminal[1][1]])
        closed = drift - gains
        weights = [-(np.outer(gains[i], gains[i]) + terminal[i] @ closed + closed.T @ terminal[i]) for i in range(2)]
        return dataclasses.replace(game, state_weights=tuple(tuple(map(tuple, w)) for w in weights))

    def terminal_cost(self, x):
        return self._quadratic(self.terminal_weights, x)

    def constraint(self, x):
        return namespace(x).stack([-self.collision_margin(x)] * 2, axis=-1)

    def collision_margin(self, x):
        return namespace(x).abs(x[..., 0] - x[..., 1]) - self.collision_distance

    def optimal_control(self, x, costate):
        # argmin_u u^2 + p_i[i] u = -p_i[i] / 2, clipped
        xp = namespace(x, costate)
        u = xp.stack([-0.5 * costate[..., 0, 0], -0.5 * costate[..., 1, 1]], axis=-1)[..., None]
        return xp.clip(u, self.control_low[0], self.control_high[0])

    def swapped(self) -> "LQGame":
        """Roles exchanged: x' = P x, A' = P A P, Q'_i = P Q_j P (P the swap), box permuted."""
        swap = lambda m: tuple(tuple(row[::-1]) for row in m[::-1])  # noqa: E731  P M P for 2x2
        return dataclasses.replace(
            self, drift=swap(self.drift), state_weights=tuple(swap(m) for m in self.state_weights[::-1]),
            terminal_weights=tuple(swap(m) for m in self.terminal_weights[::-1]),
            hj_low=self.hj_low[::-1], hj_high=self.hj_high[::-1])


@functools.lru_cache(maxsize=8)
def _riccati_solution(game: LQGame):
    drift = np.asarray(game.drift)
    weights = np.asarray(game.state_weights)

    def rate(_, flat):
        p = flat.reshape(2, 2, 2)
        gains = np.stack([p[0][0], p[1][1]])  # K_i = B_i^T P_i = row i of P_i
        closed = drift - gains
        return np.stack([weights[i] + np.outer(gains[i], gains[i]) + p[i] @ closed + closed.T @ p[i]
                         for i in range(2)]).ravel()

    return solve_ivp(rate, (0.0, game.horizon), np.asarray(game.terminal_weights, float).ravel(),
                     dense_output=True, rtol=1e-11, atol=1e-12, method="DOP853").sol


def riccati(game: LQGame, time_to_go: np.ndarray) -> np.ndarray:
    """P_i(tau) for each tau in [0, T]: ``(K,) -> (K, 2, 2, 2)``."""
    return _riccati_solution(game)(np.asarray(time_to_go, float)).T.reshape(-1, 2, 2, 2)


@dataclasses.dataclass
class RiccatiValueFunction:
    """The exact LQ value V_i = x^T P_i(tau) x and costate 2 P_i x (value-function interface)."""

    game: LQGame

    def value_and_costate(self, time_to_go, state):
        p = riccati(self.game, np.asarray(time_to_go, float))
        costate = 2.0 * np.einsum("kiab,kb->kia", p, state)
        values = 0.5 * (costate * state[:, None, :]).sum(-1)
        return values, costate
