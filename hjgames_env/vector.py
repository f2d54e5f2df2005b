"""A Gymnasium ``VectorEnv`` over the batched simulator: B games, each player of each game one sub-env slot.

Slot ``2 b + i`` is player i of game b (the layout SuperSuit's ``pettingzoo_env_to_vec_env_v1`` uses), so
one policy with parameter sharing acts for every player. Observations, actions, rewards and spaces are those of
the parallel env (:class:`~hjgames_env.env.GameEnv`) with the same ``normalize``, ``indicator`` and
``reward_scale``: physical units by default, learner units of :class:`~hjgames_env.scaling.Scaling` with
``normalize=True``, a player flag by default exactly in asymmetric games.
All B games run in lock-step and end together at the horizon (truncation); the next ``step`` resets them
(Gymnasium's next-step autoreset: that step's actions are ignored, rewards are 0). A collision does not end a game
(the parallel env's default ``terminate_on_collision=False``).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from .env import RESET_OPTIONS, GameEnv, check_options, fresh_generator_on_copy
from .games import Game, outside_bounds_message, sample_states, state_dim
from .scaling import real_array
from .simulator import BatchedSimulator


class GameVectorEnv(VectorEnv):
    """``2 * games`` agent slots of ``game`` stepped together; reward -reward_scale (running cost + g_i at T)."""

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, game: Game | str, games: int = 512, *, dt: float = 0.02, horizon: float | None = None,
                 init_domain: str = "gt", samples: int = 8, normalize: bool = False, indicator: bool | None = None,
                 reward_scale: float | None = None, **game_parameters: Any) -> None:
        if isinstance(games, bool) or int(games) != games or games < 1:
            raise ValueError(f"games must be a positive integer, got {games!r}")
        games = int(games)
        template = GameEnv(game, dt=dt, horizon=horizon, init_domain=init_domain, samples=samples,
                           normalize=normalize, indicator=indicator, reward_scale=reward_scale, **game_parameters)
        self.game = template.game
        self.scaling = template.scaling
        self.normalize, self.indicator = template.normalize, template.indicator
        self.reward_scale = template.reward_scale
        self.init_domain = init_domain
        self.games = games
        self.num_envs = 2 * games
        self.single_observation_space = template.observation_space("player_0")
        self.single_action_space = template.action_space("player_0")
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.simulator = BatchedSimulator(self.game, dt, template.horizon, samples)
        self._needs_reset = True
        self._rng: np.random.Generator | None = np.random.default_rng()
        self._seeded = False

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        """Draw B initial states (or take ``options["state"]`` of shape (B, n)); returns (obs (2B, size), {})."""
        options = check_options(options, RESET_OPTIONS)
        if seed is not None:
            self._rng, self._seeded = np.random.default_rng(seed), True
        elif self._rng is None:
            self._rng = np.random.default_rng()
        states = options.get("state")
        if states is None:
            states = sample_states(self.game, self.init_domain, self.games, self._rng)
        else:
            states = real_array(states, "options['state']")
            if states.shape != (self.games, state_dim(self.game)):
                raise ValueError(f"options['state'] must have shape {(self.games, state_dim(self.game))}, "
                                 f"got {states.shape}")
            if not np.isfinite(states).all():
                raise ValueError("options['state'] must be finite")
            for row in states:
                outside = outside_bounds_message(self.game, row)
                if outside is not None:
                    raise ValueError(f"options['state'] has a row outside {self.game.name}'s state bounds: {outside}")
        self.simulator.reset(states)
        self._needs_reset = False
        return self._observations(), {}

    def _observations(self) -> np.ndarray:
        """Every slot's observation ``(2B, size)`` float32, mapped as the parallel env maps it."""
        both = self.simulator.observations()  # (B, 2, 1 + n) physical
        if self.normalize or self.indicator:
            both = self.scaling.observations(both)
        return both.reshape(self.num_envs, -1)

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
        """actions ``(2B, m)`` in this env's units -> (obs (2B, size), rewards (2B,), terminations, truncations,
        infos of per-slot arrays ``collision``, ``collision_margin``)."""
        if self._needs_reset:
            observations, _ = self.reset()
            false = np.zeros(self.num_envs, dtype=bool)
            return observations, np.zeros(self.num_envs), false, false.copy(), {}
        actions = real_array(actions, "actions")
        if actions.shape != self.action_space.shape:
            raise ValueError(f"actions must have shape {self.action_space.shape}, got {actions.shape}")
        controls = actions.reshape(self.games, 2, -1)
        result = self.simulator.step(self.scaling.action(controls) if self.normalize else controls)
        cost = result.cost
        if self.simulator.done:
            cost = cost + self.simulator.terminal_cost()
            self._needs_reset = True
        truncations = np.full(self.num_envs, self.simulator.done)
        infos = {"collision": np.repeat(result.collision, 2), "collision_margin": np.repeat(result.margin, 2)}
        return (self._observations(), -self.reward_scale * cost.reshape(-1), np.zeros(self.num_envs, dtype=bool),
                truncations, infos)

    def state(self) -> np.ndarray:
        """The B joint physical states ``(B, n)``."""
        return self.simulator.state.copy()

    def __getstate__(self) -> dict:
        return fresh_generator_on_copy(self.__dict__.copy())


def vector_env(game: str, games: int = 512, **kwargs: Any) -> GameVectorEnv:
    """``GameVectorEnv(game, games, **kwargs)``: Gymnasium vector env of 2 * games agent slots."""
    return GameVectorEnv(game, games, **kwargs)


__all__ = ["GameVectorEnv", "vector_env"]
