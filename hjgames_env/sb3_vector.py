"""The batched vector env as a Stable-Baselines3 ``VecEnv``: parameter-sharing self-play without env copies.

:class:`SimulatorVecEnv` presents a :class:`~hjgames_env.vector.GameVectorEnv` (B games in lock-step, slot
``2 b + i`` is player i of game b) to SB3: ``step_async``/``step_wait`` return ``(observations (2B, size),
rewards (2B,) float32, dones (2B,) bool, infos)`` with one info dict per slot (``collision``,
``collision_margin``). All games end together at the horizon; that step already returns the next episode's
first observations and puts each slot's last one in ``infos[slot]["terminal_observation"]`` (SB3's autoreset).
:func:`simulator_vec_env` wraps it in SB3's ``VecMonitor``, which adds ``infos[slot]["episode"] = {"r", "l",
"t"}`` at episode ends (SB3's ``ep_info_buffer``, ``rollout/ep_rew_mean``).

>>> venv = simulator_vec_env("lane_change", games=8)       # 16 slots, learner units, player flag
>>> model = stable_baselines3.PPO("MlpPolicy", venv, seed=0)
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecMonitor
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices

from .games import Game
from .vector import GameVectorEnv


class SimulatorVecEnv(VecEnv):
    """SB3 ``VecEnv`` of the ``2B`` slots of a :class:`GameVectorEnv`; the slots share one simulator.

    One generator draws all B initial states: ``seed(s)`` seeds it at the next reset. ``get_attr``, ``set_attr``
    and ``env_method`` act on the shared vector env once, whatever the indices (a partial ``set_attr`` is refused).
    """

    def __init__(self, env: GameVectorEnv) -> None:
        self.env = env
        super().__init__(env.num_envs, env.single_observation_space, env.single_action_space)
        self._actions: np.ndarray | None = None

    def reset(self) -> np.ndarray:
        """Draw B new games (seeded by a pending :meth:`seed`, ``set_options`` as the vector env's reset options)."""
        options = self._options[0] or None
        observations, _ = self.env.reset(seed=self._seeds[0], options=options)
        self._reset_seeds()
        self._reset_options()
        self.reset_infos = [{} for _ in range(self.num_envs)]
        return observations

    def seed(self, seed: int | None = None) -> list[int | None]:
        """Seed the next reset's draw of all B games with ``seed``; returns it for every slot."""
        self._seeds = [seed] * self.num_envs
        return list(self._seeds)

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict]]:
        """One lock-step of every slot; at the horizon every slot is done and the games are reset."""
        if self._actions is None:
            raise RuntimeError("step_wait() needs a step_async(actions) first")
        observations, rewards, terminations, truncations, infos = self.env.step(self._actions)
        self._actions = None
        dones = terminations | truncations
        infos = [{"collision": collision, "collision_margin": margin}
                 for collision, margin in zip(infos["collision"].tolist(), infos["collision_margin"].tolist())]
        if dones.any():  # lock-step: every game ends at once
            for slot, info in enumerate(infos):
                info["terminal_observation"] = observations[slot]
                # The horizon ends the game itself (time to go is observed, g_i is paid): no value bootstrap.
                info["TimeLimit.truncated"] = False
            observations, _ = self.env.reset()
        return observations, rewards.astype(np.float32), dones, infos

    def close(self) -> None:
        self.env.close()

    def _count(self, indices: VecEnvIndices) -> int:
        return len(list(self._get_indices(indices)))

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """The vector env's attribute, once per indexed slot."""
        return [getattr(self.env, attr_name)] * self._count(indices)

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set the shared vector env's attribute; ValueError for a subset of slots (they cannot differ)."""
        if sorted(self._get_indices(indices)) != list(range(self.num_envs)):
            raise ValueError(f"the {self.num_envs} slots share one simulator: set {attr_name!r} on all of them "
                             "(indices=None)")
        setattr(self.env, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        """Call the shared vector env's method once; its result, once per indexed slot."""
        result = getattr(self.env, method_name)(*method_args, **method_kwargs)
        return [result] * self._count(indices)

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        """No slot is a wrapped Gymnasium env."""
        return [False] * self._count(indices)

    def get_images(self) -> Sequence[np.ndarray | None]:
        raise NotImplementedError("the batched simulator does not render; render a parallel env instead")


def simulator_vec_env(game: Game | str, games: int = 8, *, normalize: bool = True, **kwargs: Any) -> VecMonitor:
    """``VecMonitor(SimulatorVecEnv(GameVectorEnv(game, games, normalize=normalize, **kwargs)))``: 2 * games slots
    in learner units by default."""
    return VecMonitor(SimulatorVecEnv(GameVectorEnv(game, games, normalize=normalize, **kwargs)))


__all__ = ["SimulatorVecEnv", "simulator_vec_env"]
