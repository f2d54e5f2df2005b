"""Single-agent Gymnasium view of a two-player game: one player learns, the other is a fixed controller.

=====================  ==========================================================================
Agent                  ``learner`` (``"player_0"`` default or ``"player_1"``) of :class:`~hjgames_env.env.GameEnv`
Observation (float32)  the learner's ego-first ``[time_to_go, own state, other state]``; with ``normalize``
                       (default) mapped by the game's ``hj`` box onto about [-1, 1] (tau -> 2 tau / T - 1),
                       plus a player flag (-1 player_0, +1 player_1) when ``indicator`` (default: asymmetric games),
                       in either unit; a finite Box (:mod:`hjgames_env.scaling`), as the parallel env's
Action (float32)       the learner's control; with ``normalize`` in [-1, 1] (affine onto the control bounds),
                       else physical units in the game's bounds
Opponent               ``"idle"`` (zero-cost control argmin_u l_j: constant speed / hover), ``"random"``, an
                       object with ``act(agent, observation)`` (a :class:`controllers.ValuePolicy`, a trained
                       RL adapter) or any callable ``observation -> action`` on the opponent's own ego-first
                       observation in physical units
=====================  ==========================================================================

**Reward** ``-reward_scale * cost_learner`` of the step (running cost, plus terminal cost at the horizon);
``reward_scale`` defaults to 0.01 with ``normalize`` (:data:`hjgames_env.scaling.REWARD_SCALE`, as the parallel
env's ``normalize=True`` and the RL baselines) and to 1 (reward = -cost) without.

**Episode end** as the parallel env: truncated at the horizon, terminated on a collision when
``terminate_on_collision``. ``info`` holds the parallel env's info of the learner plus ``opponent_action``,
``opponent_reward`` (unscaled -cost of the opponent) and ``costs`` (both players' accumulated costs); the reset
info has the same keys, zero-filled.

**Arguments.** ``game`` (name or game object), ``opponent``, ``learner``, ``normalize=True``, ``indicator=None``,
``reward_scale=None`` (the default above), ``render_mode``; everything else goes to
:class:`~hjgames_env.env.GameEnv` (``types``,
``dt``, ``horizon``, ``init_domain``, ``terminate_on_collision``, ``samples``, game parameters).

**Version history.** v0: first release. Registered as ``hjgames/Intersection-v0``, ``hjgames/NarrowRoad-v0``,
``hjgames/LaneChange-v0``, ``hjgames/TwoDrones-v0`` (:mod:`hjgames_env.registration`), with
``max_episode_steps`` the horizon's steps at the default dt (pass ``max_episode_steps`` to ``gymnasium.make``
with another ``dt`` or ``horizon``, or -1 for none: the env truncates itself at the horizon).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium
import numpy as np

from .env import GameEnv
from .games import AGENTS
from .games import Game
from .scaling import Scaling, check_flag, default_reward_scale, real_array

OPPONENT_NAMES = ("idle", "random")


class SingleAgentEnv(gymnasium.Env):
    """Gymnasium env: ``learner`` acts, the opponent follows a fixed controller; see the module card."""

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 50}

    def __init__(self, game: Game | str = "intersection", *, opponent: Any = "idle", learner: str = "player_0",
                 normalize: bool = True, indicator: bool | None = None, reward_scale: float | None = None,
                 render_mode: str | None = None, **env_kwargs: Any) -> None:
        if learner not in AGENTS:
            raise ValueError(f"learner must be one of {list(AGENTS)}, got {learner!r}")
        normalize = check_flag("normalize", normalize)
        indicator = check_flag("indicator", indicator, allow_none=True)
        reward_scale = default_reward_scale(normalize) if reward_scale is None else reward_scale
        if isinstance(reward_scale, bool) or not (np.isfinite(reward_scale) and reward_scale > 0):
            raise ValueError(f"reward_scale must be a positive finite number, got {reward_scale!r}")
        if isinstance(opponent, str) and opponent not in OPPONENT_NAMES:
            raise ValueError(f"opponent must be one of {OPPONENT_NAMES}, an object with act(agent, observation) "
                             f"or a callable observation -> action; got {opponent!r}")
        if not isinstance(opponent, str) and not callable(opponent) and not callable(getattr(opponent, "act", None)):
            raise ValueError(f"opponent {type(opponent).__name__} is neither callable nor has act(agent, observation)")
        # The inner env stays in physical units: the opponent acts on its own physical observation.
        self.parallel_env = GameEnv(game, render_mode=render_mode, indicator=False, **env_kwargs)
        self.game = self.parallel_env.game
        self.learner, self.opponent_agent = learner, AGENTS[1 - AGENTS.index(learner)]
        self.opponent = opponent
        self.normalize = normalize
        self.scaling = Scaling(self.game, (not self.game.symmetric) if indicator is None else indicator, normalize)
        self.reward_scale = float(reward_scale)
        self.render_mode = render_mode
        self.metadata = {key: value for key, value in self.parallel_env.metadata.items() if key != "is_parallelizable"}
        self.metadata["name"] = f"{self.game.name}_single_agent_v0"
        self.action_space = self.scaling.action_space()
        self.observation_space = self.scaling.observation_space()
        self._opponent_space = self.parallel_env.action_space(self.opponent_agent)
        check = getattr(opponent, "check_env", None)
        if callable(check):  # a value policy refuses an env of another game or other types
            check(self.parallel_env)
        self._observations: dict[str, np.ndarray] = {}
        self._costs = np.zeros(2)

    def _learner_observation(self) -> np.ndarray:
        return self.scaling.observation(self._observations[self.learner], AGENTS.index(self.learner))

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
        info = {**infos[self.learner], "opponent_action": infos[self.opponent_agent]["action"],
                "opponent_reward": 0.0, "costs": self._costs.copy()}
        return self._learner_observation(), info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        """Learner acts ``action``, the opponent its controller's action; both held for dt."""
        action = real_array(action, "action")
        if action.shape != self.action_space.shape:
            raise ValueError(f"action must have shape {self.action_space.shape}, got {action.shape}")
        control = self.scaling.control(action)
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


__all__ = ["OPPONENT_NAMES", "Scaling", "SingleAgentEnv"]  # Scaling lives in hjgames_env.scaling
