"""Batched simulator: B joint states stepped in lock-step with :func:`hjgames_env.games.step`.

The env (:mod:`hjgames_env.env`) is this with B = 1 plus PettingZoo dictionaries; closed-loop evaluations
run hundreds of rollouts at once through :func:`rollout`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from .env import ego_permutation, steps_to_horizon
from .games import Game, state_dim, step

#: policy(time_to_go (B,), states (B, n)) -> controls (B, 2, m), physical units.
Policy = Callable[[np.ndarray, np.ndarray], np.ndarray]


class BatchStep(NamedTuple):
    """One lock-step: next states, each player's running cost over the step, least margin, collision, controls."""

    state: np.ndarray  # (B, n)
    cost: np.ndarray  # (B, 2)
    margin: np.ndarray  # (B,)
    collision: np.ndarray  # (B,) bool: margin < 0 somewhere in the step
    control: np.ndarray  # (B, 2, m) applied (clipped)


class BatchedSimulator:
    """B joint states of ``game`` advanced together by zero-order-hold steps of ``dt`` up to ``horizon``."""

    def __init__(self, game: Game, dt: float = 0.02, horizon: float | None = None, samples: int = 8) -> None:
        self.game = game
        self.dt = float(dt)
        self.horizon = float(game.horizon if horizon is None else horizon)
        self.horizon_steps = steps_to_horizon(self.horizon, self.dt)
        self.samples = samples
        self.control_low = np.asarray(game.control_low, dtype=np.float64)
        self.control_high = np.asarray(game.control_high, dtype=np.float64)
        self._permutation = ego_permutation(game)
        self.state = np.zeros((0, state_dim(game)))
        self.cycle = 0

    @property
    def batch_size(self) -> int:
        return self.state.shape[0]

    @property
    def time_to_go(self) -> float:
        """T - t, the same for every state of the batch."""
        return max(0.0, (self.horizon_steps - self.cycle) * self.dt)

    @property
    def done(self) -> bool:
        return self.cycle >= self.horizon_steps

    def reset(self, states: np.ndarray) -> np.ndarray:
        """Start from physical joint states ``(B, n)``; returns the observations ``(B, 2, 1 + n)``."""
        states = np.array(states, dtype=np.float64)
        n = state_dim(self.game)
        if states.ndim != 2 or states.shape[1] != n:
            raise ValueError(f"states must have shape (B, {n}), got {states.shape}")
        if not np.isfinite(states).all():
            raise ValueError("states must be finite")
        self.state = states
        self.cycle = 0
        return self.observations()

    def observations(self) -> np.ndarray:
        """Each player's ego-first observation ``(B, 2, 1 + n)`` float32: [time_to_go, own, other]."""
        extended = np.empty((self.batch_size, self.state.shape[1] + 1), dtype=np.float32)
        extended[:, 0] = self.time_to_go
        extended[:, 1:] = self.state
        return extended[:, self._permutation]

    def clip(self, controls: np.ndarray) -> np.ndarray:
        """Validate controls ``(B, 2, m)`` (shape, finite) and clip them to the game's bounds."""
        controls = np.asarray(controls, dtype=np.float64)
        shape = (self.batch_size, 2, len(self.control_low))
        if controls.shape != shape:
            raise ValueError(f"controls must have shape {shape}, got {controls.shape}")
        if not np.isfinite(controls).all():
            bad = np.argwhere(~np.isfinite(controls))[0]
            raise ValueError(f"controls must be finite: state {bad[0]}, player_{bad[1]} has {controls[tuple(bad)]}")
        return np.minimum(np.maximum(controls, self.control_low), self.control_high)

    def step(self, controls: np.ndarray) -> BatchStep:
        """Hold ``controls (B, 2, m)`` for dt on every state; returns the step's results."""
        if self.done:
            raise RuntimeError("the horizon is reached: call reset() first")
        applied = self.clip(controls)
        result = step(self.game, self.state, applied, self.dt, self.samples)
        self.state = result.state
        self.cycle += 1
        return BatchStep(result.state, result.cost, result.margin, result.margin < 0, applied)

    def terminal_cost(self) -> np.ndarray:
        """Each player's terminal cost g_i at the current states ``(B, 2)``."""
        return self.game.terminal_cost(self.state)


@dataclasses.dataclass(frozen=True)
class Rollout:
    """Closed-loop rollouts of B initial states over K steps."""

    times: np.ndarray  # (K + 1,) physical times 0 .. T
    states: np.ndarray  # (B, K + 1, n)
    controls: np.ndarray  # (B, K, 2, m) applied
    running_cost: np.ndarray  # (B, 2) integral of l_i
    terminal_cost: np.ndarray  # (B, 2) g_i(x(T))
    margin: np.ndarray  # (B,) least collision margin over the whole rollout
    collision_step: np.ndarray  # (B,) first step index whose samples collide, -1 if none

    @property
    def cost(self) -> np.ndarray:
        """Total cost J_i = running + terminal ``(B, 2)``."""
        return self.running_cost + self.terminal_cost

    @property
    def collision(self) -> np.ndarray:
        """Boolean ``(B,)``: the rollout entered the collision set."""
        return self.collision_step >= 0


def rollout(game: Game, policy: Policy, initial_states: np.ndarray, dt: float = 0.02,
            horizon: float | None = None, samples: int = 8) -> Rollout:
    """Run ``policy`` in closed loop from every initial state ``(B, n)`` to the horizon, in lock-step."""
    simulator = BatchedSimulator(game, dt, horizon, samples)
    simulator.reset(initial_states)
    batch, steps = simulator.batch_size, simulator.horizon_steps
    states = np.empty((batch, steps + 1, simulator.state.shape[1]))
    controls = np.empty((batch, steps, 2, len(game.control_names)))
    states[:, 0] = simulator.state
    running = np.zeros((batch, 2))
    margin = np.full(batch, np.inf)
    collision_step = np.full(batch, -1)
    for index in range(steps):
        time_to_go = np.full(batch, simulator.time_to_go)
        result = simulator.step(policy(time_to_go, simulator.state))
        states[:, index + 1], controls[:, index] = result.state, result.control
        running += result.cost
        margin = np.minimum(margin, result.margin)
        collision_step[(collision_step < 0) & result.collision] = index
    times = np.arange(steps + 1) * simulator.dt
    return Rollout(times, states, controls, running, simulator.terminal_cost(), margin, collision_step)
