"""A value policy as a Stable-Baselines3-style player: ``predict(observation, ...)`` in an env's own units.

Wraps a :class:`~controllers.policy.ValuePolicy` and the :class:`~hjgames_env.scaling.Scaling` of the env it plays
(physical or ``normalize=True``, with or without the player flag), so it sits wherever an SB3 model's ``predict``
is called: a SuperSuit vector env, a PettingZoo loop, a Gymnasium view.

>>> env = lane_change_v0.parallel_env(normalize=True)
>>> player = ValuePredictor.for_env(ValuePolicy.pretrained("lane_change"), env)
>>> actions, _ = player.predict(observations)      # (B, size) in [-1, 1] units -> (B, m) in [-1, 1]
"""

from __future__ import annotations

from typing import Any

import numpy as np

from hjgames_env.env import GameEnv
from hjgames_env.games import AGENTS, swap_players
from hjgames_env.scaling import Scaling
from hjgames_env.single_agent import SingleAgentEnv

from .policy import ValuePolicy


class ValuePredictor:
    """u = the value policy's control of the observing player, read and written in ``scaling``'s units.

    The player of each observation is read off its flag where there is one, else it is ``agent`` (in a symmetric
    game either player's ego-first observation is a joint state of the same game, so both act alike).
    """

    def __init__(self, policy: ValuePolicy, scaling: Scaling, agent: str = AGENTS[0]) -> None:
        if agent not in AGENTS:
            raise ValueError(f"agent must be one of {list(AGENTS)}, got {agent!r}")
        policy.check_game(scaling.game)
        self.policy, self.scaling, self.agent = policy, scaling, agent

    @classmethod
    def for_env(cls, policy: ValuePolicy, env: Any, agent: str | None = None) -> "ValuePredictor":
        """The predictor of a GameEnv or a Gymnasium view (its learner unless ``agent``), wrappers allowed."""
        base = getattr(env, "unwrapped", env)
        if isinstance(base, SingleAgentEnv):
            return cls(policy, base.scaling, base.learner if agent is None else agent)
        if isinstance(base, GameEnv):
            return cls(policy, base.scaling, AGENTS[0] if agent is None else agent)
        raise ValueError(f"for_env needs a hjgames GameEnv or SingleAgentEnv, got {type(env).__name__}; build "
                         "ValuePredictor(policy, env.scaling) from the parallel env the vector env was made of")

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, None]:
        """SB3's signature: observations ``(size,)`` or ``(B, size)`` -> (actions (m,) or (B, m) float32, None)."""
        observation = np.asarray(observation, dtype=np.float64)
        single = observation.ndim == 1
        batch = observation[None] if single else observation
        if batch.ndim != 2 or batch.shape[-1] != self.scaling.observation_size:
            raise ValueError(f"observations must have shape ({self.scaling.observation_size},) or "
                             f"(B, {self.scaling.observation_size}), got {observation.shape}")
        players = self.scaling.agent_indices(batch, default=AGENTS.index(self.agent))
        time_to_go, states = np.empty(len(batch)), np.empty((len(batch), batch.shape[-1] - 1 - self.scaling.indicator))
        for index in (0, 1):
            rows = players == index
            physical = self.scaling.physical_observation(batch[rows], index)
            time_to_go[rows] = physical[:, 0]
            states[rows] = physical[:, 1:] if index == 0 else swap_players(physical[:, 1:])
        controls = self.policy.controls(time_to_go, states)[np.arange(len(batch)), players]
        actions = np.clip(self.scaling.unit_action(controls), -1.0, 1.0) if self.scaling.normalize else controls
        actions = actions.astype(np.float32)
        return (actions[0] if single else actions), None


__all__ = ["ValuePredictor"]
