"""RLlib multi-agent PPO with one shared policy on a PettingZoo parallel env, scored as ``hjgames baseline`` scores.

Needs the ``ray`` extra (``pip install 'hjgames[ray]'``). Trains :mod:`training.experiments.rllib_ppo` (both players
map to the policy ``"shared"``) for ``--iterations``, then plays it against itself and idle against idle on
``--states`` initial states drawn from X_GT (seed 1000 + seed) or on a BVP ``--test-set``, through the value
policies' closed loop (:mod:`training.experiments.baseline_evaluation`), and prints the match table.

    python examples/rllib_parallel.py --iterations 1 --states 8         # a local Ray cluster of every core
    python examples/rllib_parallel.py --address auto --iterations 200   # a running cluster: remote env runners

On a cluster (``ray start --head`` on the head, ``ray start --address=HEAD:6379`` on the others, this package
installed on every node) ``--address`` uses :func:`training.experiments.rllib_ppo.cluster_config`:
``--env-runners`` sampling actors of one CPU each and ``--learners`` learner actors (docs/scaling.md).
"""

from __future__ import annotations

import argparse


def score(predictor, settings, states: int = 8, test_set: str | None = None) -> dict:
    """name -> match metrics of the shared policy against itself, and of idle against idle."""
    from hjgames_env.env import GameEnv
    from training.commands.baseline import check_test_set_game
    from training.experiments.baseline_evaluation import Match, RLController, evaluate_match, states_only_test_set
    from training.experiments.baselines import scaling_for

    game = GameEnv(settings.game, **settings.game_kwargs()).game
    if test_set is not None:
        from training.groundtruth.dataset import Dataset

        dataset = Dataset.load(test_set)
        check_test_set_game(dataset, game)
    else:
        dataset = states_only_test_set(game, states, 1000 + settings.seed)
    agent = RLController(predictor, game, scaling_for(game))
    matches = {"rllib-ppo vs rllib-ppo": Match(game, agent, agent), "idle vs idle": Match(game, "idle", "idle")}
    return {name: evaluate_match(match, dataset).metrics for name, match in matches.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--game", default="intersection")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--iterations", type=int, default=1, help="PPO iterations (600 env steps each locally)")
    parser.add_argument("--states", type=int, default=8, help="drawn X_GT states to score on (no --test-set)")
    parser.add_argument("--test-set", default=None, help="a BVP test set (hjgames data --test-set) to score on")
    parser.add_argument("--out", default=None, help="save the RLlib checkpoint and run.json here")
    parser.add_argument("--address", default=None, help="join this Ray cluster (HOST:PORT or auto)")
    parser.add_argument("--env-runners", type=int, default=32, help="with --address: sampling actors")
    parser.add_argument("--learners", type=int, default=2, help="with --address: learner actors")
    args = parser.parse_args()
    from training.commands.baseline import summary_table
    from training.experiments import rllib_ppo
    from training.experiments.baselines import BaselineSettings
    from training.runtime.ray_cluster import connected, import_ray

    import_ray("this example")
    settings = BaselineSettings(game=args.game, seed=args.seed)
    with connected(args.address):
        config = (rllib_ppo.cluster_config(settings, args.env_runners, num_learners=args.learners) if args.address
                  else rllib_ppo.local_config(settings))
        predictor, record = rllib_ppo.train(config, args.iterations, args.out)
    print(f"{record['iterations']} iterations, {record['env_steps']} env steps, {record['train_wall_s']:.1f} s")
    print(summary_table(score(predictor, settings, args.states, args.test_set)), end="")


if __name__ == "__main__":
    main()
