"""Agent specs: the text forms that name a benchmark player, resolved to a batched controller of a game.

- ``pretrained:<method>`` (``pretrained:hl``, ``pretrained:sl``): the game's shipped checkpoint
  (:mod:`controllers.pretrained`) as a :class:`~controllers.ValuePolicy`;
- ``idle``: each player's zero-cost control argmin_u l_i (constant speed, hover);
- ``module:factory``: ``factory(game)`` from an importable module, returning a controller
  (``controls(time_to_go (B,), state (B, n)) -> (B, 2, m)``), a PettingZoo-style agent
  (``{agent: observation} -> {agent: action}``) or a per-agent callable (``observation -> action``); observations and
  actions as the PettingZoo env's defaults (physical units, the player flag in asymmetric games). Which of the two
  callables it is, is read off one call on a dictionary of observations: a dictionary back means PettingZoo-style;
- ``PATH.zip``: a Stable-Baselines3 model trained in learner units (``normalize=True``, the default player flag), as
  ``hjgames baseline`` trains one; PPO, SAC or TD3, read off the saved policy's class.
"""

from __future__ import annotations

import dataclasses
import importlib
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from hjgames_env.games import AGENTS, Game
from training.experiments.baseline_evaluation import (ObservationController, ParallelAgentController, as_controller,
                                                      env_observations)

#: The accepted forms, for error messages and --help.
SPEC_FORMS = ("pretrained:<method> (e.g. pretrained:hl, pretrained:sl), idle, module:factory (a function of the game "
              "returning an agent), or PATH.zip (a Stable-Baselines3 model)")
#: The figures of a shipped checkpoint's own evaluation rows (its metadata) copied into its description.
RECORDED = ("test_set", "swap_players", "collision_rate", "n_collision_free_equilibria", "n_closed_loop_collision",
            "raw_collision_fraction", "n_states")
_FACTORY = re.compile(r"[A-Za-z_][\w.]*:[A-Za-z_]\w*")


@dataclasses.dataclass(frozen=True)
class Agent:
    """A resolved player: its batched controller and a JSON-ready description of what the spec named."""

    controller: Any  # controls(time_to_go (B,), state (B, n)) -> (B, 2, m)
    description: dict


def resolve(spec: Any, game: Game) -> Agent:
    """The player named by ``spec`` (one of :data:`SPEC_FORMS`, or an agent object as a factory returns) for
    ``game``; ValueError naming the accepted forms otherwise."""
    if not isinstance(spec, str):
        return Agent(controller_of(spec, game), {"spec": type(spec).__name__, "kind": "object"})
    if spec == "idle":
        return Agent(as_controller("idle", game), {"spec": spec, "kind": "idle"})
    if spec.startswith("pretrained:"):
        return _pretrained(spec, game)
    if spec.endswith(".zip"):
        return _stable_baselines(spec, game)
    if _FACTORY.fullmatch(spec):
        return _factory(spec, game)
    raise ValueError(f"unknown agent spec {spec!r}: expected {SPEC_FORMS}")


def controller_of(agent: Any, game: Game) -> Any:
    """A batched controller of ``agent``: itself if it has ``controls``, else an adapter of a PettingZoo-style agent
    or of a per-agent callable (told apart by one call on the observations of the centre of the game's X_GT)."""
    if callable(getattr(agent, "controls", None)):
        return agent
    if not callable(agent):
        raise ValueError(f"{type(agent).__name__} is not an agent: expected a controller (controls(time_to_go, "
                         "state)), a PettingZoo-style agent (observations dict -> actions dict) or a per-agent "
                         "callable (observation -> action)")
    centre = np.asarray(game.domains["gt"].center, dtype=np.float64)[None]
    observations = env_observations(game, np.array([game.horizon]), centre)[0]
    try:
        answer = agent({name: observations[index] for index, name in enumerate(AGENTS)})
    except Exception:  # a per-agent callable need not accept a dictionary
        answer = None
    if isinstance(answer, Mapping):
        return ParallelAgentController(game, agent)
    return ObservationController(game, agent)


def _pretrained(spec: str, game: Game) -> Agent:
    from controllers import ValuePolicy
    from controllers import pretrained
    from training.benchmark.catalogue import sha256

    method = spec.split(":", 1)[1]
    path = pretrained.path(game, method=method)
    policy = ValuePolicy.load(path, game=game)
    recorded = {test: {key: metrics.get(key) for key in RECORDED}
                for test, metrics in policy.metadata.get("metrics", {}).items()}
    description = {"spec": spec, "kind": "pretrained", "file": path.name, "label": policy.metadata.get("label"),
                   "sha256": sha256(path.read_bytes()), "evaluation_rows": recorded}
    return Agent(policy, description)


def _stable_baselines(spec: str, game: Game) -> Agent:
    from stable_baselines3 import PPO, SAC, TD3
    from stable_baselines3.common.save_util import load_from_zip_file

    from training.benchmark.catalogue import sha256
    from training.experiments.baseline_evaluation import RLController
    from training.experiments.baselines import scaling_for

    path = Path(spec)
    if not path.is_file():
        raise FileNotFoundError(f"agent spec {spec!r}: no such model file")
    data, _, _ = load_from_zip_file(path, device="cpu")
    policy_class = data.get("policy_class")
    algorithm = next((candidate for candidate in (PPO, SAC, TD3) if isinstance(policy_class, type)
                      and issubclass(policy_class, tuple(candidate.policy_aliases.values()))), None)
    if algorithm is None:
        raise ValueError(f"agent spec {spec!r}: the saved policy {policy_class!r} is not one of PPO's, SAC's or TD3's")
    model = algorithm.load(path, device="cpu")
    scaling = scaling_for(game)
    if model.observation_space.shape != (scaling.observation_size,):
        raise ValueError(f"agent spec {spec!r}: the model observes {model.observation_space.shape}, but {game.name} "
                         f"in learner units gives ({scaling.observation_size},)")
    description = {"spec": spec, "kind": "stable_baselines3", "algorithm": algorithm.__name__,
                   "sha256": sha256(path.read_bytes())}
    return Agent(RLController(model, game, scaling), description)


def _factory(spec: str, game: Game) -> Agent:
    module_name, function_name = spec.split(":")
    try:
        module = importlib.import_module(module_name)
    except ImportError as error:
        raise ValueError(f"agent spec {spec!r}: cannot import {module_name!r} ({error}); expected {SPEC_FORMS}") \
            from None
    factory = getattr(module, function_name, None)
    if not callable(factory):
        raise ValueError(f"agent spec {spec!r}: {module_name} has no function {function_name!r}")
    return Agent(controller_of(factory(game), game), {"spec": spec, "kind": "factory"})
