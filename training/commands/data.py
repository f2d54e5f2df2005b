"""``hjgames data``: BVP ground-truth datasets (training sets and the paper's test sets).

    hjgames data --game intersection --types a,a --n 1000 --domain gt --seed 0 --out data/train_a_a
    hjgames data --game intersection --types a,na --test-set --out data/test_a_na_gt          # 600 X_GT
    hjgames data --game intersection --types a,a --test-set --domain xp --out data/test_a_a_xp  # 500 X_XP
    hjgames data --game intersection --types a,a --validation-set --out data/validation_a_a_gt  # 600 X_GT
    hjgames data --game narrow_road --states my_states.npy --out data/mine
    hjgames data --game narrow_road --test-set --backend ray --address auto --out data/narrow_road_test_gt

``--test-set`` means: 600 states from X_GT (500 from X_XP with ``--domain xp``), seed 1000 unless ``--seed``
is given, output grid 0.02 s unless ``--time-step`` is given. ``--validation-set`` is the same with seed 2000:
held-out states for choosing settings, disjoint from the test set and from training seeds (0, 1, ...).
Rerunning a command resumes it; one command at a time may write a folder.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
from pathlib import Path

import numpy as np

from training.commands.arguments import game_with_types, non_negative_int, positive_float, positive_int


@dataclasses.dataclass(frozen=True)
class HeldOutSet:
    """A held-out state set: its seed, state count per domain and output time grid."""

    name: str
    seed: int
    counts: tuple[tuple[str, int], ...] = (("gt", 600), ("xp", 500))
    time_step: float = 0.02

    def count(self, domain: str) -> int:
        """States drawn from ``domain`` (600 for a domain without its own count)."""
        return dict(self.counts).get(domain, 600)


TEST_SET = HeldOutSet("test_set", seed=1000)
VALIDATION_SET = HeldOutSet("validation_set", seed=2000)
DEFAULT_COUNT, DEFAULT_SEED, DEFAULT_TIME_STEP = 1000, 0, 0.1


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--game", default="intersection", help="intersection, narrow_road, lane_change, two_drones")
    parser.add_argument("--types", default=None, help="intersection player types, e.g. a,na")
    parser.add_argument("--n", type=positive_int, default=None, help="number of initial states (default 1000)")
    parser.add_argument("--domain", default="gt", help="sampling domain: gt, hj, or xp (intersection)")
    parser.add_argument("--method", default="uniform", choices=("uniform", "lhs"), help="state sampling")
    parser.add_argument("--seed", type=non_negative_int, default=None,
                        help="sampling seed (default 0; test sets 1000, validation sets 2000)")
    parser.add_argument("--states", default=None, help="explicit initial states, a .npy file of shape (N, n)")
    held_out = parser.add_mutually_exclusive_group()
    held_out.add_argument("--test-set", action="store_true",
                          help="the paper's test set: 600 X_GT (500 X_XP with --domain xp) states, seed 1000, 0.02 s")
    held_out.add_argument("--validation-set", action="store_true",
                          help="a validation set: as --test-set with seed 2000 (disjoint from training and test seeds)")
    parser.add_argument("--time-step", type=positive_float, default=None, help="output time grid (default 0.1 s)")
    parser.add_argument("--out", required=True, help="output directory (resumable)")
    parser.add_argument("--workers", type=positive_int, default=None, help="processes (default: all cores)")
    parser.add_argument("--backend", default="process", choices=("process", "ray"),
                        help="parallel backend: a process pool, or one Ray task per shard (docs/scaling.md)")
    parser.add_argument("--address", default=None,
                        help="with --backend ray: the cluster to join (HOST:PORT, or auto for the one `ray start` "
                             "made here); default a local cluster of --workers CPUs")
    parser.add_argument("--shard-size", type=positive_int, default=25, help="states per shard file")
    parser.add_argument("--search", default="classes", choices=("classes", "all"), help="multi-start strategy")
    parser.add_argument("--class-tries", type=positive_int, default=None,
                        help="most guesses tried per interaction class (default: the game's bvp_preset, "
                             "hjgames_env.games.SolverPreset)")
    parser.add_argument("--class-solutions", type=positive_int, default=None,
                        help="stop a class once this many of its guesses converged (default 1)")
    parser.add_argument("--colliding-class-solutions", type=positive_int, default=None,
                        help="... or this many while all of the class's equilibria collide (default 2; 1: stop at the "
                             "first converged guess even if it collides)")
    parser.add_argument("--skip-colliding", default="auto", choices=("auto", "yes", "no"),
                        help="skip colliding-rollout guesses once a collision-free equilibrium converged (auto: "
                             "per game, searched on the intersection, where grazing equilibria can be cheapest)")
    parser.add_argument("--skip-within-class", default="auto", choices=("auto", "yes", "no"),
                        help="skip a colliding-rollout guess only once a collision-free equilibrium of its own "
                             "interaction class converged (auto: per game, on for the drones, whose side of passage "
                             "above can start only from colliding rollouts)")
    parser.add_argument("--guess-checkpoint", type=Path, default=None,
                        help="a value-policy checkpoint of the same game: its closed-loop rollout from each state is "
                             "one more initial guess, kept where it reaches a cheaper equilibrium (its sha256 goes "
                             "into the manifest)")
    parser.add_argument("--branches", action="store_true",
                        help="also keep the cheapest equilibrium of every interaction class (who passes first; "
                             "arrays branch_*), the data of branch value models (hjgames train --method branch)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def held_out_set(args: argparse.Namespace) -> HeldOutSet | None:
    """The held-out set the flags ask for (``--test-set`` or ``--validation-set``), else None."""
    return TEST_SET if args.test_set else VALIDATION_SET if args.validation_set else None


def load_states(path: str) -> np.ndarray:
    """Initial states from a ``.npy`` file; a clear error if it is missing or not an array file."""
    try:
        return np.load(path, allow_pickle=False)
    except FileNotFoundError:
        raise FileNotFoundError(f"--states {path}: no such file") from None
    except (OSError, ValueError) as error:
        raise ValueError(f"--states {path} is not a .npy array file ({error})") from None


def run(args: argparse.Namespace) -> int:
    from training.groundtruth.bvp import BVPSettings
    from training.groundtruth.data import initial_states

    if args.address is not None and args.backend != "ray":
        raise ValueError("--address joins a Ray cluster: add --backend ray")
    game = game_with_types(args.game, args.types)
    held_out = held_out_set(args)
    time_step = args.time_step if args.time_step is not None else held_out.time_step if held_out else DEFAULT_TIME_STEP
    seed = args.seed if args.seed is not None else held_out.seed if held_out else DEFAULT_SEED
    if args.states is not None:
        states = load_states(args.states)
        origin = {"states_file": str(args.states)}
    else:
        count = args.n if args.n is not None else held_out.count(args.domain) if held_out else DEFAULT_COUNT
        states = initial_states(game, count, args.domain, seed, args.method)
        origin = {"domain": args.domain, "method": args.method, "seed": seed}
    choice = {"auto": None, "yes": True, "no": False}
    skip_colliding, skip_within_class = choice[args.skip_colliding], choice[args.skip_within_class]
    searched = {name: getattr(args, name) for name in ("class_tries", "class_solutions", "colliding_class_solutions")
                if getattr(args, name) is not None}
    if args.guess_checkpoint is not None:
        if not args.guess_checkpoint.is_file():
            raise FileNotFoundError(f"--guess-checkpoint {args.guess_checkpoint}: no such file (a checkpoint saved by "
                                    "`hjgames train`, e.g. controllers/pretrained/two_drones_branch.pt)")
        guessed = {"guess_checkpoint": str(args.guess_checkpoint),
                   "guess_checkpoint_sha256": hashlib.sha256(args.guess_checkpoint.read_bytes()).hexdigest()}
    else:
        guessed = {}
    settings = BVPSettings(time_step=time_step, search=args.search, skip_colliding=skip_colliding,
                           skip_within_class=skip_within_class, branches=args.branches, **guessed, **searched)
    dataset = make_dataset(game, states, origin, args.out, settings, held_out, shard_size=args.shard_size,
                           workers=args.workers, backend=args.backend, progress=not args.quiet,
                           address=args.address)
    return 0 if dataset.converged.all() else 1


def make_dataset(game, states: np.ndarray, origin: dict, out, settings, held_out: HeldOutSet | None = None, *,
                 shard_size: int = 25, workers: int | None = None, backend: str = "process", progress: bool = True,
                 address: str | None = None):
    """Solve ``states (N, n)`` into ``out`` (resuming), recording where they came from; print a line, return it."""
    from training.groundtruth.data import generate
    from training.groundtruth.dataset import Dataset

    metadata = {**origin, "test_set": held_out is TEST_SET, "validation_set": held_out is VALIDATION_SET}
    directory = generate(game, states, out, settings, shard_size=shard_size, workers=workers, backend=backend,
                         metadata=metadata, progress=progress, address=address)
    dataset = Dataset.load(directory)
    print(describe(directory, dataset))
    return dataset


def describe(directory, dataset) -> str:
    """One line on a generated dataset: states, converged, colliding equilibria, solver seconds."""
    converged = dataset.converged
    return (f"{directory}: {len(converged)} states, {int(converged.sum())} converged, "
            f"{int(dataset.collision[converged].sum())} colliding equilibria, "
            f"{float(dataset.seconds.sum()):.1f} s solver time"
            + ("" if dataset.cpu_seconds is None else f" ({float(dataset.cpu_seconds.sum()):.1f} CPU s)"))
