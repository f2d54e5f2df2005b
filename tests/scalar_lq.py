"""Training tests' decoupled scalar LQ game with a known value, satisfying the game protocol (test helper, not a test).

Each player i: y_i' = u_i, l_i = q y_i^2 + u_i^2, g_i = s y_i^2. Riccati in time-to-go: dP/dtau = q - P^2,
P(0) = s, so P(tau) = tanh(tau + atanh(s)) (q = 1) and V_i(tau, x) = P(tau) y_i^2, u_i* = -p_i / 2 = -P y_i.
The state cost sits in ``penalty`` (the soft-constraint slot), so ``q = 0`` is the hard-constraint form.
"""

from __future__ import annotations

import dataclasses
import math
from typing import ClassVar

import numpy as np
import torch

from training.groundtruth.dataset import Dataset

from hjgames_env.games import Box, namespace


@dataclasses.dataclass(frozen=True)
class ScalarLQ:
    terminal_weight: float = 0.5  # s
    state_weight: float = 1.0  # q: 1 or 0 (0: no running state cost, as EL's hard-constraint form needs)
    penalty_slope: float = 5.0  # unused by the physics; lets value hardening replace it
    horizon: float = 1.0
    control_low: tuple = (-100.0,)
    control_high: tuple = (100.0,)
    name: ClassVar[str] = "scalar_lq"
    player_state_names: ClassVar[tuple] = ("y",)
    control_names: ClassVar[tuple] = ("u",)
    symmetric: ClassVar[bool] = True

    @property
    def domains(self) -> dict:
        return {"hj": Box((-2.0, -2.0), (2.0, 2.0)), "gt": Box((-1.0, -1.0), (1.0, 1.0))}

    def dynamics(self, x, u):
        return u[..., 0]

    def control_cost(self, u):
        return u[..., 0] ** 2

    def penalty(self, x):
        return self.state_weight * x**2  # the state cost q y_i^2 (the LQ game has no collision penalty)

    def terminal_cost(self, x):
        return self.terminal_weight * x**2

    def constraint(self, x):
        return 0.0 * x - 1.0  # never violated

    def collision_margin(self, x):
        return 1.0 + 0.0 * x[..., 0]

    def optimal_control(self, x, costate):
        xp = namespace(costate)
        own = xp.stack([costate[..., 0, 0], costate[..., 1, 1]], axis=-1)
        return xp.clip(-0.5 * own, self.control_low[0], self.control_high[0])[..., None]

    def swapped(self):
        return self

    def riccati(self, time_to_go):
        """P(tau) = tanh(tau + atanh(s)) for q = 1; s / (1 + s tau) for q = 0."""
        if self.state_weight == 0:
            return self.terminal_weight / (1 + self.terminal_weight * time_to_go)
        if self.state_weight != 1:
            raise ValueError("ScalarLQ knows its value for state_weight 0 or 1 only")
        return namespace(time_to_go).tanh(time_to_go + math.atanh(self.terminal_weight))


class ExactValue(torch.nn.Module):
    """V_i(tau, x) = P(tau) y_i^2 as a network-like module; ``sign=-1`` runs time backwards (a wrong value)."""

    def __init__(self, game: ScalarLQ, sign: float = 1.0) -> None:
        super().__init__()
        self.game, self.sign = game, sign

    def forward(self, time_to_go, state):
        return self.game.riccati(self.sign * time_to_go)[:, None] * state**2


def exact_dataset(game: ScalarLQ, count: int = 64, points: int = 11, seed: int = 0) -> Dataset:
    """Trajectory points of the exact closed loop y' = -P(T - t) y, as a training.groundtruth.dataset.Dataset."""
    rng = np.random.default_rng(seed)
    x0 = rng.uniform(-1, 1, size=(count, 2))
    t = np.linspace(0.0, game.horizon, points)
    fine = np.linspace(0.0, game.horizon, 2001)
    gain = np.tanh(game.horizon - fine + math.atanh(game.terminal_weight))
    integral = np.concatenate([[0.0], np.cumsum(0.5 * (gain[1:] + gain[:-1]) * np.diff(fine))])
    decay = np.exp(-np.interp(t, fine, integral))  # y(t) = y0 exp(-int_0^t P)
    x = x0[:, None, :] * decay[None, :, None]
    riccati = np.tanh(game.horizon - t + math.atanh(game.terminal_weight))
    value = riccati[None, :, None] * x**2
    costate = np.zeros(x.shape[:2] + (2, 2))
    costate[..., 0, 0] = 2 * riccati[None] * x[..., 0]
    costate[..., 1, 1] = 2 * riccati[None] * x[..., 1]
    return Dataset(t=np.tile(t, (count, 1)), x=x, value=value, costate=costate,
                   control=-0.5 * np.stack([costate[..., 0, 0], costate[..., 1, 1]], -1)[..., None],
                   collision=np.zeros(count, bool), converged=np.ones(count, bool), x0=x0, metadata={"seed": seed})
