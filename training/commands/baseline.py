"""``hjgames baseline --algo ppo|sac --game G --steps N --seed S --out DIR``: train and evaluate an RL baseline.

Trains (or, when DIR/run.json already records the same settings, reuses; when DIR holds a checkpoint of them,
resumes) SB3 PPO or SAC with parameter sharing on the batched simulator, or SAC on the single-agent view
(``--vector single``; :mod:`training.experiments.baselines`), then scores matches with the value policies' evaluation
(:mod:`training.experiments.baseline_evaluation`) on ``--test-set`` (a BVP test set; without one, ``--states`` initial
states drawn from X_GT with seed 1000 + S, where no equilibrium cost exists). Matches: the RL agent against
itself, a single-agent SAC learner against its training opponent, both players idle (reference), and with
``--value-policy`` the value policy against itself and against the RL agent on either side.
Writes DIR/model.zip, run.json, curve.csv, curve.png, evaluation.json, evaluation.md (``--evaluation-name``).
"""

from __future__ import annotations

import argparse
import functools
import json
from pathlib import Path

from hjgames_env.games import AGENTS, Intersection
from training.commands.arguments import non_negative_int, positive_float, positive_int
from training.experiments.baselines import ALGORITHMS, VECTOR_ENVS, BaselineSettings
from training.groundtruth.dataset import Dataset

OPPONENTS = ("idle", "random", "scripted", "value")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    defaults = BaselineSettings()
    parser.add_argument("--algo", choices=ALGORITHMS, default=defaults.algo, help="ppo (shared) or sac (single)")
    parser.add_argument("--game", default=defaults.game, help="intersection, narrow_road, lane_change, two_drones")
    parser.add_argument("--types", nargs=2, choices=("a", "na"), default=None, help="intersection player types")
    parser.add_argument("--steps", type=positive_int, default=defaults.steps, help="SB3 timesteps (agent transitions)")
    parser.add_argument("--seed", type=non_negative_int, default=defaults.seed,
                        help="seed of training and of drawn states")
    parser.add_argument("--out", type=Path, required=True, help="run folder")
    parser.add_argument("--test-set", default=None, help="BVP test set (training.groundtruth.dataset.Dataset.load); default: X_GT draws")
    parser.add_argument("--allow-partial", action="store_true",
                        help="evaluate on the finished shards of a test set still being solved (recorded)")
    parser.add_argument("--states", type=positive_int, default=600, help="drawn initial states when no --test-set")
    parser.add_argument("--opponent", choices=OPPONENTS, default="idle",
                        help="SAC's fixed opponent: idle (zero-cost control), random, scripted (intersection "
                             "demo rule) or value (--value-policy)")
    parser.add_argument("--value-policy", default=None,
                        help="value policy for mixed matches: a checkpoint .pt, a DP grid .npz, or 'shipped'")
    parser.add_argument("--reward-scale", type=positive_float, default=defaults.reward_scale,
                        help="reward = -scale * cost")
    parser.add_argument("--copies", type=positive_int, default=defaults.copies,
                        help="games in lock-step (2 slots each)")
    parser.add_argument("--vector", choices=sorted({name for names in VECTOR_ENVS.values() for name in names}),
                        default=defaults.vector,
                        help="simulator (both players, one policy), supersuit (PPO on the parallel env's copies) "
                             "or single (SAC on the single-agent view against --opponent)")
    parser.add_argument("--learner", choices=AGENTS, default=defaults.learner, help="single-agent SAC learner")
    parser.add_argument("--learning-rate", type=positive_float, default=defaults.learning_rate)
    parser.add_argument("--ppo-rollout", type=positive_int, default=defaults.ppo_rollout,
                        help="PPO n_steps per slot (default: the horizon's steps, one episode)")
    parser.add_argument("--ppo-minibatches", type=positive_int, default=defaults.ppo_minibatches,
                        help="PPO minibatches per epoch")
    parser.add_argument("--ppo-epochs", type=positive_int, default=defaults.ppo_epochs, help="PPO epochs per rollout")
    parser.add_argument("--batch-size", type=positive_int, default=defaults.batch_size, help="SAC minibatch")
    parser.add_argument("--sac-gradient-steps", type=positive_int, default=defaults.sac_gradient_steps,
                        help="SAC gradient steps per vector step on the simulator")
    parser.add_argument("--checkpoint-every", type=non_negative_int, default=1_000_000,
                        help="save a resumable checkpoint every this many timesteps (0: never)")
    parser.add_argument("--evaluation-name", default="evaluation",
                        help="write DIR/<name>.json and .md (keep several evaluations of one model)")
    parser.add_argument("--retrain", action="store_true", help="train even if DIR holds a run with these settings")
    parser.add_argument("--threads", type=positive_int, default=1, help="torch threads")
    parser.add_argument("--no-plots", action="store_true", help="skip curve.png")


def load_value_policy(spec: str, game):
    """A ValuePolicy from a checkpoint path, a DP grid (.npz, training.dp.value) or 'shipped' (hl checkpoint)."""
    from controllers import ValuePolicy

    if spec == "shipped":
        from controllers.pretrained import path

        return ValuePolicy.load(path(game, method="hl"), game=game)
    if spec.endswith(".npz"):
        from training.dp.value import DPValue

        return ValuePolicy(DPValue.load(spec, game))
    return ValuePolicy.load(spec, game=game)


def make_opponent(name: str, game, value_policy):
    """The SAC opponent object for :class:`hjgames_env.single_agent.SingleAgentEnv`."""
    if name == "scripted":
        if not isinstance(game, Intersection):
            raise ValueError("the scripted opponent exists for the intersection only; use idle or value")
        from training.commands.demo import scripted_policy

        return functools.partial(scripted_policy, game)
    if name == "value":
        if value_policy is None:
            raise ValueError("--opponent value needs --value-policy")
        return value_policy
    return name


def matches(algo: str, game, agent, opponent, opponent_name: str | None, value_policy) -> dict:
    """name -> Match to evaluate (``opponent_name`` None: no fixed training opponent)."""
    from training.experiments.baseline_evaluation import Match

    result = {f"{algo} vs {algo}": Match(game, agent, agent), "idle vs idle": Match(game, "idle", "idle")}
    if opponent_name is not None and opponent_name != "random":
        first, second = (agent, opponent) if agent.learner == "player_0" else (opponent, agent)
        names = (algo, opponent_name) if agent.learner == "player_0" else (opponent_name, algo)
        result[f"{names[0]} vs {names[1]}"] = Match(game, first, second)
    if value_policy is not None:
        result["value vs value"] = Match(game, value_policy, value_policy)
        result[f"value vs {algo}"] = Match(game, value_policy, agent)
        result[f"{algo} vs value"] = Match(game, agent, value_policy)
    return result


def summary_table(results: dict) -> str:
    """Markdown: one row per match (player 0 vs player 1)."""
    def show(value, digits=4):
        if value is None:
            return "n/a"
        return ", ".join(f"{v:.{digits}g}" for v in value) if isinstance(value, list) else f"{value:.{digits}g}"

    lines = ["| match (player_0 vs player_1) | collision rate | raw collisions | realised cost | equilibrium cost "
             "| cost gap (mean) | control MAE |", "|---|---|---|---|---|---|---|"]
    for name, m in results.items():
        lines.append(f"| {name} | {show(m['collision_rate'])} | {m['n_closed_loop_collision']}/{m['n_states']} | "
                     f"{show(m['realised_cost_mean'])} | {show(m['equilibrium_cost_mean'])} | "
                     f"{show(m['cost_gap_mean'])} | {show(m['control_mae'])} |")
    return "\n".join(lines) + "\n"


def check_test_set_game(dataset: Dataset, game) -> None:
    """ValueError unless the test set was solved for ``game`` (same name and parameters, types included)."""
    from hjgames_env.games import game_from_parameters

    description = dataset.metadata.get("game")
    if description is not None and game_from_parameters(description) != game:
        raise ValueError(f"the test set is for {description}, not for the trained game {game}; "
                         "pass the matching --game/--types")


def run(args: argparse.Namespace) -> int:
    import torch

    from hjgames_env.env import GameEnv
    from training.experiments import baselines
    from training.experiments.baseline_evaluation import RLController, evaluate_match, states_only_test_set

    torch.set_num_threads(args.threads)
    settings = BaselineSettings(algo=args.algo, game=args.game, types=tuple(args.types) if args.types else None,
                                steps=args.steps, seed=args.seed, reward_scale=args.reward_scale,
                                copies=args.copies, vector=args.vector, learner=args.learner,
                                learning_rate=args.learning_rate, ppo_rollout=args.ppo_rollout,
                                ppo_minibatches=args.ppo_minibatches, ppo_epochs=args.ppo_epochs,
                                batch_size=args.batch_size, sac_gradient_steps=args.sac_gradient_steps)
    game = GameEnv(settings.game, **settings.game_kwargs()).game
    if args.test_set is not None:
        dataset = Dataset.load(args.test_set, allow_partial=args.allow_partial)
        shards = "" if not args.allow_partial else \
            f" (partial: {len(dataset)} of {dataset.metadata.get('count', '?')} states solved)"
        test_set = f"{args.test_set}{shards}"
    else:
        dataset = states_only_test_set(game, args.states, 1000 + args.seed)
        test_set = f"{args.states} X_GT draws, seed {1000 + args.seed} (no BVP: no equilibrium cost)"
    check_test_set_game(dataset, game)
    value_policy = None if args.value_policy is None else load_value_policy(args.value_policy, game)
    single = settings.vector == "single"
    opponent = make_opponent(args.opponent, game, value_policy) if single else "idle"
    opponent_name = (f"value:{args.value_policy}" if args.opponent == "value" else args.opponent) if single else None
    record_path = args.out / "run.json"
    previous = json.loads(record_path.read_text()) if record_path.is_file() else None
    wanted = settings.record()
    if previous is not None and previous["settings"] == wanted and not args.retrain \
            and previous.get("opponent") == opponent_name:
        model, record = baselines.load(args.out)
        print(f"reusing the trained model in {args.out} (pass --retrain to train again)")
    else:
        model, record = baselines.train(settings, args.out, opponent, opponent_name, progress=True,
                                        checkpoint_every=args.checkpoint_every)
    agent = RLController(model, game, baselines.scaling_for(game))
    agent.learner = settings.learner

    results = {name: evaluate_match(match, dataset).metrics
               for name, match in matches(args.algo, game, agent, opponent, args.opponent if single else None,
                                          value_policy).items()}
    report = {"test_set": test_set, "value_policy": args.value_policy, "run": record, "matches": results}
    baselines.write_json(args.out / f"{args.evaluation_name}.json", report)
    table = summary_table(results)
    header = (f"# {args.algo} on {game.name} ({settings.steps} steps, seed {settings.seed}, "
              f"{record['train_wall_s'] / 60:.1f} min training)\n\ntest set: {test_set}\n\n")
    (args.out / f"{args.evaluation_name}.md").write_text(header + table)
    if not args.no_plots:
        from training.experiments.baseline_plots import plot_curves

        plot_curves({f"{args.algo} {game.name}": args.out / "curve.csv"}, args.out / "curve.png")
    print(header + table, end="")
    return 0
