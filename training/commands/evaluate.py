"""``hjgames evaluate --checkpoint P --test-set DIR --out R``: closed-loop evaluation of a value network.

Writes R/metrics.json, R/metrics.md and the figures (intersection: d1-d2 plane; other games: distance vs time).
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
from pathlib import Path

from training.commands.arguments import positive_float, positive_int
from training.experiments.evaluation import EvaluationSettings, evaluate, markdown_table


def add_arguments(parser: argparse.ArgumentParser) -> None:
    defaults = EvaluationSettings()
    parser.add_argument("--checkpoint", required=True, help="value-network checkpoint (controllers.checkpoint)")
    parser.add_argument("--test-set", required=True, help="BVP test set (training.groundtruth.dataset.Dataset.load)")
    parser.add_argument("--out", required=True, help="output directory for metrics.json, metrics.md, figures")
    parser.add_argument("--dt", type=positive_float, default=defaults.dt, help="control period in seconds")
    parser.add_argument("--samples", type=positive_int, default=defaults.samples,
                        help="collision/cost sample points per step (even)")
    parser.add_argument("--autograd", action="store_true", help="costates by torch autograd, not the fast path")
    parser.add_argument("--no-plots", action="store_true", help="skip the figures")
    parser.add_argument("--allow-partial", action="store_true", help="evaluate the shards written so far")
    parser.add_argument("--swap-players", action="store_true",
                        help="evaluate on the players-swapped test set (a (na,a) model on an (a,na) set; exact)")
    parser.add_argument("--feasibility-threshold", type=float, default=None, metavar="P",
                        help="branch checkpoints: select among the classes whose feasibility probability exceeds P "
                             "instead of the stored threshold (0 < P < 1)")
    parser.add_argument("--colliding-margin", type=float, default=None, metavar="M",
                        help="branch checkpoints with colliding heads: add M to a colliding head's total in the "
                             "argmin instead of the stored margin (cost units, >= 0)")
    parser.add_argument("--clean-controls", choices=("true", "false"), default=None,
                        help="branch checkpoints with colliding heads: a selected colliding head's controls from "
                             "its class's collision-free costate (true) or its own (false) instead of the stored "
                             "choice")
    parser.add_argument("--hysteresis", type=float, default=None, metavar="H",
                        help="branch checkpoints: the closed loop keeps its previous class while it is feasible and "
                             "within H of the argmin's total (cost units, >= 0; inf: the first decision's class) "
                             "instead of the stored hysteresis")


def write_json(path: Path, payload: dict) -> None:
    """Write ``payload`` as JSON atomically."""
    handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    with os.fdopen(handle, "w") as stream:
        json.dump(payload, stream, indent=2)
    os.replace(temporary, path)


def run(args: argparse.Namespace) -> int:
    from controllers import ValuePolicy
    from hjgames_env.games import game_from_parameters
    from training.groundtruth.dataset import Dataset

    dataset = Dataset.load(args.test_set, allow_partial=True) if args.allow_partial else Dataset.load(args.test_set)
    if args.swap_players:
        dataset = dataset.swapped()
    metadata = dataset.metadata
    game = game_from_parameters(metadata["game"])
    policy = ValuePolicy.load(args.checkpoint, game=game, fast=not args.autograd,
                              feasibility_threshold=args.feasibility_threshold,
                              colliding_margin=args.colliding_margin,
                              clean_controls=None if args.clean_controls is None else args.clean_controls == "true",
                              hysteresis=args.hysteresis)
    result = evaluate(policy, dataset, EvaluationSettings(dt=args.dt, samples=args.samples))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    metrics = {**result.metrics, "checkpoint": str(args.checkpoint), "test_set": str(args.test_set),
               "game": metadata["game"], "costate_path": "autograd" if args.autograd else "fast",
               "swap_players": args.swap_players}
    threshold = getattr(getattr(policy.value_function, "network", None), "feasibility_threshold", None)
    if threshold is not None:
        metrics["feasibility_threshold"] = threshold
        metrics["colliding_margin"] = policy.value_function.network.colliding_margin
        metrics["clean_controls"] = policy.value_function.network.clean_controls
        metrics["hysteresis"] = policy.value_function.network.hysteresis
    write_json(out / "metrics.json", metrics)
    (out / "metrics.md").write_text(f"# Closed-loop evaluation\n\ncheckpoint `{args.checkpoint}`, test set "
                                    f"`{args.test_set}`\n\n" + markdown_table(result.metrics))
    figures = []
    if not args.no_plots:
        from training.experiments.evaluation_plots import plot

        figures = plot(policy, result, out)
    print(markdown_table(result.metrics), end="")
    print(f"wrote {out / 'metrics.json'}, {out / 'metrics.md'}" + "".join(f", {f}" for f in figures))
    return 0
