"""One score for a pair of agents on a shipped reference set, by the evaluation protocol of docs/games.md.

The agents play from every converged reference state through
:func:`training.experiments.baseline_evaluation.evaluate_match` (dt = 0.02 s, zero-order hold, collisions checked
every dt / 20 = 1 ms). Over those states, with k closed-loop collisions among the n states whose equilibrium is
collision-free:

- ``avoidable_collision_rate`` = k / n (the paper's Col.%), ``avoidable_collision_interval`` its Wilson 95 % interval;
- ``raw_collision_fraction``: collided rollouts / converged states;
- ``cost_gap_mean`` ``(2,)``: each player's mean J_i - V_i(0, x0) over the converged states (``..._collision_free``:
  over the n states);
- ``avoidable_collisions_by_class``: n and k per interaction class of the equilibrium.
"""

from __future__ import annotations

import dataclasses
import os
import time
from typing import Any

import numpy as np

from hjgames_env.env import steps_to_horizon
from hjgames_env.games import Game, game_parameters
from training.benchmark import catalogue
from training.benchmark.agents import resolve
from training.benchmark.reference import ReferenceSet
from training.experiments.baseline_evaluation import Match, evaluate_match
from training.experiments.evaluation import EvaluationSettings
from training.experiments.intervals import wilson_interval


class _Counted:
    """A match that advances a progress bar at each call of its controls (once per closed-loop step)."""

    def __init__(self, match: Match, bar) -> None:
        self.match, self.bar, self.game = match, bar, match.game

    def controls(self, time_to_go: np.ndarray, state: np.ndarray) -> np.ndarray:
        self.bar.update(1)
        return self.match.controls(time_to_go, state)

    def value_and_costate(self, time_to_go: np.ndarray, state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self.match.value_and_costate(time_to_go, state)


def outcomes(reference: ReferenceSet, match: Match, settings: EvaluationSettings = EvaluationSettings(),
             progress: bool = False) -> dict:
    """The metrics of the module docstring for ``match`` played from every converged state of ``reference``."""
    from tqdm import tqdm

    with tqdm(total=steps_to_horizon(reference.game.horizon, settings.dt), unit="step", desc="rollout",
              disable=not progress, leave=False) as bar:
        evaluation = evaluate_match(_Counted(match, bar), reference.dataset(), settings)
    rows = np.flatnonzero(evaluation.used)
    collided = np.asarray(evaluation.rollout.collision, dtype=bool)
    free = ~evaluation.bvp_collision
    collisions, states = int((collided & free).sum()), int(free.sum())
    classes = reference.interaction_class[rows][free]
    metrics = evaluation.metrics
    return {
        "avoidable_collision_rate": collisions / states if states else None,
        "avoidable_collision_interval": list(wilson_interval(collisions, states)) if states else None,
        "avoidable_collisions": collisions,
        "collision_free_states": states,
        "avoidable_collision_states": rows[collided & free].tolist(),
        "raw_collision_fraction": metrics["raw_collision_fraction"],
        "closed_loop_collisions": metrics["n_closed_loop_collision"],
        "states": metrics["n_states"],
        "unconverged_states": metrics["n_unconverged"],
        "equilibrium_collisions": metrics["n_bvp_collision"],
        "cost_gap_mean": metrics["cost_gap_mean"],
        "cost_gap_mean_collision_free": metrics["cost_gap_mean_collision_free"],
        "avoidable_collisions_by_class": {
            name: {"states": int((classes == index).sum()), "collisions": int((collided[free] & (classes == index)).sum())}
            for index, name in enumerate(reference.class_names)},
    }


def score(game: Game, agent: Any, other: Any = None, domain: str = "gt",
          settings: EvaluationSettings = EvaluationSettings(), first: int | None = None,
          folder: str | os.PathLike = catalogue.FOLDER, progress: bool = False) -> dict:
    """JSON-ready score of ``agent`` as player_0 and ``other`` (default: ``agent``) as player_1 on the shipped
    reference set of ``game`` and ``domain`` (its ``first`` states only, if given); agents are specs
    (:data:`training.benchmark.agents.SPEC_FORMS`) or agent objects."""
    start = time.perf_counter()
    reference, entry = catalogue.load(game, domain, folder)
    if first is not None:
        reference = reference.take(slice(0, first))
    players = (resolve(agent, game),) * 2 if other is None else (resolve(agent, game), resolve(other, game))
    match = Match(game, players[0].controller, players[1].controller)
    result = {
        "reference_set": {"name": entry["name"], "version": entry["version"], "file": entry["file"],
                          "sha256": entry["sha256"], "domain": domain, "states": len(reference),
                          "source": entry["source"]["path"]},
        "game": game_parameters(game),
        "agents": {"player_0": players[0].description, "player_1": players[1].description},
        "settings": {**dataclasses.asdict(settings), "collision_check_s": settings.dt / settings.samples,
                     "first": first},
        **outcomes(reference, match, settings, progress),
    }
    result["wall_s"] = time.perf_counter() - start
    return result
