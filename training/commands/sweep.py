"""``hjgames sweep``: one training recipe over seeds (and variants), each run a result row; resumable, local or Ray.

    hjgames sweep --label sl-tanh --seeds 0,1,2 --out runs/sweep --results results/intersection \\
        --test gt=data/intersection_a_a_test_gt --validation gt=data/intersection_a_a_validation_gt --ship \\
        -- --game intersection --types a,a --method sl --data data/intersection_a_a_train --activation tanh
    hjgames sweep ... --variant tanh="--activation tanh" --variant sin="--activation sin" -- ...
    hjgames sweep ... --backend ray --address auto -- ...

The flags after ``--`` are ``hjgames train``'s, less ``--seed``, ``--out``, ``--threads``, ``--resume`` and
``--overwrite``, which the sweep sets per run (:mod:`training.experiments.sweep`). Each run is evaluated on every
``--test`` (and ``--validation``) set into ``<results>/rows/``, as ``hjgames record`` does; ``tables.md`` is
regenerated; with ``--ship`` the validation sets choose each variant's shipped seed (``--select``), and the shipped
metadata holds every seed's test figures. Rerunning the command keeps finished runs and resumes the others.
"""

from __future__ import annotations

import argparse
import json
import pathlib

from training.commands.arguments import non_negative_int, positive_int


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from training.experiments.record import SELECTION_RULES

    parser.add_argument("--label", required=True, help="row label of the recipe, e.g. sl-tanh")
    parser.add_argument("--seeds", required=True, help="training seeds, e.g. 0,1,2 or 0-2")
    parser.add_argument("--variant", action="append", default=[],
                        help="NAME=FLAGS: extra train flags of a variant (label LABEL-NAME); repeat for several")
    parser.add_argument("--out", required=True, help="run folders go to OUT/<label>/seed<seed>/")
    parser.add_argument("--results", required=True, help="results folder (rows/ and tables.md go here)")
    parser.add_argument("--test", action="append", default=[], help="NAME=PATH of a test set (gt, xp)")
    parser.add_argument("--validation", action="append", default=[],
                        help="NAME=PATH of a validation set (hjgames data --validation-set); chooses the shipped seed")
    parser.add_argument("--max-states", type=non_negative_int, default=None,
                        help="evaluate on the first N states of each set only")
    parser.add_argument("--allow-partial", action="store_true", help="evaluate on the shards a set has so far")
    parser.add_argument("--select", choices=SELECTION_RULES, default="best",
                        help="with --ship: ship the best or the median seed on validation")
    parser.add_argument("--ship", action="store_true", help="ship each variant's chosen seed (controllers/pretrained)")
    parser.add_argument("--backend", default="process", choices=("process", "ray"),
                        help="a local process pool, or one Ray task per run (docs/scaling.md)")
    parser.add_argument("--address", default=None,
                        help="with --backend ray: the cluster to join (HOST:PORT or auto); default a local one")
    parser.add_argument("--workers", type=positive_int, default=None,
                        help="runs at a time locally (default: cores / threads); with Ray the local cluster's CPUs")
    parser.add_argument("--threads", type=positive_int, default=1, help="torch threads (and CPUs) per run")
    parser.add_argument("train", nargs=argparse.REMAINDER, help="-- then the hjgames train flags of the recipe")


def record_arguments(args: argparse.Namespace) -> tuple[str, ...]:
    """The evaluation flags handed to each run's ``hjgames record`` row."""
    flags = [item for spec in args.test for item in ("--test", spec)]
    flags += [item for spec in args.validation for item in ("--validation", spec)]
    if args.max_states is not None:
        flags += ["--max-states", str(args.max_states)]
    return tuple(flags + (["--allow-partial"] if args.allow_partial else []))


def describe(run, result: dict) -> str:
    """One line per finished run: label, seed, what happened, its X_GT test collision rate."""
    row = result["row"]
    rate = None if row is None else row["tests"].get("gt", {}).get("collision_rate")
    figure = "" if rate is None else f", X_GT col. {100 * rate:.2f} %"
    return f"{run.label} seed {run.seed}: {result['status']}{figure} ({run.folder})"


def run(args: argparse.Namespace) -> int:
    from training.experiments import record
    from training.experiments.sweep import parse_seeds, parse_variant, plan, sweep
    from training.runtime import atomic

    train_arguments = tuple(args.train[1:] if args.train[:1] == ["--"] else args.train)
    if not train_arguments:
        raise ValueError("give the recipe's hjgames train flags after --, e.g. -- --game intersection --method sl ...")
    if not args.test:
        raise ValueError("give at least one --test NAME=PATH to evaluate each run on")
    if args.ship and not args.validation:
        raise ValueError("--ship chooses the seed on validation: give --validation NAME=PATH")
    for spec in args.test + args.validation:
        record._parse_spec(spec, "--test/--validation")
    variants = tuple(parse_variant(text) for text in args.variant)
    runs = plan(args.label, parse_seeds(args.seeds), train_arguments, args.out, variants, args.threads)
    results = sweep(runs, record_arguments(args), args.backend, args.workers, args.address,
                    report=lambda run_, result: print(describe(run_, result), flush=True))
    folder = pathlib.Path(args.results)
    rows_by_label: dict[str, list[dict]] = {}
    for result in results:
        if result["row"] is not None:
            path = record.row_path(folder, result["row"])
            path.parent.mkdir(parents=True, exist_ok=True)
            atomic.write_json(path, result["row"])
            rows_by_label.setdefault(result["row"]["label"], []).append(result["row"])
    unfinished = [f"{run_.label} seed {run_.seed} ({result['status']})" for run_, result in zip(runs, results)
                  if result["row"] is None]
    print(f"wrote {sum(map(len, rows_by_label.values()))} rows into {folder / 'rows'}, {record.write_tables(folder)}")
    for label, rows in rows_by_label.items():
        if args.validation:
            chosen = record.select(rows, args.select)
            print(f"{label}: seed {chosen['seed']} chosen on validation ({args.select}); test X_GT col. per seed: "
                  + json.dumps({row["seed"]: row["tests"].get("gt", {}).get("collision_rate") for row in rows}))
            if args.ship and not unfinished:
                print(f"shipped {record.ship(chosen, rows, args.select)}")
    if unfinished:
        print(f"not finished (rerun the same command to resume them): {', '.join(unfinished)}")
        return 1
    return 0
