"""Closed-loop evaluation of a value policy on a BVP test set (paper §V; protocol in docs/games.md).

Both players act from the policy at every step of dt (zero-order hold, :func:`hjgames_env.simulator.rollout`,
collisions checked at ``samples`` points per step). Metrics over the test states whose BVP converged:
- ``collision_rate``: among states whose BVP equilibrium is collision-free, the fraction whose rollout collides
  (the paper's Col.%); ``raw_collision_fraction``: the fraction of all rollouts that collide;
- ``value_mae`` = mean |V_i - V_hat_i| and ``control_mae`` = mean |u_i - u_hat_i| at the BVP trajectory points
  (u_hat = game.optimal_control(x, dV_hat/dx)); ``costate_mae`` likewise; ``*_collision_free``: the same over the
  trajectories whose equilibrium is collision-free (the states the collision rate counts);
- ``initial_value_mae``: the value MAE at the initial states alone (tau = T), where the equilibrium's class (who
  passes first) decides the value; ``initial_value_mae_collision_free`` and the median and max over those states
  of the two players' mean error likewise;
- each player's realised closed-loop cost J_i against the equilibrium cost V_i(0, x0).
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from hjgames_env.simulator import Rollout, rollout
from training.groundtruth.dataset import REQUIRED, Dataset

@dataclasses.dataclass(frozen=True)
class EvaluationSettings:
    """How closed-loop rollouts are run."""

    dt: float = 0.02  # control period (s), zero-order hold (authors: 0.02)
    samples: int = 20  # collision/cost sample points per step: dt / 20 = 1 ms
    chunk: int = 65536  # BVP trajectory points per value-function call


@dataclasses.dataclass(frozen=True)
class Evaluation:
    """Metrics (JSON-ready dict), the rollouts, and the mask of test states used."""

    metrics: dict
    rollout: Rollout
    used: np.ndarray  # (N,) bool: converged BVP states that were evaluated
    bvp_collision: np.ndarray  # (M,) bool over the used states


def _chunked(policy, time_to_go: np.ndarray, state: np.ndarray, chunk: int) -> tuple[np.ndarray, np.ndarray]:
    parts = [policy.value_and_costate(time_to_go[i:i + chunk], state[i:i + chunk])
             for i in range(0, len(state), chunk)]
    return np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts])


def _mean(values: np.ndarray) -> float | None:
    return float(np.mean(values)) if values.size else None


def evaluate(policy, dataset: Dataset, settings: EvaluationSettings = EvaluationSettings()) -> Evaluation:
    """Roll ``policy`` (a ValuePolicy) out from every converged test state and score it against the BVP."""
    start = time.perf_counter()
    game = policy.game
    arrays = {name: np.asarray(getattr(dataset, name)) for name in REQUIRED}
    used = arrays["converged"].astype(bool)
    if not used.any():
        raise ValueError("the test set has no converged BVP state to evaluate")
    x0 = arrays["x0"][used]
    bvp_collision = arrays["collision"].astype(bool)[used]

    rollout_start = time.perf_counter()
    if hasattr(policy, "reset"):  # new episodes: a branch model's remembered classes are forgotten
        policy.reset()
    result = rollout(game, policy.controls, x0, dt=settings.dt, samples=settings.samples)
    rollout_s = time.perf_counter() - rollout_start

    t, x = arrays["t"][used], arrays["x"][used]
    points = x.reshape(-1, x.shape[-1])
    time_to_go = (game.horizon - t).reshape(-1)
    values, costate = _chunked(policy, time_to_go, points, settings.chunk)
    controls = game.optimal_control(points, costate)
    value_error = np.abs(values - arrays["value"][used].reshape(values.shape))
    control_error = np.abs(controls - arrays["control"][used].reshape(controls.shape))
    costate_error = np.abs(costate - arrays["costate"][used].reshape(costate.shape))

    initial_error = value_error.reshape(len(x0), -1, 2)[:, 0]  # (M, 2) at t = 0
    collided = result.collision
    free = ~bvp_collision
    realised, equilibrium = result.cost, arrays["value"][used][:, 0, :]
    metrics = {
        "collision_rate": _mean(collided[free].astype(float)),
        "raw_collision_fraction": float(collided.mean()),
        "value_mae": float(value_error.mean()),
        "control_mae": float(control_error.mean()),
        "n_states": int(used.sum()),
        "wall_s": None,  # set below
        "rollout_s": rollout_s,
        "n_test_states": int(len(used)),
        "n_unconverged": int((~used).sum()),
        "n_bvp_collision": int(bvp_collision.sum()),
        "n_closed_loop_collision": int(collided.sum()),
        "n_collision_free_equilibria": int(free.sum()),
        "value_mae_per_player": value_error.reshape(-1, 2).mean(0).tolist(),
        "control_mae_per_player": control_error.reshape(-1, 2, control_error.shape[-1]).mean((0, 2)).tolist(),
        "costate_mae": float(costate_error.mean()),
        "realised_cost_mean": realised.mean(0).tolist(),
        "equilibrium_cost_mean": equilibrium.mean(0).tolist(),
        "cost_gap_mean": (realised - equilibrium).mean(0).tolist(),
        "cost_gap_median": np.median(realised - equilibrium, axis=0).tolist(),
        "cost_gap_mean_collision_free": (realised[free] - equilibrium[free]).mean(0).tolist() if free.any() else None,
        # the same MAEs over the trajectories of collision-free equilibria only (a colliding one pays the penalty,
        # values of 100-1,000, and dominates the mean on X_XP)
        "value_mae_collision_free": _mean(value_error.reshape(len(free), -1)[free]),
        # at the initial states (tau = T), where the selected equilibrium's class decides the value
        "initial_value_mae": float(initial_error.mean()),
        "initial_value_mae_collision_free": _mean(initial_error[free]),
        "initial_value_error_median_collision_free": float(np.median(initial_error[free].mean(-1)))
        if free.any() else None,
        "initial_value_error_max_collision_free": float(initial_error[free].mean(-1).max()) if free.any() else None,
        "control_mae_collision_free": _mean(control_error.reshape(len(free), -1)[free]),
        "dt": settings.dt,
        "samples_per_step": settings.samples,
    }
    metrics["wall_s"] = time.perf_counter() - start
    return Evaluation(metrics, result, used, bvp_collision)


def rollout_values(policy, evaluation: Evaluation, limit: int | None = None) -> np.ndarray:
    """The policy's predicted values along its first ``limit`` closed-loop rollouts ``(M, K + 1, 2)``."""
    states = evaluation.rollout.states[:limit]
    count, steps, n = states.shape
    time_to_go = np.broadcast_to(policy.game.horizon - evaluation.rollout.times, (count, steps)).reshape(-1)
    values, _ = policy.value_and_costate(time_to_go, states.reshape(-1, n))
    return values.reshape(count, steps, 2)


def markdown_table(metrics: dict) -> str:
    """The metrics as a two-column markdown table."""
    def show(value) -> str:
        if value is None:
            return "n/a"
        if isinstance(value, float):
            return f"{value:.4g}"
        if isinstance(value, list):
            return ", ".join(show(item) for item in value)
        return str(value)

    lines = ["| metric | value |", "|---|---|"]
    lines += [f"| {key} | {show(value)} |" for key, value in metrics.items()]
    return "\n".join(lines) + "\n"
