"""Single-agent Gymnasium view of a two-player game: one player learns, the other is a fixed controller.

=====================  ==========================================================================
Agent                  ``learner`` (``"player_0"`` default or ``"player_1"``) of :class:`~hjgames_env.env.GameEnv`
Observation (float32)  the learner's ego-first ``[time_to_go, own state, other state]``; with ``normalize``
                       (default) mapped by the game's ``hj`` box onto about [-1, 1] (tau -> 2 tau / T - 1),
                       plus a player flag (-1 player_0, +1 player_1) when ``indicator`` (default: asymmetric games)
Action (float32)       the learner's control; with ``normalize`` in [-1, 1] (affine onto the control bounds),
                       else physical units in the game's bounds
Opponent               ``"idle"`` (zero-cost control argmin_u l_j: constant speed / hover), ``"random"``, an
                       object with ``act(agent, observation)`` (a :class:`controllers.ValuePolicy`, a trained
                       RL adapter) or any callable ``observation -> action`` on the opponent's own ego-first
                       observation in physical units
=====================  ==========================================================================

**Reward** ``-reward_scale * cost_learner`` of the step (running cost, plus terminal cost at the horizon),
the parallel env's reward times ``reward_scale`` (default 1: reward = -cost; penalties reach b = 1e4 per second).

**Episode end** as the parallel env: truncated at the horizon, terminated on a collision when
``terminate_on_collision``. ``info`` holds the parallel env's info of the learner plus ``opponent_action``,
``opponent_reward`` (unscaled -cost of the opponent) and ``costs`` (both players' accumulated costs).

**Arguments.** ``game`` (name or game object), ``opponent``, ``learner``, ``normalize=True``, ``indicator=None``,
``reward_scale=1.0``, ``render_mode``; everything else goes to :class:`~hjgames_env.env.GameEnv` (``types``,
``dt``, ``horizon``, ``init_domain``, ``terminate_on_collision``, ``samples``, game parameters).

**Version history.** v0: first release. Registered as ``hjgames/Intersection-v0``, ``hjgames/NarrowRoad-v0``,
``hjgames/LaneChange-v0``, ``hjgames/TwoDrones-v0`` (:mod:`hjgames_env.registration`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import gymnasium
import numpy as np

from .env import AGENTS, GameEnv, ego_permutation
from .games import Game, state_dim

OPPONENT_NAMES = ("idle", "random")


@dataclasses.dataclass(frozen=True)
class Scaling:
    """Affine maps between physical and learner units: observations by the hj box, actions onto [-1, 1]."""

    game: Game
    indicator: bool = False  # append a player flag (-1 player_0, +1 player_1) to the observation

    @property
    def observation_size(self) -> int:
        return 1 + state_dim(self.game) + int(self.indicator)

    def _observation_affine(self, agent_index: int) -> tuple[np.ndarray, np.ndarray]:
        box = self.game.domains["hj"]
        center = np.concatenate([[0.5 * self.game.horizon], box.center])[ego_permutation(self.game)[agent_index]]
        half = np.concatenate([[0.5 * self.game.horizon], box.half_width])[ego_permutation(self.game)[agent_index]]
        return center, half

    def observation(self, observation: np.ndarray, agent_index: int) -> np.ndarray:
        """Ego-first physical observation ``(..., 1 + n)`` -> learner units ``(..., 1 + n [+ 1])`` float32."""
        center, half = self._observation_affine(agent_index)
        scaled = (np.asarray(observation, dtype=np.float64) - center) / half
        if self.indicator:
            flag = np.full(scaled.shape[:-1] + (1,), -1.0 if agent_index == 0 else 1.0)
            scaled = np.concatenate([scaled, flag], axis=-1)
        return scaled.astype(np.float32)

    def action(self, unit_action: np.ndarray) -> np.ndarray:
        """Learner action in [-1, 1] ``(..., m)`` -> physical control, low + (a + 1) (high - low) / 2 (clipped)."""
        low, high = np.asarray(self.game.control_low), np.asarray(self.game.control_high)
        unit = np.clip(np.asarray(unit_action, dtype=np.float64), -1.0, 1.0)
        return low + 0.5 * (unit + 1.0) * (high - low)

    def unit_action(self, control: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`action` on the control box ``(..., m)``."""
        low, high = np.asarray(self.game.control_low), np.asarray(self.game.control_high)
        return 2.0 * (np.asarray(control, dtype=np.float64) - low) / (high - low) - 1.0


class SingleAgentEnv(gymnasium.Env):
    """Gymnasium env: ``learner`` acts, the opponent follows a fixed controller; see the module card."""

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 50}

    def __init__(self, game: Game | str = "intersection", *, opponent: Any = "idle", learner: str = "player_0",
                 normalize: bool = True, indicator: bool | None = None, reward_scale: float = 1.0,
                 render_mode: str | None = None, **env_kwargs: Any) -> None:
        if learner not in AGENTS:
            raise ValueError(f"learner must be one of {list(AGENTS)}, got {learner!r}")
        if not (np.isfinite(reward_scale) and reward_scale > 0):
            raise ValueError(f"reward_scale must be a positive finite number, got {reward_scale!r}")
        if isinstance(opponent, str) and opponent not in OPPONENT_NAMES:
            raise ValueError(f"opponent must be one of {OPPONENT_NAMES}, an object with act(agent, observation) "
                             f"or a callable observation -> action; got {opponent!r}")
        if not isinstance(opponent, str) and not callable(opponent) and not callable(getattr(opponent, "act", None)):
            raise ValueError(f"opponent {type(opponent).__name__} is neither callable nor has act(agent, observation)")
        self.parallel_env = GameEnv(game, render_mode=render_mode, **env_kwargs)
        self.game = self.parallel_env.game
        self.learner, self.opponent_agent = learner, AGENTS[1 - AGENTS.index(learner)]
        self.opponent = opponent
        self.normalize = bool(normalize)
        self.scaling = Scaling(self.game, (not self.game.symmetric) if indicator is None else bool(indicator))
        self.reward_scale = float(reward_scale)
        self.render_mode = render_mode
        self.metadata = {**self.parallel_env.metadata, "name": f"{self.game.name}_single_agent_v0"}
        raw_space = self.parallel_env.action_space(learner)
        if self.normalize:
            m = raw_space.shape[0]
            self.action_space = gymnasium.spaces.Box(-1.0, 1.0, (m,), dtype=np.float32)
            low = np.full(self.scaling.observation_size, -np.inf, dtype=np.float32)
            high = np.full(self.scaling.observation_size, np.inf, dtype=np.float32)
            low[0], high[0] = -1.0, 1.0  # time to go, 2 tau / T - 1
            if self.scaling.indicator:
                low[-1], high[-1] = -1.0, 1.0
            self.observation_space = gymnasium.spaces.Box(low, high, dtype=np.float32)
        else:
            if self.scaling.indicator:
                raise ValueError("indicator needs normalize=True (the flag lives in learner units)")
            self.action_space = raw_space
            self.observation_space = self.parallel_env.observation_space(learner)
        self._opponent_space = self.parallel_env.action_space(self.opponent_agent)
        self._observations: dict[str, np.ndarray] = {}
        self._costs = np.zeros(2)

    def _learner_observation(self) -> np.ndarray:
        observation = self._observations[self.learner]
        if not self.normalize:
            return observation
        return self.scaling.observation(observation, AGENTS.index(self.learner))

    def _opponent_action(self) -> np.ndarray:
        observation = self._observations[self.opponent_agent]
        if isinstance(self.opponent, str) and self.opponent == "random":
            return self._opponent_space.sample()
        if isinstance(self.opponent, str):  # idle: argmin_u l_j(u), the optimal control with zero costate
            state = self.parallel_env.state()
            control = self.game.optimal_control(state, np.zeros((2, len(state))))
            return control[AGENTS.index(self.opponent_agent)]
        act: Callable | None = getattr(self.opponent, "act", None)
        if callable(act):
            return np.asarray(act(self.opponent_agent, observation), dtype=np.float64)
        return np.asarray(self.opponent(observation), dtype=np.float64)

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        """Reset the parallel env (``options["state"]`` = a physical joint state, optional); learner observation."""
        super().reset(seed=seed)
        if seed is not None:
            self._opponent_space.seed(seed + 1)
        self._observations, infos = self.parallel_env.reset(seed=seed, options=options)
        self._costs = np.zeros(2)
        return self._learner_observation(), dict(infos[self.learner])

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        """Learner acts ``action``, the opponent its controller's action; both held for dt."""
        action = np.asarray(action, dtype=np.float64)
        if action.shape != self.action_space.shape:
            raise ValueError(f"action must have shape {self.action_space.shape}, got {action.shape}")
        control = self.scaling.action(action) if self.normalize else action
        opponent_action = self._opponent_action()
        actions = {self.learner: control, self.opponent_agent: opponent_action}
        self._observations, rewards, terminations, truncations, infos = self.parallel_env.step(actions)
        self._costs -= [rewards[AGENTS[0]], rewards[AGENTS[1]]]
        info = {**infos[self.learner], "opponent_action": infos[self.opponent_agent]["action"],
                "opponent_reward": rewards[self.opponent_agent], "costs": self._costs.copy()}
        reward = self.reward_scale * float(rewards[self.learner])
        return (self._learner_observation(), reward, bool(terminations[self.learner]),
                bool(truncations[self.learner]), info)

    def state(self) -> np.ndarray:
        """Joint physical state x (n,)."""
        return self.parallel_env.state()

    def render(self) -> np.ndarray | None:
        return self.parallel_env.render()

    def close(self) -> None:
        self.parallel_env.close()


__all__ = ["OPPONENT_NAMES", "Scaling", "SingleAgentEnv"]
