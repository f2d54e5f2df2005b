"""``hjgames dp``: solve the intersection's two coupled HJ values on a grid; save the grid (npz).

Example: ``hjgames dp --types a,a --dx 0.5 --snapshot-interval 3 --output data/dp/aa_dx0.5.npz``
(resumable: an interrupted run restarts from ``<output>.checkpoint.npz``).
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--types", default="a,a", help="player types, e.g. a,a or a,na")
    parser.add_argument("--dx", type=float, default=1.0, help="grid spacing of the positions (m)")
    parser.add_argument("--dv", type=float, default=None, help="grid spacing of the speeds (m/s); default --dx")
    parser.add_argument("--cfl", type=float, default=0.8, help="Courant number of the speed directions")
    parser.add_argument("--snapshot-interval", type=float, default=0.1, help="time-to-go between stored grids (s)")
    parser.add_argument("--output", default=None, help="npz path (default data/dp/intersection_<types>_dx<dx>.npz)")
    parser.add_argument("--checkpoint-every", type=float, default=300.0, help="seconds between checkpoints")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    from hjgames_env.games import make_game
    from training.dp import DPSettings, solve

    types = tuple(args.types.split(","))
    game = make_game("intersection", types=types)
    settings = DPSettings(position_step=args.dx, speed_step=args.dv, cfl=args.cfl,
                          snapshot_interval=args.snapshot_interval)
    output = args.output or os.path.join("data", "dp", f"intersection_{'_'.join(types)}_dx{args.dx:g}.npz")
    checkpoint = output + ".checkpoint.npz"
    start = time.perf_counter()
    solution = solve(game, settings, progress=not args.no_progress, checkpoint=checkpoint,
                     checkpoint_every=args.checkpoint_every)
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
