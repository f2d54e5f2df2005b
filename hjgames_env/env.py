"""One generic PettingZoo ``ParallelEnv`` over any two-player game of :mod:`hjgames_env.games`.

Observation of player i (float32, ego-first): ``[time_to_go, own state block, other player's state block]``,
plus a player flag (-1 player_0, +1 player_1) when ``indicator`` (default: on in asymmetric games); with
``normalize`` in learner units (:mod:`hjgames_env.scaling`). The observation Box is finite: [0, T] x the game's
:func:`~hjgames_env.games.state_bounds`, mapped like the observations.
Action of player i (float32 Box, physical units in the game's control bounds, or [-1, 1] with ``normalize``);
out-of-range actions are clipped.
Reward of player i over one step of length dt: ``-reward_scale (int_t^{t+dt} l_i dt)`` and, at the horizon, also
``-reward_scale g_i(x(T))``; ``reward_scale`` defaults to 1 (physical) or 0.01 (``normalize``).
"""

from __future__ import annotations

import difflib
import math
import warnings
from collections.abc import Mapping
from typing import Any, ClassVar

import gymnasium
import numpy as np
from pettingzoo import AECEnv, ParallelEnv
from pettingzoo.utils.conversions import parallel_to_aec_wrapper
from pettingzoo.utils.wrappers import OrderEnforcingWrapper

from .games import (AGENTS, Game, clip_control, ego_observations, make_game, outside_bounds_message, sample_states,
                    state_bounds, state_dim, step)
from .scaling import Scaling, check_flag, default_reward_scale, real_array

#: Keys ``reset(options=...)`` accepts.
RESET_OPTIONS = ("state",)


def steps_to_horizon(horizon: float, dt: float) -> int:
    """Number of control periods in the horizon; ValueError unless horizon is a whole multiple of dt."""
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a positive finite number of seconds, got {dt!r}")
    if not (math.isfinite(horizon) and horizon > 0):
        raise ValueError(f"horizon must be a positive finite number of seconds, got {horizon!r}")
    count = round(horizon / dt)
    if count < 1 or abs(count * dt - horizon) > 1e-9 * max(1.0, horizon):
        raise ValueError(f"horizon {horizon} s must be a whole multiple of dt {dt} s")
    return count


def observation_names(game: Game) -> list[str]:
    """Names of the observation entries: time_to_go, own_<name>..., other_<name>..."""
    names = game.player_state_names
    return ["time_to_go", *(f"own_{name}" for name in names), *(f"other_{name}" for name in names)]


def check_options(options: Any, allowed: tuple[str, ...]) -> Mapping:
    """``options`` of a reset as a mapping (None -> {}); ValueError for a non-mapping or a misspelt key.

    A key close to an allowed one (``"State"``, ``"stat"``) is an error; any other unknown key is ignored with a
    warning, since PettingZoo's API tests reset with an option the env does not know (``{"options": 1}``).
    """
    if options is None:
        return {}
    if not isinstance(options, Mapping):
        raise ValueError(f"reset options must be a dict with keys from {list(allowed)}, got {type(options).__name__}")
    for key in options:
        if key in allowed:
            continue
        close = difflib.get_close_matches(str(key).lower(), allowed, n=1, cutoff=0.6)
        if close:
            raise ValueError(f"unknown reset option {key!r}: did you mean {close[0]!r}? "
                             f"The options are {list(allowed)}")
        warnings.warn(f"reset option {key!r} is not used by this env and is ignored; the options are {list(allowed)}",
                      stacklevel=3)
    return options


def fresh_generator_on_copy(state: dict) -> dict:
    """A pickled env's ``__dict__`` with its generator dropped unless it was seeded (so copies draw apart)."""
    if not state.get("_seeded", False):
        state["_rng"] = None
    return state


class GameEnv(ParallelEnv):
    """PettingZoo parallel env over ``game``: zero-order hold over ``dt`` with :func:`hjgames_env.games.step`.

    Both players end together: ``terminated`` on a collision when ``terminate_on_collision``, otherwise
    ``truncated`` at the horizon or after ``max_cycles`` steps. See the versioned modules for the env cards.
    A copy or unpickled env draws fresh randomness unless it was seeded with ``reset(seed=...)``.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "name": "hjgames_v0", "render_fps": 50,
                "is_parallelizable": True}
    #: The game of a versioned env class (``intersection_v0.ParallelEnv``); None for the generic class.
    default_game: ClassVar[str | None] = None

    def __init__(self, game: Game | str | None = None, *, render_mode: str | None = None,
                 max_cycles: int | None = None, dt: float = 0.02, horizon: float | None = None,
                 init_domain: str = "gt", terminate_on_collision: bool = False, samples: int = 8,
                 normalize: bool = False, indicator: bool | None = None, reward_scale: float | None = None,
                 **game_parameters: Any) -> None:
        game = self.default_game if game is None else game
        if game is None:
            raise ValueError("GameEnv needs a game: a name of hjgames_env.games.GAMES or a game object")
        if isinstance(game, str):
            if horizon is not None:
                game_parameters["horizon"] = horizon
            game = make_game(game, **game_parameters)
        elif game_parameters:
            raise ValueError(f"game parameters {sorted(game_parameters)} given with a game object")
        elif horizon is not None and horizon != game.horizon:
            import dataclasses

            game = dataclasses.replace(game, horizon=horizon)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        if init_domain not in game.domains:
            raise ValueError(f"init_domain must be one of {sorted(game.domains)}, got {init_domain!r}")
        if max_cycles is not None and (isinstance(max_cycles, bool) or int(max_cycles) != max_cycles
                                       or max_cycles < 1):
            raise ValueError(f"max_cycles must be a positive integer or None, got {max_cycles!r}")
        if samples < 2 or samples % 2:
            raise ValueError(f"samples must be even and >= 2, got {samples}")
        self.terminate_on_collision = check_flag("terminate_on_collision", terminate_on_collision)
        self.normalize = check_flag("normalize", normalize)
        indicator = check_flag("indicator", indicator, allow_none=True)
        reward_scale = default_reward_scale(self.normalize) if reward_scale is None else reward_scale
        if isinstance(reward_scale, bool) or not (np.isfinite(reward_scale) and reward_scale > 0):
            raise ValueError(f"reward_scale must be a positive finite number, got {reward_scale!r}")
        self.game = game
        self.dt = float(dt)
        self.horizon = float(game.horizon)
        self.horizon_steps = steps_to_horizon(self.horizon, self.dt)
        if max_cycles is not None and max_cycles > self.horizon_steps:
            raise ValueError(f"max_cycles {max_cycles} exceeds the {self.horizon_steps} steps of the horizon "
                             f"({self.horizon} s at dt {self.dt} s), where every episode ends; pass max_cycles <= "
                             f"{self.horizon_steps} or a longer horizon")
        self.max_cycles = self.horizon_steps if max_cycles is None else int(max_cycles)
        self.init_domain = init_domain
        self.samples = int(samples)
        self.reward_scale = float(reward_scale)
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "name": f"{game.name}_v0", "render_fps": round(1.0 / self.dt)}
        self.possible_agents = list(AGENTS)
        self.agents: list[str] = []
        self.scaling = Scaling(game, (not game.symmetric) if indicator is None else indicator, self.normalize)
        self.indicator = self.scaling.indicator
        n = state_dim(game)
        self._action_shape = (len(game.control_names),)
        observation_space, action_space = self.scaling.observation_space(), self.scaling.action_space()
        self._observation_spaces = {agent: observation_space for agent in AGENTS}
        self._action_spaces = {agent: action_space for agent in AGENTS}
        bounds = state_bounds(game)
        self.state_space = gymnasium.spaces.Box(np.asarray(bounds.low), np.asarray(bounds.high), dtype=np.float64)
        self._rng: np.random.Generator | None = np.random.default_rng()
        self._seeded = False
        self._state = np.full(n, np.nan)
        self._cycle = 0
        self._last_collision = False
        self._viewer = None

    def observation_space(self, agent: str) -> gymnasium.spaces.Box:
        return self._observation_spaces[agent]

    def action_space(self, agent: str) -> gymnasium.spaces.Box:
        return self._action_spaces[agent]

    @property
    def time(self) -> float:
        """Physical time t since reset."""
        return self._cycle * self.dt

    def state(self) -> np.ndarray:
        """Joint physical state x (n,), float64 (a copy)."""
        return self._state.copy()

    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        """Start from ``options["state"]`` (a physical joint state in :attr:`state_space`) or a draw."""
        options = check_options(options, RESET_OPTIONS)
        if seed is not None:
            self._rng, self._seeded = np.random.default_rng(seed), True
        elif self._rng is None:
            self._rng = np.random.default_rng()
        initial = options.get("state")
        if initial is None:
            state = sample_states(self.game, self.init_domain, 1, self._rng)[0]
        else:
            state = real_array(initial, "options['state']").copy()
            if state.shape != self.state_space.shape:
                raise ValueError(f"options['state'] must have shape {self.state_space.shape}, got {state.shape}")
            if not np.isfinite(state).all():
                raise ValueError(f"options['state'] must be finite, got {state}")
            outside = outside_bounds_message(self.game, state)
            if outside is not None:
                raise ValueError(f"options['state'] lies outside {self.game.name}'s state bounds (its sampling "
                                 f"boxes widened by STATE_MARGIN widths on each side and by its reach; "
                                 f"env.state_space): {outside}")
        state.flags.writeable = False
        self._state = state
        self._cycle = 0
        self.agents = list(AGENTS)
        margin = float(self.game.collision_margin(state))
        self._last_collision = margin < 0
        zeros = [0.0, 0.0]
        infos = self._infos(margin, zeros, zeros, zeros, np.zeros((2,) + self._action_shape), self.horizon)
        if self.render_mode == "human":
            self.render()
        return self._observations(self.horizon), infos

    def _infos(self, margin: float, running: list, control: list, terminal: list, applied: np.ndarray,
               time_to_go: float) -> dict[str, dict]:
        """Each player's info (the same keys at reset, zero-filled, and after a step; arrays are writable copies)."""
        return {
            agent: {"collision": margin < 0, "collision_margin": margin, "running_cost": running[index],
                    "control_cost": control[index], "penalty_cost": running[index] - control[index],
                    "terminal_cost": terminal[index], "action": applied[index].copy(), "state": self._state.copy(),
                    "time_to_go": time_to_go}
            for index, agent in enumerate(AGENTS)
        }

    def _observations(self, time_to_go: float) -> dict[str, np.ndarray]:
        both = ego_observations(time_to_go, self._state, np.float32)
        if self.normalize or self.indicator:
            both = self.scaling.observations(both)
        return {AGENTS[0]: both[0], AGENTS[1]: both[1]}

    def _controls(self, actions: Mapping) -> np.ndarray:
        """Validated joint control (2, m) in physical units, float64, before clipping."""
        if type(actions) is not dict and not isinstance(actions, Mapping):
            raise ValueError(f"actions must be a dict from agent name to action, got {type(actions).__name__}")
        if len(actions) != 2 or AGENTS[0] not in actions or AGENTS[1] not in actions:
            unknown = [key for key in actions if key not in AGENTS]
            if unknown:
                raise ValueError(f"unknown agent {unknown[0]!r} in actions; agents are {list(AGENTS)}")
            missing = [agent for agent in AGENTS if agent not in actions]
            raise ValueError(f"missing action for agent {missing[0]!r}")
        first, second = actions[AGENTS[0]], actions[AGENTS[1]]
        if (type(first) is np.ndarray and type(second) is np.ndarray and first.dtype.kind == "f"
                and second.dtype.kind == "f" and first.shape == self._action_shape == second.shape):
            controls = np.array((first, second), dtype=np.float64)  # the common case, checked in one go
        else:
            controls = np.empty((2,) + self._action_shape)
            for index, agent in enumerate(AGENTS):
                action = real_array(actions[agent], f"action of {agent!r}")
                if action.shape != self._action_shape:
                    raise ValueError(f"action of {agent!r} must have shape {self._action_shape}, got {action.shape}")
                controls[index] = action
        values = controls.ravel().tolist()
        if not all(map(math.isfinite, values)):
            bad = next(agent for agent, row in zip(AGENTS, controls) if not np.isfinite(row).all())
            raise ValueError(f"action of {bad!r} is not finite (NaN or inf): {actions[bad]!r}")
        return self.scaling.action(controls) if self.normalize else controls

    def step(self, actions: dict) -> tuple[dict, dict, dict, dict, dict]:
        """Hold both players' actions for dt; returns (observations, rewards, terminations, truncations, infos)."""
        if not self.agents:
            raise RuntimeError("the episode has ended (or reset was never called): call reset() first")
        controls = self._controls(actions)
        applied = clip_control(self.game, controls)
        result = step(self.game, self._state, applied, self.dt, self.samples)
        self._cycle += 1
        state = result.state
        state.flags.writeable = False
        self._state = state
        margin = float(result.margin)
        collision = margin < 0
        self._last_collision = collision
        running = result.cost.tolist()
        control = result.control_cost.tolist()
        at_horizon = self._cycle >= self.horizon_steps
        terminal = self.game.terminal_cost(state).tolist() if at_horizon else [0.0, 0.0]
        terminated = collision and self.terminate_on_collision
        truncated = (at_horizon or self._cycle >= self.max_cycles) and not terminated
        time_to_go = max(0.0, (self.horizon_steps - self._cycle) * self.dt)
        observations = self._observations(time_to_go)
        first, second = AGENTS
        scale = self.reward_scale
        rewards = {first: -scale * (running[0] + terminal[0]), second: -scale * (running[1] + terminal[1])}
        infos = self._infos(margin, running, control, terminal, applied, time_to_go)
        if terminated or truncated:
            self.agents = []
        if self.render_mode == "human":
            self.render()
        return (observations, rewards, {first: terminated, second: terminated},
                {first: truncated, second: truncated}, infos)

    def render(self) -> np.ndarray | None:
        """rgb_array: H x W x 3 uint8 top-down picture; human: show it in a window; None: warn, return None."""
        if self.render_mode is None:
            gymnasium.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        from . import rendering

        frame = rendering.render_frame(self.game, self._state, time=self.time, collision=self._last_collision)
        if self.render_mode == "rgb_array":
            return frame
        if self._viewer is None:
            self._viewer = rendering.HumanViewer(title=self.metadata["name"], fps=self.metadata["render_fps"])
        self._viewer.show(frame)
        return None

    def close(self) -> None:
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None

    def __getstate__(self) -> dict:
        state = fresh_generator_on_copy(self.__dict__.copy())
        state["_viewer"] = None  # a window does not pickle
        return state

    def __str__(self) -> str:
        return self.metadata["name"]


def versioned_constructors(game_name: str, module: str):
    """(ParallelEnv class, parallel_env, env, raw_env) of a game: a GameEnv subclass whose class-level metadata names
    the game (bound in ``module`` as ``ParallelEnv``), the order-enforced AEC env and the bare AEC env."""
    metadata = {**GameEnv.metadata, "name": f"{game_name}_v0"}
    env_class = type("ParallelEnv", (GameEnv,), {
        "metadata": metadata, "default_game": game_name, "__module__": module,
        "__doc__": f"GameEnv over the {game_name} game (see {module}'s docstring)."})

    def parallel_env(**kwargs: Any) -> GameEnv:
        return env_class(**kwargs)

    def raw_env(**kwargs: Any) -> AECEnv:
        return parallel_to_aec_wrapper(env_class(**kwargs))

    def env(**kwargs: Any) -> AECEnv:
        return OrderEnforcingWrapper(raw_env(**kwargs))

    parallel_env.__doc__ = f"The {game_name} game as a PettingZoo ParallelEnv (see this module's docstring)."
    raw_env.__doc__ = f"The {game_name} game as an AEC env (parallel_to_aec), without wrappers."
    env.__doc__ = f"The {game_name} game as an AEC env with PettingZoo's OrderEnforcingWrapper."
    parallel_env.metadata = raw_env.metadata = env.metadata = metadata
    return env_class, parallel_env, env, raw_env
