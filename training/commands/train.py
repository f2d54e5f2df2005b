"""``hjgames train``: train a value network with one of the five methods (settings flags override the preset).

    hjgames train --game intersection --types a,a --method hl --data data/intersection_a_a_train \\
        --out runs/hl_a_a.pt --seed 0 --minutes 15 [--resume] [--iterations 20000 --activation relu ...]

The state is saved periodically and on SIGINT/SIGTERM; ``--resume`` continues it. A fresh run into an ``--out``
that holds one needs ``--overwrite``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json

import numpy as np

from training.commands.arguments import non_negative_int, positive_float, positive_int
from training.learning.settings import METHODS, add_settings_arguments, settings_from_arguments


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--game", required=True, help="intersection, narrow_road, lane_change or two_drones")
    parser.add_argument("--types", default=None, help="player types for the intersection, e.g. a,na")
    parser.add_argument("--method", required=True, choices=sorted(METHODS))
    parser.add_argument("--data", nargs="+", default=None,
                        help="BVP training dataset directories (training.groundtruth.data.load; several are concatenated in "
                             "order); sl/hl need it")
    parser.add_argument("--trajectories", type=positive_int, default=None,
                        help="use only the first K trajectories of --data (those shards must exist)")
    parser.add_argument("--swap-players", action="store_true",
                        help="learn from a dataset of the swapped game (e.g. (na,a) from (a,na) data; exact)")
    parser.add_argument("--collision-free-only", action="store_true",
                        help="drop the trajectories whose equilibrium grazes the collision set")
    parser.add_argument("--out", required=True, help="checkpoint path (state for --resume goes to OUT.train.pt)")
    parser.add_argument("--seed", type=non_negative_int, default=0)
    parser.add_argument("--minutes", type=positive_float, default=None, help="training wall-clock budget")
    parser.add_argument("--resume", action="store_true",
                        help="continue from OUT.train.pt with the same settings (--minutes, --threads, --quiet, "
                             "--checkpoint-every and --log-every may change)")
    parser.add_argument("--overwrite", action="store_true", help="start afresh where OUT already holds a run")
    parser.add_argument("--init", default=None,
                        help="start from this value-network checkpoint's weights (EL: its B network)")
    parser.add_argument("--threads", type=positive_int, default=1, help="torch CPU threads (default 1)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    add_settings_arguments(parser)


def make_game_for(name: str, types: str | None):
    """The game ``name`` with ``types`` ("a,na") when given."""
    from hjgames_env.games import make_game

    return make_game(name, types=tuple(types.split(","))) if types else make_game(name)


def data_seconds(dataset) -> float | None:
    """Seconds the dataset took to generate: the sum of per-state solver seconds, else a metadata wall time."""
    seconds = dataset.get("seconds") if isinstance(dataset, dict) else getattr(dataset, "seconds", None)
    if seconds is not None:
        return float(np.nansum(np.asarray(seconds, dtype=float)))
    meta = dataset["metadata"] if isinstance(dataset, dict) else getattr(dataset, "metadata", {}) or {}
    for key in ("wall_seconds", "wall_time_s", "wall_s", "seconds", "solve_seconds", "elapsed_s"):
        if isinstance(meta.get(key), (int, float)):
            return float(meta[key])
    return None


def first_trajectories(dataset: dict, count: int) -> dict:
    """The first ``count`` trajectories (in dataset order) of a possibly partial dataset."""
    index = np.asarray(dataset.get("index", np.arange(len(dataset["x0"]))))
    if not np.array_equal(index[:count], np.arange(min(count, len(index)))) or len(index) < count:
        raise ValueError(f"the dataset does not yet hold its first {count} trajectories ({len(index)} present)")
    return take_rows(dataset, slice(0, count), trajectories_used=count)


def take_rows(dataset: dict, rows, **metadata) -> dict:
    """The trajectories ``rows`` (a slice or a boolean mask) of every per-trajectory array; ``metadata`` added."""
    count = len(dataset["collision"])
    keep = {key: (value[rows] if isinstance(value, np.ndarray) and len(value) == count else value)
            for key, value in dataset.items()}
    keep["metadata"] = {**dataset["metadata"], **metadata}
    return keep


def collision_free_trajectories(dataset: dict) -> dict:
    """Only the trajectories whose equilibrium stays outside the collision set (``collision`` False)."""
    colliding = np.asarray(dataset["collision"], dtype=bool)
    return take_rows(dataset, ~colliding, collision_free_only=True, trajectories_dropped_colliding=int(colliding.sum()))


def check_dataset_game(dataset, game) -> None:
    """Refuse a dataset whose recorded game differs from the one being trained."""
    from hjgames_env.games import canonical_parameters, game_parameters

    meta = dataset["metadata"] if isinstance(dataset, dict) else getattr(dataset, "metadata", {}) or {}
    stored = meta.get("game")
    # canonical: parameters added after the dataset was made take their defaults
    if stored is not None and canonical_parameters(stored) != game_parameters(game):
        raise ValueError(f"the dataset is for {stored}, not {game_parameters(game)} (use --swap-players for the "
                         f"swapped types)")


def run(args: argparse.Namespace) -> int:
    import torch

    from training.learning.methods import fit
    from training.learning.trainer import check_fresh_output

    if not args.resume:
        check_fresh_output(args.out, args.overwrite)
    torch.set_num_threads(args.threads)
    game = make_game_for(args.game, args.types)
    settings = settings_from_arguments(args.method, args.game, args)
    dataset = None
    if args.data:
        from training.groundtruth.data import concatenate, load

        partial = args.trajectories is not None
        dataset = concatenate([load(path, allow_partial=partial and position == len(args.data) - 1)
                               for position, path in enumerate(args.data)])
        if args.trajectories is not None:
            dataset = first_trajectories(dataset, args.trajectories)
        if args.collision_free_only:
            dataset = collision_free_trajectories(dataset)
        if args.swap_players:
            from training.learning.methods.common import swap_dataset

            dataset = swap_dataset(dataset)
        check_dataset_game(dataset, game)
    trainer = fit(game, args.method, settings, args.out, dataset, seed=args.seed, minutes=args.minutes,
                  resume=args.resume, progress=not args.quiet, data_seconds=data_seconds(dataset) if dataset else None,
                  data_path=" ".join(args.data) if args.data else None, init=args.init)
    summary = {"out": str(args.out), "iteration": trainer.iteration, "total": trainer.total,
               "training_seconds": round(trainer.elapsed, 1), "stopped_early": trainer.stopped_early,
               "final_terms": trainer.last_terms, "settings": dataclasses.asdict(settings)}
    print(json.dumps(summary, indent=1, default=str))
    return 0
