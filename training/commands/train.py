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
from training.groundtruth.dataset import Dataset
from training.learning.methods import METHODS
from training.learning.settings import add_settings_arguments, settings_from_arguments


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--game", required=True, help="intersection, narrow_road, lane_change or two_drones")
    parser.add_argument("--types", default=None, help="player types for the intersection, e.g. a,na")
    parser.add_argument("--method", required=True, choices=list(METHODS))
    parser.add_argument("--data", nargs="+", default=None,
                        help="BVP training dataset directories (training.groundtruth.dataset.Dataset.load; several are concatenated in "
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
                        help="start from this value-network checkpoint's weights (EL: its B network; branch: a branch "
                             "checkpoint, every head and the feasibility network)")
    parser.add_argument("--threads", type=positive_int, default=1, help="torch CPU threads (default 1)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    add_settings_arguments(parser)


def make_game_for(name: str, types: str | None):
    """The game ``name`` with ``types`` ("a,na") when given."""
    from hjgames_env.games import make_game

    return make_game(name, types=tuple(types.split(","))) if types else make_game(name)


def _summed(per_state) -> float | None:
    """The NaN-skipping sum of a per-state array, None where the dataset has none."""
    return None if per_state is None else float(np.nansum(np.asarray(per_state, dtype=float)))


def data_seconds(dataset: Dataset) -> float | None:
    """Seconds the dataset took to generate: the sum of per-state solver seconds, else a metadata wall time."""
    if dataset.seconds is not None:
        return _summed(dataset.seconds)
    for key in ("wall_seconds", "wall_time_s", "wall_s", "seconds", "solve_seconds", "elapsed_s"):
        if isinstance(dataset.metadata.get(key), (int, float)):
            return float(dataset.metadata[key])
    return None


def data_cpu_seconds(dataset: Dataset) -> float | None:
    """CPU seconds the dataset took to generate: the sum of per-state solver CPU seconds (None where unrecorded)."""
    return _summed(dataset.cpu_seconds)


def check_dataset_game(dataset: Dataset, game) -> None:
    """Refuse a dataset whose recorded game differs from the one being trained."""
    from hjgames_env.games import canonical_parameters, game_parameters

    stored = dataset.metadata.get("game")
    # canonical: parameters added after the dataset was made take their defaults
    if stored is not None and canonical_parameters(stored) != game_parameters(game):
        raise ValueError(f"the dataset is for {stored}, not {game_parameters(game)} (use --swap-players for the "
                         f"swapped types)")


def training_data(paths: list[str], game, trajectories: int | None = None, collision_free_only: bool = False,
                  swap_players: bool = False) -> Dataset:
    """The datasets at ``paths`` concatenated, cut to their first ``trajectories`` (the last may be partial then),
    optionally without colliding equilibria and with the players swapped; refused unless they are ``game``'s."""
    partial = trajectories is not None
    dataset = Dataset.concatenate([Dataset.load(path, allow_partial=partial and position == len(paths) - 1)
                                   for position, path in enumerate(paths)])
    if trajectories is not None:
        dataset = dataset.first(trajectories)
    if collision_free_only:
        dataset = dataset.collision_free()
    if swap_players:
        dataset = dataset.swapped()
    check_dataset_game(dataset, game)
    return dataset


def summary(trainer, settings, out) -> dict:
    """What a finished (or stopped) training run prints: iterations, seconds, last loss terms, settings."""
    return {"out": str(out), "iteration": trainer.iteration, "total": trainer.total,
            "training_seconds": round(trainer.elapsed, 1), "stopped_early": trainer.stopped_early,
            "final_terms": trainer.last_terms, "settings": dataclasses.asdict(settings)}


def run(args: argparse.Namespace) -> int:
    import torch

    from training.learning.methods import fit
    from training.learning.trainer import check_fresh_output

    if not args.resume:
        check_fresh_output(args.out, args.overwrite)
    torch.set_num_threads(args.threads)
    game = make_game_for(args.game, args.types)
    settings = settings_from_arguments(args.method, game, args)
    dataset = None
    if args.data:
        dataset = training_data(args.data, game, args.trajectories, args.collision_free_only, args.swap_players)
    trainer = fit(game, args.method, settings, args.out, dataset, seed=args.seed, minutes=args.minutes,
                  resume=args.resume, progress=not args.quiet,
                  data_seconds=data_seconds(dataset) if dataset is not None else None,
                  data_cpu_seconds=data_cpu_seconds(dataset) if dataset is not None else None,
                  data_path=" ".join(args.data) if args.data else None, init=args.init)
    print(json.dumps(summary(trainer, settings, args.out), indent=1, default=str))
    return 0
