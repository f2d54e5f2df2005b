"""The intersection with incomplete information: each car knows its own type, not the other's (paper §IV-A).

A PettingZoo ``ParallelEnv`` composed over one :class:`~hjgames_env.env.GameEnv` per type pair (the true
pair's game sets the rewards).

=====================  ==========================================================================
Agents                 ``player_0``, ``player_1`` (as ``intersection_v0``)
Observation (float32)  ``[time_to_go, d_own, v_own, d_other, v_other, own_aggressive]``; the last entry is
                       1 if the player's own type is ``a`` and 0 if ``na``; the other's type is not shown
Action, reward         as ``intersection_v0``, with the true types' penalties (theta = 1 ``a``, 5 ``na``)
=====================  ==========================================================================

**Types.** ``reset(options={"types": ("a", "na")})`` or, without it, each player is aggressive with
probability ``aggressive_probability`` (seeded by ``reset(seed=...)``); ``options["state"]`` as
``intersection_v0``; ``options["prior"]`` (Pr(theta_i = a) for i = 1, 2) overrides ``prior``.

**Beliefs.** With a ``belief`` model (e.g. :class:`controllers.belief.BeliefAgents`; anything with
``reset(true_types, prior, count)`` and ``observe(time_to_go (1,), state (1, n), controls (1, 2, m)) -> (1, 2)``
beliefs Pr(theta_i = a) held by the other player) the model is updated on the applied actions after every step,
and each player's ``infos`` carry ``belief`` = its current Pr(the other is aggressive). ``infos`` also carry
``type`` (the player's own type) and everything ``intersection_v0`` reports. Without a model there is no
``belief`` entry.

**Version history.** v0: first release.

>>> env = IncompleteInformationEnv(belief=agents)   # agents = controllers.belief.BeliefAgents(...)
>>> observations, infos = env.reset(seed=0, options={"types": ("na", "a")})
"""

from __future__ import annotations

from typing import Any, Protocol

import gymnasium
import numpy as np
from pettingzoo import ParallelEnv

from .env import GameEnv, check_options, fresh_generator_on_copy
from .games import AGENTS, TYPE_FACTORS, TYPE_PAIRS, sample_states

TYPES = tuple(TYPE_FACTORS)

#: Keys ``reset(options=...)`` accepts.
RESET_OPTIONS = ("types", "prior", "state")


class BeliefModel(Protocol):
    """What the wrapper updates: beliefs ``(B, 2)`` with [:, i] = Pr(theta_i = a) held by the other player."""

    def reset(self, true_types: tuple[str, str], prior: Any, count: int) -> None:
        """Start ``count`` games with these true types and priors."""

    def observe(self, time_to_go: np.ndarray, state: np.ndarray, controls: np.ndarray) -> np.ndarray:
        """Update on the actions ``(B, 2, m)`` taken at (tau (B,), x (B, n)); returns the beliefs ``(B, 2)``."""


class IncompleteInformationEnv(ParallelEnv):
    """The intersection where each player observes its own type but not the other's (see the module card)."""

    metadata = {"render_modes": ["human", "rgb_array"], "name": "intersection_incomplete_v0", "render_fps": 50,
                "is_parallelizable": True}

    def __init__(self, belief: BeliefModel | None = None, *, aggressive_probability: float = 0.5,
                 prior: tuple[float, float] = (0.5, 0.5), render_mode: str | None = None, **env_arguments: Any) -> None:
        if "types" in env_arguments:
            raise ValueError("the true types come from reset(options={'types': ...}) or are sampled, not 'types'")
        if not 0.0 <= aggressive_probability <= 1.0:
            raise ValueError(f"aggressive_probability must lie in [0, 1], got {aggressive_probability}")
        self.prior = _check_prior(prior)
        self.belief = belief
        self.aggressive_probability = float(aggressive_probability)
        for name in ("normalize", "indicator"):
            if name in env_arguments:
                raise ValueError(f"{name} is not available on the incomplete-information env (its observations "
                                 "carry the own-type entry instead of a player flag)")
        self.envs = {pair: GameEnv("intersection", types=pair, render_mode=render_mode, indicator=False,
                                   **env_arguments) for pair in TYPE_PAIRS}
        self.env = self.envs[TYPE_PAIRS[0]]
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": self.env.metadata["render_fps"]}
        self.possible_agents = list(AGENTS)
        self.agents: list[str] = []
        self.state_space = self.env.state_space
        self.types: tuple[str, str] = TYPE_PAIRS[0]
        inner = self.env.observation_space(AGENTS[0])
        low = np.append(inner.low, 0.0).astype(np.float32)
        high = np.append(inner.high, 1.0).astype(np.float32)
        self._observation_space = gymnasium.spaces.Box(low, high, dtype=np.float32)
        self._rng: np.random.Generator | None = np.random.default_rng()
        self._seeded = False
        self._beliefs: np.ndarray | None = None

    def observation_space(self, agent: str) -> gymnasium.spaces.Box:
        return self._observation_space

    def action_space(self, agent: str) -> gymnasium.spaces.Box:
        return self.env.action_space(agent)

    def state(self) -> np.ndarray:
        """Joint physical state x (n,), float64 (a copy)."""
        return self.env.state()

    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        """Draw or take the true types, start the true pair's env, reset the belief model."""
        options = check_options(options, RESET_OPTIONS)
        if seed is not None:
            self._rng, self._seeded = np.random.default_rng(seed), True
        elif self._rng is None:
            self._rng = np.random.default_rng()
        types = options.get("types")
        if types is None:
            types = tuple(TYPES[int(self._rng.random() >= self.aggressive_probability)] for _ in AGENTS)
        types = tuple(types)
        if types not in TYPE_PAIRS:
            raise ValueError(f"options['types'] must be two of {TYPES}, got {types!r}")
        prior = _check_prior(options.get("prior", self.prior))
        self.types = types
        self.env = self.envs[types]
        state = options.get("state")
        if state is None:
            state = sample_states(self.env.game, self.env.init_domain, 1, self._rng)[0]
        observations, infos = self.env.reset(options={"state": state})
        self.agents = list(self.env.agents)
        self._beliefs = None
        if self.belief is not None:
            self.belief.reset(types, prior, 1)
            self._beliefs = np.array(prior, dtype=np.float64)
        return self._observations(observations), self._infos(infos)

    def step(self, actions: dict) -> tuple[dict, dict, dict, dict, dict]:
        """Step the true pair's env, then update the beliefs on the applied actions."""
        time_to_go = self.env.horizon - self.env.time
        before = self.env.state()
        observations, rewards, terminations, truncations, infos = self.env.step(actions)
        if self.belief is not None:
            applied = np.stack([infos[agent]["action"] for agent in AGENTS])
            beliefs = self.belief.observe(np.array([time_to_go]), before[None], applied[None])
            self._beliefs = np.array(beliefs, dtype=np.float64).reshape(2)
        self.agents = list(self.env.agents)
        return self._observations(observations), rewards, terminations, truncations, self._infos(infos)

    def _observations(self, observations: dict) -> dict:
        return {agent: np.append(observation, np.float32(self.types[AGENTS.index(agent)] == "a")).astype(np.float32)
                for agent, observation in observations.items()}

    def _infos(self, infos: dict) -> dict:
        result = {}
        for index, agent in enumerate(AGENTS):
            info = {**infos[agent], "type": self.types[index]}
            if self._beliefs is not None:
                info["belief"] = float(self._beliefs[1 - index])  # Pr(the other player is aggressive)
            result[agent] = info
        return result

    def render(self) -> np.ndarray | None:
        return self.env.render()

    def close(self) -> None:
        for env in self.envs.values():
            env.close()

    def __getstate__(self) -> dict:
        return fresh_generator_on_copy(self.__dict__.copy())

    def __str__(self) -> str:
        return self.metadata["name"]


def _check_prior(prior) -> tuple[float, float]:
    values = np.asarray(prior, dtype=np.float64)
    if values.shape != (2,) or not (np.all(values >= 0) and np.all(values <= 1)):
        raise ValueError(f"prior must be two probabilities Pr(theta_i = a), got {prior!r}")
    return float(values[0]), float(values[1])


def parallel_env(**kwargs: Any) -> IncompleteInformationEnv:
    """The incomplete-information intersection as a PettingZoo ParallelEnv (see this module's docstring)."""
    return IncompleteInformationEnv(**kwargs)
