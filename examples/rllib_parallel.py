"""RLlib PPO with one shared policy on the intersection's PettingZoo parallel env: one iteration, locally.

Needs the ``ray`` extra (``pip install 'hjgames[ray]'``, ray[rllib] >= 2.9, new API stack). The env is the same
learner-unit parallel env the SB3 baselines train on (:func:`training.experiments.baselines.scaled_parallel_env`: observations
by the game's hj box, actions in [-1, 1], rewards -0.01 * cost) behind RLlib's ``ParallelPettingZooEnv``; both
players map to the policy ``"shared"`` (parameter sharing, ego-first observations).

    python examples/rllib_parallel.py            # one local iteration, prints the sampled steps
    python examples/rllib_parallel.py --cluster  # the same on a running Ray cluster (see cluster_config)

Spreading it over a cluster: start Ray on the head node (``ray start --head --port=6379``) and on each worker
node (``ray start --address=HEAD_IP:6379``), install this package on every node, then run with ``--cluster``:
``ray.init(address="auto")`` joins the cluster and :func:`cluster_config` asks for ``num_env_runners`` sampling
actors (one CPU each, ``num_envs_per_env_runner`` env copies in each) and ``num_learners`` learner actors
(``num_gpus_per_learner=1`` on GPU nodes, 0 for CPU learners). The batch per learner is then split over the
learners; raise ``train_batch_size_per_learner`` with the number of env runners so each iteration keeps them busy.
"""

from __future__ import annotations

import argparse

ENV_NAME = "hjgames_intersection_parallel"


def make_env(config: dict):
    """RLlib env creator: the learner-unit intersection parallel env wrapped in ParallelPettingZooEnv."""
    from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv

    from training.experiments.baselines import BaselineSettings, scaled_parallel_env

    settings = BaselineSettings(game=config.get("game", "intersection"), reward_scale=config.get("reward_scale", 0.01))
    return ParallelPettingZooEnv(scaled_parallel_env(settings))


def local_config(game: str = "intersection"):
    """PPO config for one small local iteration: no remote env runners, 600 sampled steps (two episodes' worth)."""
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.multi_rl_module import MultiRLModuleSpec
    from ray.rllib.core.rl_module.rl_module import RLModuleSpec
    from ray.tune.registry import register_env

    register_env(ENV_NAME, make_env)
    return (
        PPOConfig()
        .environment(ENV_NAME, env_config={"game": game, "reward_scale": 0.01})
        .multi_agent(policies={"shared"}, policy_mapping_fn=lambda agent_id, *args, **kwargs: "shared")
        .rl_module(rl_module_spec=MultiRLModuleSpec(rl_module_specs={"shared": RLModuleSpec()}))
        .env_runners(num_env_runners=0, num_envs_per_env_runner=1)
        .training(train_batch_size_per_learner=600, minibatch_size=150, num_epochs=1, lr=3e-4, gamma=0.995)
        .debugging(seed=0)
    )


def cluster_config(num_env_runners: int = 32, num_envs_per_env_runner: int = 4, num_learners: int = 2,
                   num_gpus_per_learner: float = 0.0, game: str = "intersection"):
    """The same training spread over a Ray cluster: remote samplers and learners (see the module docstring)."""
    return (
        local_config(game)
        .env_runners(num_env_runners=num_env_runners, num_envs_per_env_runner=num_envs_per_env_runner,
                     num_cpus_per_env_runner=1)
        .learners(num_learners=num_learners, num_gpus_per_learner=num_gpus_per_learner)
        .training(train_batch_size_per_learner=150 * 2 * num_env_runners * num_envs_per_env_runner
                  // max(num_learners, 1), minibatch_size=1024, num_epochs=5)
    )


def train_one_iteration(config) -> dict:
    """Build the algorithm, run one ``train()`` iteration, stop it; returns RLlib's result dict."""
    import ray

    started_here = not ray.is_initialized()
    if started_here:
        ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False)
    algorithm = config.build_algo() if hasattr(config, "build_algo") else config.build()
    try:
        return algorithm.train()
    finally:
        algorithm.stop()
        if started_here:
            ray.shutdown()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cluster", action="store_true", help="join a running Ray cluster (address='auto')")
    args = parser.parse_args()
    try:
        import ray.rllib  # noqa: F401
    except ImportError:
        raise SystemExit("this example needs ray[rllib] (the ray extra): pip install 'hjgames[ray]'") from None
    if args.cluster:
        import ray

        ray.init(address="auto")
        result = train_one_iteration(cluster_config())
    else:
        result = train_one_iteration(local_config())
    runners = result.get("env_runners", {})
    print(f"iteration {result.get('training_iteration')}: sampled "
          f"{runners.get('num_env_steps_sampled_lifetime', result.get('num_env_steps_sampled_lifetime'))} env steps, "
          f"mean episode return {runners.get('episode_return_mean')}")


if __name__ == "__main__":
    main()
