"""RL agents in the value policies' evaluation: adapters to the lock-step batched closed loop, and matches.

A *controller* maps ``(time_to_go (B,), state (B, n)) -> controls (B, 2, m)`` (physical units), the policy
type of :func:`hjgames_env.simulator.rollout`; a :class:`controllers.ValuePolicy`'s ``controls`` is one. A
:class:`Match` takes player 0's control from one controller and player 1's from another (value policy against
RL agent, RL self-play, ...) and is scored by :func:`training.experiments.evaluation.evaluate`, the value policies' own code
path: same rollouts, same collision rate and cost-vs-equilibrium metrics. A match has no value function, so
``value_mae``/``costate_mae`` are reported as None; ``control_mae`` is recomputed from the match's own controls
at the BVP trajectory points (for a value policy that is exactly its optimal control there, as in evaluate).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import numpy as np

from hjgames_env.games import AGENTS, Game, ego_observations, sample_states, state_dim
from hjgames_env.scaling import Scaling
from training.experiments.evaluation import Evaluation, EvaluationSettings, evaluate
from training.groundtruth.dataset import Dataset


class RLController:
    """An SB3 model trained in learner units (:class:`Scaling`) as a batched controller for both players."""

    def __init__(self, model: Any, game: Game, scaling: Scaling) -> None:
        self.model, self.game, self.scaling = model, game, scaling

    def controls(self, time_to_go: np.ndarray, state: np.ndarray) -> np.ndarray:
        """Deterministic actions of the policy for each player from its own ego-first observation."""
        observations = ego_observations(time_to_go, np.asarray(state, dtype=np.float64))
        parts = []
        for index in range(2):
            action, _ = self.model.predict(self.scaling.observation(observations[:, index], index),
                                           deterministic=True)
            parts.append(self.scaling.action(action))
        return np.stack(parts, axis=1)

    def act(self, agent: str, observation: np.ndarray) -> np.ndarray:
        """One agent's physical action ``(m,)`` from its physical ego-first observation (PettingZoo loops)."""
        index = AGENTS.index(agent)
        action, _ = self.model.predict(self.scaling.observation(observation, index), deterministic=True)
        return self.scaling.action(action).astype(np.float32)


def env_observations(game: Game, time_to_go: np.ndarray, state: np.ndarray) -> np.ndarray:
    """Both players' observations as the PettingZoo env gives them by default (physical units, the player flag in
    asymmetric games): ``(B,), (B, n) -> (B, 2, 1 + n [+ 1])`` float32."""
    scaling = Scaling(game, indicator=not game.symmetric, normalize=False)
    return scaling.observations(ego_observations(time_to_go, np.asarray(state, dtype=np.float64)))


class ObservationController:
    """A per-player callable ``observation -> action (m,)`` (e.g. a scripted policy) on the env's observations
    (:func:`env_observations`), row by row."""

    def __init__(self, game: Game, policy: Callable[[np.ndarray], np.ndarray]) -> None:
        self.game, self.policy = game, policy

    def controls(self, time_to_go: np.ndarray, state: np.ndarray) -> np.ndarray:
        observations = env_observations(self.game, time_to_go, state)
        return np.array([[np.asarray(self.policy(row), dtype=np.float64) for row in pair] for pair in observations])


class ParallelAgentController:
    """A PettingZoo-style agent ``{agent: observation} -> {agent: action (m,)}`` on the env's observations
    (:func:`env_observations`), one joint state at a time."""

    def __init__(self, game: Game, agent: Callable[[dict], dict]) -> None:
        self.game, self.agent = game, agent

    def controls(self, time_to_go: np.ndarray, state: np.ndarray) -> np.ndarray:
        rows = []
        for pair in env_observations(self.game, time_to_go, state):
            actions = self.agent({name: pair[index] for index, name in enumerate(AGENTS)})
            rows.append([np.asarray(actions[name], dtype=np.float64) for name in AGENTS])
        return np.array(rows)


class IdleController:
    """Each player's zero-cost control argmin_u l_i(u) = optimal_control(x, 0) (constant speed, hover)."""

    def __init__(self, game: Game) -> None:
        self.game = game

    def controls(self, time_to_go: np.ndarray, state: np.ndarray) -> np.ndarray:
        state = np.asarray(state, dtype=np.float64)
        return self.game.optimal_control(state, np.zeros(state.shape[:1] + (2, state.shape[1])))


def as_controller(agent: Any, game: Game) -> Any:
    """An object with ``controls(tau, state)``: the agent itself, ``"idle"``, or a per-observation callable."""
    if isinstance(agent, str):
        if agent != "idle":
            raise ValueError(f"unknown controller name {agent!r}; only 'idle' is built in")
        return IdleController(game)
    if callable(getattr(agent, "controls", None)):
        return agent
    if callable(agent):
        return ObservationController(game, agent)
    raise ValueError(f"{type(agent).__name__} is not a controller (needs controls(tau, state) or be callable)")


class Match:
    """Player 0 acts as ``first`` would, player 1 as ``second`` would; evaluable by training.experiments.evaluation.evaluate."""

    def __init__(self, game: Game, first: Any, second: Any) -> None:
        self.game = game
        self.players = (as_controller(first, game), as_controller(second, game))

    def controls(self, time_to_go: np.ndarray, state: np.ndarray) -> np.ndarray:
        """``(B,), (B, n) -> (B, 2, m)``: row 0 from the first controller, row 1 from the second."""
        if self.players[0] is self.players[1]:
            return self.players[0].controls(time_to_go, state)
        return np.stack([self.players[0].controls(time_to_go, state)[:, 0],
                         self.players[1].controls(time_to_go, state)[:, 1]], axis=1)

    def value_and_costate(self, time_to_go: np.ndarray, state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """No value function: NaN values ``(B, 2)`` and costates ``(B, 2, n)`` (value metrics become None)."""
        batch = np.shape(state)[0]
        return np.full((batch, 2), np.nan), np.full((batch, 2, np.shape(state)[1]), np.nan)


def evaluate_match(match: Match, dataset: Dataset, settings: EvaluationSettings = EvaluationSettings()) -> Evaluation:
    """:func:`training.experiments.evaluation.evaluate` on a match; value metrics None, control MAE of the match's controls."""
    result = evaluate(match, dataset, settings)
    used = result.used
    t, x = np.asarray(dataset.t)[used], np.asarray(dataset.x)[used]
    reference = np.asarray(dataset.control)[used].reshape(-1, 2, len(match.game.control_names))
    points, time_to_go = x.reshape(-1, x.shape[-1]), (match.game.horizon - t).reshape(-1)
    finite = np.isfinite(reference).all(axis=(1, 2)) & np.isfinite(points).all(axis=1)
    metrics = dict(result.metrics)
    for key in ("value_mae", "value_mae_per_player", "costate_mae"):
        metrics[key] = None
    if finite.any():
        error = np.abs(match.controls(time_to_go[finite], points[finite]) - reference[finite])
        metrics["control_mae"] = float(error.mean())
        metrics["control_mae_per_player"] = error.mean(axis=(0, 2)).tolist()
    else:
        metrics["control_mae"] = metrics["control_mae_per_player"] = None
    for key in ("equilibrium_cost_mean", "cost_gap_mean", "cost_gap_median", "cost_gap_mean_collision_free"):
        value = metrics.get(key)
        if value is not None and not np.isfinite(value).all():
            metrics[key] = None
    return dataclasses.replace(result, metrics=metrics)


def states_only_test_set(game: Game, count: int, seed: int, domain: str = "gt") -> Dataset:
    """Initial states drawn from ``domain`` without a BVP solution (no equilibrium: cost gaps are None).

    Every state counts as converged and collision-free, so ``collision_rate`` is the raw collision fraction.
    """
    x0 = sample_states(game, domain, count, seed)
    n, m = state_dim(game), len(game.control_names)
    return Dataset(t=np.zeros((count, 1)), x=x0[:, None], value=np.full((count, 1, 2), np.nan),
                   costate=np.full((count, 1, 2, n), np.nan), control=np.full((count, 1, 2, m), np.nan),
                   collision=np.zeros(count, dtype=bool), converged=np.ones(count, dtype=bool), x0=x0,
                   metadata={"kind": "states_only", "domain": domain, "seed": seed, "count": count})


__all__ = ["IdleController", "Match", "ObservationController", "ParallelAgentController", "RLController",
           "as_controller", "env_observations", "evaluate_match", "states_only_test_set"]
