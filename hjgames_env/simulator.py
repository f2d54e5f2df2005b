"""Batched simulator: B joint states stepped in lock-step with :func:`hjgames_env.games.step`.

The env (:mod:`hjgames_env.env`) is this with B = 1 plus PettingZoo dictionaries; closed-loop evaluations
run hundreds of rollouts at once through :func:`rollout`. States, controls and results are numpy float64
arrays, or with ``device`` (e.g. ``"cuda"``) float64 torch tensors on that device, stepped by the same
:func:`~hjgames_env.games.step` (the games' methods are written once for both).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from .env import steps_to_horizon
from .games import Game, clip_control, ego_observations, state_dim, step
from .games.core import Array

#: policy(time_to_go (B,), states (B, n)) -> controls (B, 2, m), physical units (tensors on the device, if any).
Policy = Callable[[Array, Array], Array]


class BatchStep(NamedTuple):
    """One lock-step: next states, each player's running cost over the step, least margin, collision, controls."""

    state: Array  # (B, n)
    cost: Array  # (B, 2)
    margin: Array  # (B,)
    collision: Array  # (B,) bool: margin < 0 somewhere in the step
    control: Array  # (B, 2, m) applied (clipped)


class BatchedSimulator:
    """B joint states of ``game`` advanced together by zero-order-hold steps of ``dt`` up to ``horizon`` (numpy,
    or torch tensors on ``device``)."""

    def __init__(self, game: Game, dt: float = 0.02, horizon: float | None = None, samples: int = 8,
                 device: str | None = None) -> None:
        self.game = game
        self.device = device
        self.dt = float(dt)
        self.horizon = float(game.horizon if horizon is None else horizon)
        self.horizon_steps = steps_to_horizon(self.horizon, self.dt)
        self.samples = samples
        self.state = self._array(np.zeros((0, state_dim(game))))
        self.cycle = 0

    def _array(self, values, dtype=np.float64, copy: bool = True) -> Array:
        """``values`` in ``dtype`` (a copy, or where ``copy`` is False only where needed): a numpy array, or a
        torch tensor on :attr:`device`."""
        if self.device is None:
            return np.array(values, dtype=dtype) if copy else np.asarray(values, dtype=dtype)
        import torch

        tensor = torch.as_tensor(values, dtype=self._dtype(dtype), device=self.device)
        return tensor.clone() if copy else tensor

    def _dtype(self, dtype):
        """The numpy ``dtype``, or its torch equivalent where :attr:`device` is set."""
        if self.device is None:
            return dtype
        import torch

        return {np.float64: torch.float64, np.float32: torch.float32, np.int64: torch.int64}[dtype]

    def _empty(self, shape: tuple, dtype=np.float64) -> Array:
        """An uninitialised ``shape`` array in ``dtype``, on :attr:`device` where set."""
        if self.device is None:
            return np.empty(shape, dtype=dtype)
        import torch

        return torch.empty(shape, dtype=self._dtype(dtype), device=self.device)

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
        states = self._array(states)
        n = state_dim(self.game)
        if states.ndim != 2 or states.shape[1] != n:
            raise ValueError(f"states must have shape (B, {n}), got {tuple(states.shape)}")
        if not bool(_xp(states).isfinite(states).all()):
            raise ValueError("states must be finite")
        self.state = states
        self.cycle = 0
        return self.observations()

    def observations(self) -> np.ndarray:
        """Each player's ego-first observation ``(B, 2, 1 + n)`` float32: [time_to_go, own, other]."""
        return ego_observations(self.time_to_go, self.state, self._dtype(np.float32))

    def clip(self, controls: np.ndarray) -> np.ndarray:
        """Validate controls ``(B, 2, m)`` (shape, finite) and clip them to the game's bounds."""
        controls = self._array(controls, copy=False)
        xp = _xp(controls)
        shape = (self.batch_size, 2, len(self.game.control_low))
        if tuple(controls.shape) != shape:
            raise ValueError(f"controls must have shape {shape}, got {tuple(controls.shape)}")
        finite = xp.isfinite(controls)
        if not bool(finite.all()):
            bad = tuple(int(index) for index in xp.argwhere(~finite)[0])
            raise ValueError(f"controls must be finite: state {bad[0]}, player_{bad[1]} has {float(controls[bad])}")
        return clip_control(self.game, controls)

    def step(self, controls: np.ndarray) -> BatchStep:
        """Hold ``controls (B, 2, m)`` for dt on every state; returns the step's results."""
        if self.done:
            raise RuntimeError("the horizon is reached: call reset() first")
        applied = self.clip(controls)
        result = step(self.game, self.state, applied, self.dt, self.samples)
        self.state = result.state
        self.cycle += 1
        return BatchStep(result.state, result.cost, result.margin, result.margin < 0, applied)

    def terminal_cost(self) -> Array:
        """Each player's terminal cost g_i at the current states ``(B, 2)``."""
        return self.game.terminal_cost(self.state)


def _xp(array: Array):
    """numpy for an ndarray, else torch."""
    if isinstance(array, np.ndarray):
        return np
    import torch

    return torch


@dataclasses.dataclass(frozen=True)
class Rollout:
    """Closed-loop rollouts of B initial states over K steps."""

    times: np.ndarray  # (K + 1,) physical times 0 .. T
    states: Array  # (B, K + 1, n)
    controls: Array  # (B, K, 2, m) applied
    running_cost: Array  # (B, 2) integral of l_i
    terminal_cost: Array  # (B, 2) g_i(x(T))
    margin: Array  # (B,) least collision margin over the whole rollout
    collision_step: Array  # (B,) first step index whose samples collide, -1 if none

    @property
    def cost(self) -> Array:
        """Total cost J_i = running + terminal ``(B, 2)``."""
        return self.running_cost + self.terminal_cost

    @property
    def collision(self) -> Array:
        """Boolean ``(B,)``: the rollout entered the collision set."""
        return self.collision_step >= 0


def rollout(game: Game, policy: Policy, initial_states: Array, dt: float = 0.02,
            horizon: float | None = None, samples: int = 8, device: str | None = None) -> Rollout:
    """Run ``policy`` in closed loop from every initial state ``(B, n)`` to the horizon, in lock-step (on
    ``device`` as :class:`BatchedSimulator`, the policy then given and giving tensors there)."""
    simulator = BatchedSimulator(game, dt, horizon, samples, device)
    simulator.reset(initial_states)
    batch, steps = simulator.batch_size, simulator.horizon_steps
    empty = simulator._empty
    states = empty((batch, steps + 1, simulator.state.shape[1]))
    controls = empty((batch, steps, 2, len(game.control_names)))
    states[:, 0] = simulator.state
    running = empty((batch, 2))
    running[:] = 0.0
    margin = empty((batch,))
    margin[:] = np.inf
    collision_step = empty((batch,), np.int64)
    collision_step[:] = -1
    for index in range(steps):
        time_to_go = empty((batch,))
        time_to_go[:] = simulator.time_to_go
        result = simulator.step(policy(time_to_go, simulator.state))
        states[:, index + 1], controls[:, index] = result.state, result.control
        running += result.cost
        margin = _xp(margin).minimum(margin, result.margin)
        collision_step[(collision_step < 0) & result.collision] = index
    times = np.arange(steps + 1) * simulator.dt
    return Rollout(times, states, controls, running, simulator.terminal_cost(), margin, collision_step)
