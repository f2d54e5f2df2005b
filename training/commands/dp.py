"""``hjgames dp``: solve the intersection's two coupled HJ values on a grid; save the grid (npz).

Solve: ``hjgames dp --types a,a --dx 0.5 --snapshot-interval 3 --output data/dp/aa_dx0.5.npz``
(resumable: an interrupted run restarts from ``<output>.checkpoint.npz``).
Compare solved grids with the BVP on the paper's slice (v1 = v2 = 18, t = 0, d in [15, 40]^2), heat maps:
``hjgames dp --compare data/dp/aa_dx1.npz data/dp/aa_dx0.5.npz --bvp-spacing 1.25 --plots results/intersection``.
Closed loop of the DP policy on a BVP test set: ``hjgames dp --evaluate data/dp/aa_dx1.npz --test-set DIR``.
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np

from training.commands.arguments import positive_float, positive_int


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--types", default="a,a", help="player types, e.g. a,a or a,na")
    parser.add_argument("--dx", type=positive_float, default=1.0, help="grid spacing of the positions (m)")
    parser.add_argument("--dv", type=positive_float, default=None,
                        help="grid spacing of the speeds (m/s); default --dx")
    parser.add_argument("--cfl", type=positive_float, default=0.8, help="Courant number of the speed directions")
    parser.add_argument("--snapshot-interval", type=positive_float, default=0.1,
                        help="time-to-go between stored grids (s)")
    parser.add_argument("--output", default=None, help="npz path (default data/dp/intersection_<types>_dx<dx>.npz)")
    parser.add_argument("--checkpoint-every", type=positive_float, default=300.0, help="seconds between checkpoints")
    parser.add_argument("--threads", type=positive_int, default=None, help="solver threads (default: all cores)")
    parser.add_argument("--no-symmetry", action="store_true",
                        help="solve both values even for a symmetric pair (default: V_1 only, V_2 its transpose)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--compare", nargs="+", default=None, metavar="GRID",
                        help="solved grids (npz) to compare with BVP values on the slice; nothing is solved")
    parser.add_argument("--bvp-spacing", type=positive_float, default=1.25, help="BVP lattice spacing on the slice (m)")
    parser.add_argument("--bvp-cache", default=None, help="npz cache of BVP slice values (default data/dp/...)")
    parser.add_argument("--plots", default=None, help="folder for dp_slice_*.png heat maps")
    parser.add_argument("--evaluate", default=None, metavar="GRID", help="closed-loop test of a solved grid")
    parser.add_argument("--test-set", default=None, help="BVP test set for --evaluate (training.groundtruth.dataset.Dataset.load)")


def run(args: argparse.Namespace) -> int:
    if args.compare:
        return _compare(args)
    if args.evaluate:
        return _evaluate(args)
    from hjgames_env.games import make_game
    from training.dp.solver import DPSettings, solve

    types = tuple(args.types.split(","))
    game = make_game("intersection", types=types)
    settings = DPSettings(position_step=args.dx, speed_step=args.dv, cfl=args.cfl,
                          snapshot_interval=args.snapshot_interval)
    output = args.output or os.path.join("data", "dp", f"intersection_{'_'.join(types)}_dx{args.dx:g}.npz")
    checkpoint = output + ".checkpoint.npz"
    start = time.perf_counter()
    solution = solve(game, settings, progress=not args.no_progress, checkpoint=checkpoint,
                     checkpoint_every=args.checkpoint_every, threads=args.threads,
                     use_symmetry=not args.no_symmetry)
    elapsed = time.perf_counter() - start
    solution.metadata["wall_seconds"] = elapsed
    solution.save(output)
    if os.path.exists(checkpoint):
        os.remove(checkpoint)
    speed = solution.axes[1]
    target = int(np.argmin(np.abs(speed - game.target_speed)))
    final = solution.grids[-1][:, :, target, :, target]  # t = 0, v1 = v2 = nearest 18 m/s
    summary = {"output": output, "shape": solution.metadata["shape"], "steps": solution.metadata["steps"],
               "time_step": solution.metadata["time_step"], "wall_seconds": round(elapsed, 1),
               "slice_speed": float(speed[target]), "slice_value_range": [float(final.min()), float(final.max())]}
    print(json.dumps(summary))
    return 0


def _compare(args: argparse.Namespace) -> int:
    """Mean/max |V_BVP - V_DP| on the slice for each grid; heat maps of V_1 (BVP, each DP, |difference|)."""
    from training.dp.compare import bvp_slice, differences, dp_slice, heat_maps
    from training.dp.value import DPValue

    solutions = [DPValue.load(path) for path in args.compare]
    game = solutions[0].game
    if any(solution.game != game for solution in solutions):
        raise ValueError("all compared grids must be solved for the same game")
    positions = np.linspace(15.0, 40.0, int(round(25.0 / args.bvp_spacing)) + 1)
    types = "_".join(game.types)
    cache = args.bvp_cache or os.path.join("data", "dp", f"bvp_slice_{types.replace('_', '')}_{args.bvp_spacing:g}.npz")
    bvp = bvp_slice(game, positions, game.target_speed, cache=cache, progress=not args.no_progress)
    panels, rows = [], []
    for path, solution in zip(args.compare, solutions):
        values = dp_slice(solution, positions, game.target_speed)
        shape = "x".join(str(count) for count in solution.metadata["shape"])
        row = {"grid": path, "shape": shape, "dx": solution.metadata["settings"]["position_step"],
               **differences(values, bvp)}
        rows.append(row)
        print(json.dumps(row))
        panels.append((shape, values))
    if args.plots:
        os.makedirs(args.plots, exist_ok=True)
        heat_maps(os.path.join(args.plots, f"dp_slice_{types}.png"), positions, bvp["value"], panels)
    return 0


def _evaluate(args: argparse.Namespace) -> int:
    """Closed-loop metrics (training.experiments.evaluation) of the policy u_i* = argmin H_i(x, dV_i/dx from the grid)."""
    from controllers import ValuePolicy
    from training.groundtruth.dataset import Dataset
    from training.dp.value import DPValue
    from training.experiments.evaluation import evaluate

    if not args.test_set:
        raise ValueError("--evaluate needs --test-set")
    solution = DPValue.load(args.evaluate)
    result = evaluate(ValuePolicy(solution), Dataset.load(args.test_set, allow_partial=True))
    print(json.dumps({"grid": args.evaluate, "test_set": args.test_set, **result.metrics}))
    return 0
