"""SuperSuit's parameter-sharing recipe as a Stable-Baselines3 ``VecEnv`` whose ``seed`` works.

``concat_vec_envs_v1(..., base_class="stable_baselines3")`` gives a VecEnv whose ``seed()`` (called by
``PPO(..., seed=...)`` and ``venv.reset(seed=...)``) fails, as SuperSuit's vector env has no ``seed``. Here
``seed(s)`` is kept for the next reset, which seeds copy i with ``s + i`` (SuperSuit's convention). Unseeded, every
copy draws its own initial states (a copied hjgames env draws fresh randomness).

>>> from hjgames_env import lane_change_v0
>>> venv = sb3_vec_env(lane_change_v0.parallel_env(normalize=True), copies=8)
>>> model = stable_baselines3.PPO("MlpPolicy", venv, seed=0)
"""

from __future__ import annotations

import numpy as np
from supersuit import concat_vec_envs_v1, pettingzoo_env_to_vec_env_v1
from supersuit.vector.sb3_vector_wrapper import SB3VecEnvWrapper


class SeedableVecEnv(SB3VecEnvWrapper):
    """SuperSuit's SB3 wrapper plus the ``seed`` SB3 calls before its first reset (copy i gets seed + i)."""

    pending_seed: int | None = None

    def seed(self, seed: int | None = None) -> list:
        """Seed the next reset; returns the seed of every slot (copy i's two slots get seed + i)."""
        self.pending_seed = seed
        copies = len(self.venv.vec_envs)
        slots = self.num_envs // copies
        return [None if seed is None else seed + index // slots for index in range(self.num_envs)]

    def reset(self, seed: int | None = None, options: dict | None = None) -> np.ndarray:
        """Reset every copy (seeded by ``seed`` or the pending :meth:`seed`); observations ``(slots, size)``."""
        seed, self.pending_seed = (self.pending_seed if seed is None else seed), None
        observations, self.reset_infos = self.venv.reset(seed=seed, options=options)
        return observations


def sb3_vec_env(parallel_env, copies: int = 8) -> SeedableVecEnv:
    """``2 * copies`` SB3 slots of a two-player parallel env: pettingzoo_env_to_vec_env_v1 + concat_vec_envs_v1."""
    if isinstance(copies, bool) or int(copies) != copies or copies < 1:
        raise ValueError(f"copies must be a positive integer, got {copies!r}")
    vector = pettingzoo_env_to_vec_env_v1(parallel_env)
    return SeedableVecEnv(concat_vec_envs_v1(vector, int(copies), num_cpus=0, base_class="gymnasium"))


__all__ = ["SeedableVecEnv", "sb3_vec_env"]
