"""``hjgames pipeline``: BVP data -> training (HL by default) -> closed-loop evaluation -> markdown report + plots.

    hjgames pipeline --game intersection --types a,a --out runs/pipeline

The default is the recipe of the shipped (a,a) checkpoint: 1000 BVP trajectories, sin activations, and
for HL two stages: supervised learning (``--pretrain-iterations`` at ``--pretrain-learning-rate``), then the
hybrid loss from those weights (``--iterations`` at ``--learning-rate``, residual weight ``--residual-weight``).
Every step is resumable: existing datasets are reused (``hjgames data`` resumes its shards), training resumes
from its saved state, and the report is rewritten at the end. The report states every command and seed.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import pathlib
import shlex
import time

from training.commands.arguments import non_negative_float, non_negative_int, positive_float, positive_int
from training.learning.methods import METHODS


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--game", default="intersection")
    parser.add_argument("--types", default=None, help="intersection types (default a,a)")
    parser.add_argument("--method", default="hl", choices=list(METHODS))
    parser.add_argument("--train-states", type=positive_int, default=1000, help="BVP training trajectories")
    parser.add_argument("--test-states", type=positive_int, default=100, help="BVP test states from X_GT")
    parser.add_argument("--minutes", type=positive_float, default=15.0,
                        help="wall-clock cap per training stage, minutes")
    parser.add_argument("--iterations", type=positive_int, default=3000,
                        help="training iterations (hl: the hybrid stage)")
    parser.add_argument("--pretrain-iterations", type=non_negative_int, default=None,
                        help="hl: supervised stage (default 10000); pinn/vh/el: pretraining (default: preset)")
    parser.add_argument("--learning-rate", type=positive_float, default=None,
                        help="learning rate (default: hl 5e-4 for the hybrid stage, else the method's preset)")
    parser.add_argument("--pretrain-learning-rate", type=positive_float, default=2e-3, help="hl: supervised-stage rate")
    parser.add_argument("--residual-weight", type=non_negative_float, default=None,
                        help="HJI residual weight (default: the method's preset; hl 0.01)")
    parser.add_argument("--activation", default="sin", help="tanh, relu, sin or gelu")
    parser.add_argument("--seed", type=non_negative_int, default=0)
    parser.add_argument("--out", default="runs/pipeline", help="folder for data, checkpoint and report")
    parser.add_argument("--threads", type=positive_int, default=1, help="torch threads for training")
    parser.add_argument("--quiet-training", action="store_true", help="no training progress bars")


def _loss_plot(log: pathlib.Path, out: pathlib.Path) -> pathlib.Path:
    import csv

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    series: dict[str, list[tuple[int, float]]] = {}
    with log.open() as handle:
        for row in csv.DictReader(handle):
            series.setdefault(row["term"], []).append((int(row["iteration"]), float(row["value"])))
    figure, axis = plt.subplots(figsize=(6, 3.5))
    for term, points in series.items():
        points.sort()
        axis.plot([p[0] for p in points], [p[1] for p in points], label=term, linewidth=1)
    axis.set_yscale("log")
    axis.set_xlabel("iteration")
    axis.set_ylabel("loss term")
    axis.legend(fontsize=7)
    figure.tight_layout()
    figure.savefig(out, dpi=120)
    plt.close(figure)
    return out


@dataclasses.dataclass(frozen=True)
class Stage:
    """One training run of the pipeline: as ``hjgames train`` with these flags."""

    method: str
    out: pathlib.Path  # checkpoint
    data: pathlib.Path | None  # BVP training set (None: the method trains without data)
    init: pathlib.Path | None  # checkpoint whose weights start the run
    changes: dict  # settings fields changed from the method's preset (besides the activation)

    def command(self, args: argparse.Namespace, type_flags: list[str], resume: bool) -> str:
        """The equivalent ``hjgames train`` command line (for the report)."""
        argv = ["train", "--game", args.game, *type_flags, "--seed", str(args.seed), "--minutes", str(args.minutes),
                "--threads", str(args.threads), "--activation", args.activation, "--method", self.method]
        if self.data is not None:
            argv += ["--data", str(self.data)]
        argv += ["--out", str(self.out)]
        if self.init is not None:
            argv += ["--init", str(self.init)]
        for name, value in self.changes.items():
            argv += ["--" + name.replace("_", "-"), str(value)]
        return "hjgames " + shlex.join(argv + (["--resume"] if resume else []))


def stages(args: argparse.Namespace, train_dir: pathlib.Path, checkpoint: pathlib.Path, label: str) -> list[Stage]:
    """The training stages of ``args``: for HL the shipped recipe, SL first and then HL from its weights."""
    if args.method == "hl":
        supervised = checkpoint.parent / f"{label}_sl_stage.pt"
        hybrid = {"pretrain_iterations": 0, "iterations": args.iterations,
                  "learning_rate": args.learning_rate if args.learning_rate is not None else 5e-4}
        if args.residual_weight is not None:
            hybrid["residual_weight"] = args.residual_weight
        pretraining = args.pretrain_iterations if args.pretrain_iterations is not None else 10000
        return [Stage("sl", supervised, train_dir, None,
                      {"iterations": pretraining, "learning_rate": args.pretrain_learning_rate}),
                Stage("hl", checkpoint, train_dir, supervised, hybrid)]
    changes = {"iterations": args.iterations}
    if args.learning_rate is not None:
        changes["learning_rate"] = args.learning_rate
    if args.method != "sl" and args.pretrain_iterations is not None:
        changes["pretrain_iterations"] = args.pretrain_iterations
    if args.residual_weight is not None and args.method != "sl":
        changes["residual_weight"] = args.residual_weight
    return [Stage(args.method, checkpoint, train_dir if args.method == "sl" else None, None, changes)]


def train(game, stage: Stage, args: argparse.Namespace) -> float:
    """Run one stage (resuming its saved state if any) as ``hjgames train`` does; its wall seconds."""
    from training.commands.train import data_seconds, summary, training_data
    from training.learning.methods import fit
    from training.learning.settings import settings_for
    from training.learning.trainer import check_fresh_output, state_path

    start = time.perf_counter()
    resume = state_path(stage.out).exists()
    if not resume:
        check_fresh_output(stage.out, overwrite=False)
    settings = dataclasses.replace(settings_for(stage.method, game), activation=args.activation, **stage.changes)
    dataset = None if stage.data is None else training_data([str(stage.data)], game)
    trainer = fit(game, stage.method, settings, stage.out, dataset, seed=args.seed, minutes=args.minutes,
                  resume=resume, progress=not args.quiet_training,
                  data_seconds=data_seconds(dataset) if dataset is not None else None,
                  data_path=None if stage.data is None else str(stage.data),
                  init=None if stage.init is None else str(stage.init))
    print(json.dumps(summary(trainer, settings, stage.out), indent=1, default=str))
    return time.perf_counter() - start


def run(args: argparse.Namespace) -> int:
    import torch

    from controllers.policy import ValuePolicy
    from hjgames_env.games import make_game, parameter_names
    from training.commands.data import DEFAULT_TIME_STEP, make_dataset
    from training.commands.train import make_game_for
    from training.experiments.evaluation import evaluate, markdown_table
    from training.groundtruth.bvp import BVPSettings
    from training.groundtruth.data import initial_states
    from training.learning.trainer import state_path

    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    types = args.types or (",".join(make_game(args.game).types) if "types" in parameter_names(args.game) else None)
    type_flags = ["--types", types] if types else []
    game = make_game_for(args.game, types)
    label = f"{args.game}" + (f"_{types.replace(',', '_')}" if types else "")
    train_dir, test_dir = out / f"{label}_train", out / f"{label}_test"
    commands, data_seconds, datasets = [], [], []
    for directory, count, seed in ((train_dir, args.train_states, args.seed),
                                   (test_dir, args.test_states, args.seed + 1000)):
        argv = ["data", "--game", args.game, *type_flags, "--n", str(count), "--domain", "gt", "--seed", str(seed),
                "--out", str(directory)]
        commands.append("hjgames " + shlex.join(argv))
        start = time.perf_counter()
        dataset = make_dataset(game, initial_states(game, count, "gt", seed), {"domain": "gt", "method": "uniform",
                                                                                "seed": seed},
                               directory, BVPSettings(time_step=DEFAULT_TIME_STEP))
        if not dataset.converged.all():
            raise SystemExit(f"{commands[-1]} failed: {int((~dataset.converged).sum())} states did not converge")
        data_seconds.append(time.perf_counter() - start)
        datasets.append(dataset)

    checkpoint = out / f"{label}_{args.method}.pt"
    runs = stages(args, train_dir, checkpoint, label)
    torch.set_num_threads(args.threads)
    train_seconds = 0.0
    for stage in runs:
        commands.append(stage.command(args, type_flags, state_path(stage.out).exists()))
        train_seconds += train(game, stage, args)

    if args.method == "el":
        from controllers.epigraph import load as load_epigraph

        policy = ValuePolicy(load_epigraph(checkpoint, game))
    else:
        policy = ValuePolicy.load(checkpoint, game=game)
    result = evaluate(policy, datasets[1])
    metrics = {**result.metrics, "checkpoint": str(checkpoint), "data_seconds": sum(data_seconds),
               "train_data_seconds": data_seconds[0], "training_command_seconds": train_seconds}
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2))
    figures = [_loss_plot(checkpoint.with_suffix(".csv"), out / "losses.png")]
    try:
        from training.experiments.evaluation_plots import plot

        figures += [pathlib.Path(f) for f in plot(policy, result, out)]
    except Exception as error:  # plots are a convenience; the report says why one is missing
        print(f"evaluation plots skipped: {error}")
    report = [f"# Pipeline report: {args.game} {types or ''} ({args.method})", "",
              f"- BVP data: {args.train_states} training trajectories in {data_seconds[0] / 60:.2f} min, "
              f"{args.test_states} test states in {data_seconds[1] / 60:.2f} min",
              f"- training: {train_seconds / 60:.2f} min in {len(runs)} stage(s) (cap {args.minutes} min each), "
              f"seed {args.seed}, activation {args.activation}",
              f"- checkpoint: `{checkpoint}`", "", "## Commands", "",
              *[f"    {command}" for command in commands], "", "## Closed-loop metrics on the test set", "",
              markdown_table(result.metrics), "## Figures", "",
              *[f"![{figure.stem}]({figure.relative_to(out) if figure.is_relative_to(out) else figure})"
                for figure in figures], ""]
    (out / "report.md").write_text("\n".join(report))
    print(markdown_table({key: result.metrics[key] for key in ("collision_rate", "value_mae", "control_mae",
                                                               "n_states")}), end="")
    print(f"wrote {out / 'report.md'}")
    return 0
