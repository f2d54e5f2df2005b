"""RLlib multi-agent PPO with one shared policy on the PettingZoo parallel envs, scored by the RL evaluation.

The env is the learner-unit parallel env the SB3 baselines train on (:func:`training.experiments.baselines.
scaled_parallel_env`) behind RLlib's ``ParallelPettingZooEnv``; both players map to the policy ``"shared"``
(parameter sharing, ego-first observations, a player flag in asymmetric games). :class:`ModulePredictor` gives the
trained module SB3's ``predict``, so :class:`training.experiments.baseline_evaluation.RLController` scores it in the
value policies' batched closed loop, as ``hjgames baseline`` scores SB3 models. Needs the ``ray`` extra.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from training.experiments.baselines import BaselineSettings, scaled_parallel_env, write_json

ENV_NAME = "hjgames_parallel"
POLICY = "shared"


def make_env(config: dict):
    """RLlib env creator: the learner-unit parallel env of ``config`` (game, types, reward_scale, dt)."""
    from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv

    types = config.get("types")
    settings = BaselineSettings(game=config.get("game", "intersection"), types=tuple(types) if types else None,
                                reward_scale=config.get("reward_scale", 0.01), dt=config.get("dt", 0.02))
    return ParallelPettingZooEnv(scaled_parallel_env(settings))


def _shared_policy(agent_id, *args, **kwargs) -> str:
    return POLICY


def local_config(settings: BaselineSettings = BaselineSettings(), batch: int = 600):
    """PPO on the driver (no remote env runners), ``batch`` sampled env steps per iteration, seeded."""
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.multi_rl_module import MultiRLModuleSpec
    from ray.rllib.core.rl_module.rl_module import RLModuleSpec
    from ray.tune.registry import register_env

    register_env(ENV_NAME, make_env)
    env_config = {"game": settings.game, "types": list(settings.types) if settings.types else None,
                  "reward_scale": settings.reward_scale, "dt": settings.dt}
    return (
        PPOConfig()
        .environment(ENV_NAME, env_config=env_config)
        .multi_agent(policies={POLICY}, policy_mapping_fn=_shared_policy)
        .rl_module(rl_module_spec=MultiRLModuleSpec(rl_module_specs={
            POLICY: RLModuleSpec(model_config={"fcnet_hiddens": list(settings.hidden)})}))
        .env_runners(num_env_runners=0, num_envs_per_env_runner=1)
        .training(train_batch_size_per_learner=batch, minibatch_size=min(batch, settings.batch_size), num_epochs=1,
                  lr=settings.learning_rate, gamma=settings.gamma)
        .debugging(seed=settings.seed)
    )


def cluster_config(settings: BaselineSettings = BaselineSettings(), num_env_runners: int = 32,
                   num_envs_per_env_runner: int = 4, num_learners: int = 2, num_gpus_per_learner: float = 0.0):
    """The same training spread over a cluster: remote samplers (one CPU each) and learners (docs/scaling.md)."""
    episode = int(round(scaled_parallel_env(settings).game.horizon / settings.dt))
    return (
        local_config(settings)
        .env_runners(num_env_runners=num_env_runners, num_envs_per_env_runner=num_envs_per_env_runner,
                     num_cpus_per_env_runner=1)
        .learners(num_learners=num_learners, num_gpus_per_learner=num_gpus_per_learner)
        .training(train_batch_size_per_learner=episode * num_env_runners * num_envs_per_env_runner
                  // max(num_learners, 1), minibatch_size=1024, num_epochs=5)
    )


class ModulePredictor:
    """A trained RLlib module with SB3's ``predict``: the Gaussian's mean, clipped to [-1, 1]^m (learner units)."""

    def __init__(self, module) -> None:
        self.module = module

    def predict(self, observation: np.ndarray, deterministic: bool = True) -> tuple[np.ndarray, None]:
        """Observations ``(B, d)`` or ``(d,)`` -> actions ``(B, m)`` or ``(m,)`` (always the mean)."""
        import torch

        batch = np.atleast_2d(np.asarray(observation, dtype=np.float32))
        with torch.no_grad():
            inputs = self.module.forward_inference({"obs": torch.from_numpy(batch)})["action_dist_inputs"]
        mean = np.clip(inputs[:, : inputs.shape[1] // 2].numpy().astype(np.float64), -1.0, 1.0)
        return (mean if np.ndim(observation) > 1 else mean[0]), None


def train(config, iterations: int, out: str | Path | None = None) -> tuple[ModulePredictor, dict]:
    """Build the algorithm on the running (or a local) Ray cluster, run ``iterations``; the shared policy as a
    predictor and a run record (saved with the algorithm's checkpoint under ``out`` when given)."""
    from training.runtime.ray_cluster import connected, import_ray

    import_ray("RLlib PPO")
    with connected():
        algorithm = config.build_algo() if hasattr(config, "build_algo") else config.build()
        try:
            start = time.perf_counter()
            for _ in range(iterations):
                result = algorithm.train()
            runners = result.get("env_runners", {})
            record = {"iterations": int(result["training_iteration"]), "train_wall_s": time.perf_counter() - start,
                      "env_steps": int(runners.get("num_env_steps_sampled_lifetime", 0)),
                      "episode_return_mean": runners.get("episode_return_mean"),
                      "settings": {"env": config.env_config, "seed": config.seed,
                                   "train_batch_size_per_learner": config.train_batch_size_per_learner}}
            predictor = ModulePredictor(algorithm.get_module(POLICY))
            if out is not None:
                out = Path(out)
                algorithm.save_to_path(str((out / "checkpoint").resolve()))
                write_json(out / "run.json", record)
            return predictor, record
        finally:
            algorithm.stop()


def load(out: str | Path) -> ModulePredictor:
    """The shared policy of a run saved by :func:`train` under ``out``."""
    from ray.rllib.core.rl_module.rl_module import RLModule

    path = Path(out).resolve() / "checkpoint" / "learner_group" / "learner" / "rl_module" / POLICY
    return ModulePredictor(RLModule.from_checkpoint(str(path)))


__all__ = ["ModulePredictor", "cluster_config", "load", "local_config", "make_env", "train"]
