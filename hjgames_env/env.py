"""One generic PettingZoo ``ParallelEnv`` over any two-player game of :mod:`hjgames_env.games`.

Observation of player i (float32, ego-first): ``[time_to_go, own state block, other player's state block]``.
Action of player i (float32 Box, physical units, the game's control bounds); out-of-range actions are clipped.
Reward of player i over one step of length dt: ``-int_t^{t+dt} l_i dt`` and, at the horizon, also ``-g_i(x(T))``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import gymnasium
import numpy as np
from pettingzoo import AECEnv, ParallelEnv
from pettingzoo.utils.conversions import parallel_to_aec_wrapper
from pettingzoo.utils.wrappers import OrderEnforcingWrapper

from .games import Game, make_game, sample_states, state_dim, step

AGENTS = ("player_0", "player_1")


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


def ego_permutation(game: Game) -> np.ndarray:
    """Index ``(2, 1 + n)`` into ``[time_to_go, x]`` giving each player's ego-first observation."""
    half = len(game.player_state_names)
    own = np.arange(1, 1 + half)
    first = np.concatenate([[0], own, own + half])
    second = np.concatenate([[0], own + half, own])
    return np.stack([first, second])


def observation_names(game: Game) -> list[str]:
    """Names of the observation entries: time_to_go, own_<name>..., other_<name>..."""
    names = game.player_state_names
    return ["time_to_go", *(f"own_{name}" for name in names), *(f"other_{name}" for name in names)]


class GameEnv(ParallelEnv):
    """PettingZoo parallel env over ``game``: zero-order hold over ``dt`` with :func:`hjgames_env.games.step`.

    Both players end together: ``terminated`` on a collision when ``terminate_on_collision``, otherwise
    ``truncated`` at the horizon or after ``max_cycles`` steps. See the versioned modules for the env cards.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "name": "hjgames_v0", "is_parallelizable": True}

    def __init__(self, game: Game | str, *, render_mode: str | None = None, max_cycles: int | None = None,
                 dt: float = 0.02, horizon: float | None = None, init_domain: str = "gt",
                 terminate_on_collision: bool = False, samples: int = 8, **game_parameters: Any) -> None:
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
        if max_cycles is not None and (int(max_cycles) != max_cycles or max_cycles < 1):
            raise ValueError(f"max_cycles must be a positive integer or None, got {max_cycles!r}")
        if samples < 2 or samples % 2:
            raise ValueError(f"samples must be even and >= 2, got {samples}")
        self.game = game
        self.dt = float(dt)
        self.horizon = float(game.horizon)
        self.horizon_steps = steps_to_horizon(self.horizon, self.dt)
        self.max_cycles = self.horizon_steps if max_cycles is None else int(max_cycles)
        self.init_domain = init_domain
        self.terminate_on_collision = bool(terminate_on_collision)
        self.samples = int(samples)
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "name": f"{game.name}_v0", "render_fps": round(1.0 / self.dt)}
        self.possible_agents = list(AGENTS)
        self.agents: list[str] = []
        n, m = state_dim(game), len(game.control_names)
        self._action_shape = (m,)
        self._control_low = np.asarray(game.control_low, dtype=np.float64)
        self._control_high = np.asarray(game.control_high, dtype=np.float64)
        low = np.concatenate([[0.0], np.full(n, -np.inf)]).astype(np.float32)
        high = np.concatenate([[self.horizon], np.full(n, np.inf)]).astype(np.float32)
        self._observation_spaces = {a: gymnasium.spaces.Box(low, high, dtype=np.float32) for a in AGENTS}
        self._action_spaces = {
            a: gymnasium.spaces.Box(self._control_low.astype(np.float32), self._control_high.astype(np.float32),
                                    dtype=np.float32)
            for a in AGENTS
        }
        self.state_space = gymnasium.spaces.Box(-np.inf, np.inf, shape=(n,), dtype=np.float64)
        self._permutation = ego_permutation(game)
        self._rng = np.random.default_rng()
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
        """Start from ``options["state"]`` (physical joint state) or a seeded draw from ``init_domain``."""
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        initial = None if options is None else options.get("state")
        if initial is None:
            state = sample_states(self.game, self.init_domain, 1, self._rng)[0]
        else:
            state = np.array(initial, dtype=np.float64)
            if state.shape != self.state_space.shape:
                raise ValueError(f"options['state'] must have shape {self.state_space.shape}, got {state.shape}")
            if not np.isfinite(state).all():
                raise ValueError(f"options['state'] must be finite, got {state}")
        state.flags.writeable = False
        self._state = state
        self._cycle = 0
        self.agents = list(AGENTS)
        margin = float(self.game.collision_margin(state))
        self._last_collision = margin < 0
        info = {"state": state, "time_to_go": self.horizon, "collision": margin < 0, "collision_margin": margin}
        if self.render_mode == "human":
            self.render()
        return self._observations(self.horizon), {AGENTS[0]: dict(info), AGENTS[1]: dict(info)}

    def _observations(self, time_to_go: float) -> dict[str, np.ndarray]:
        extended = np.empty(len(self._state) + 1, dtype=np.float32)
        extended[0] = time_to_go
        extended[1:] = self._state
        both = extended[self._permutation]
        return {AGENTS[0]: both[0], AGENTS[1]: both[1]}

    def _controls(self, actions: Mapping) -> np.ndarray:
        """Validated joint control (2, m), float64, before clipping."""
        if type(actions) is not dict and not isinstance(actions, Mapping):
            raise ValueError(f"actions must be a dict from agent name to action, got {type(actions).__name__}")
        if len(actions) != 2 or AGENTS[0] not in actions or AGENTS[1] not in actions:
            unknown = [key for key in actions if key not in AGENTS]
            if unknown:
                raise ValueError(f"unknown agent {unknown[0]!r} in actions; agents are {list(AGENTS)}")
            missing = [agent for agent in AGENTS if agent not in actions]
            raise ValueError(f"missing action for agent {missing[0]!r}")
        controls = np.empty((2,) + self._action_shape)
        for index, agent in enumerate(AGENTS):
            action = actions[agent]
            if type(action) is not np.ndarray:
                try:
                    action = np.asarray(action, dtype=np.float64)
                except (TypeError, ValueError):
                    raise ValueError(f"action of {agent!r} is not numeric: {action!r}") from None
            if action.shape != self._action_shape:
                raise ValueError(f"action of {agent!r} must have shape {self._action_shape}, got {action.shape}")
            try:
                controls[index] = action
            except (TypeError, ValueError):
                raise ValueError(f"action of {agent!r} is not numeric: {action!r}") from None
        values = controls.ravel().tolist()
        if not all(map(math.isfinite, values)):
            bad = next(agent for agent, row in zip(AGENTS, controls) if not np.isfinite(row).all())
            raise ValueError(f"action of {bad!r} is not finite (NaN or inf): {actions[bad]!r}")
        return controls

    def step(self, actions: dict) -> tuple[dict, dict, dict, dict, dict]:
        """Hold both players' actions for dt; returns (observations, rewards, terminations, truncations, infos)."""
        if not self.agents:
            raise RuntimeError("the episode has ended (or reset was never called): call reset() first")
        controls = self._controls(actions)
        applied = np.minimum(np.maximum(controls, self._control_low, out=controls), self._control_high, out=controls)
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
        rewards = {first: -(running[0] + terminal[0]), second: -(running[1] + terminal[1])}
        infos = {
            first: {"collision": collision, "collision_margin": margin, "running_cost": running[0],
                    "control_cost": control[0], "penalty_cost": running[0] - control[0],
                    "terminal_cost": terminal[0], "action": applied[0], "state": state, "time_to_go": time_to_go},
            second: {"collision": collision, "collision_margin": margin, "running_cost": running[1],
                     "control_cost": control[1], "penalty_cost": running[1] - control[1],
                     "terminal_cost": terminal[1], "action": applied[1], "state": state, "time_to_go": time_to_go},
        }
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
        state = self.__dict__.copy()
        state["_viewer"] = None  # a window does not pickle
        return state

    def __str__(self) -> str:
        return self.metadata["name"]


def versioned_constructors(game_name: str):
    """(parallel_env, env, raw_env) for a game: the parallel env, the order-enforced AEC env, the bare AEC env."""

    def parallel_env(**kwargs: Any) -> GameEnv:
        return GameEnv(game_name, **kwargs)

    def raw_env(**kwargs: Any) -> AECEnv:
        return parallel_to_aec_wrapper(GameEnv(game_name, **kwargs))

    def env(**kwargs: Any) -> AECEnv:
        return OrderEnforcingWrapper(raw_env(**kwargs))

    parallel_env.__doc__ = f"The {game_name} game as a PettingZoo ParallelEnv (see this module's docstring)."
    raw_env.__doc__ = f"The {game_name} game as an AEC env (parallel_to_aec), without wrappers."
    env.__doc__ = f"The {game_name} game as an AEC env with PettingZoo's OrderEnforcingWrapper."
    return parallel_env, env, raw_env
