"""Wall time and peak memory of the intersection DP solver (training.dp.solver) per grid size, full 3 s horizon.

Each grid runs in its own subprocess so that its peak resident memory (ru_maxrss) is its own. The last line is
``grid_91x18x91x18_s=<float> peak_gib=<float> speedup_vs_plain=<float>`` (the authors' grid, dx = 1 m). Timings
on a shared machine are upper bounds of the solver's own cost.

    python benchmarks/dp.py                # dx = 3, 2, 1
    python benchmarks/dp.py --dx 1 0.5     # any list; the dx = 1 line is always printed last
    python benchmarks/dp.py --no-baseline  # without the anchor (speedup_vs_plain=nan)

The solver runs on all cores and, for symmetric pairs, solves V_1 only (``training.dp.solver.solve``); the anchor is the
plain single-thread two-value solve at dx = 1, measured in the same run; ``speedup_vs_plain`` is its wall time
over the solver's.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time


def measure(dx: float, types: str, plain: bool = False) -> dict:
    """Solve once at spacing ``dx``; wall seconds (setup included), peak RSS, grid shape and steps.

    ``plain``: one thread and both values solved (the solver before threads and symmetry)."""
    from hjgames_env.games import make_game
    from training.dp.solver import DPSettings, solve

    game = make_game("intersection", types=tuple(types.split(",")))
    start = time.perf_counter()
    options = {"threads": 1, "use_symmetry": False} if plain else {}
    solution = solve(game, DPSettings(position_step=dx, snapshot_interval=game.horizon), progress=False, **options)
    seconds = time.perf_counter() - start
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024 / 2**30  # Linux reports KiB
    return {"dx": dx, "shape": solution.metadata["shape"], "steps": solution.metadata["steps"],
            "seconds": seconds, "peak_gib": peak, "cpu_seconds": time.process_time()}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dx", type=float, nargs="+", default=[3.0, 2.0, 1.0])
    parser.add_argument("--types", default="a,a")
    parser.add_argument("--baseline", action=argparse.BooleanOptionalAction, default=True,
                        help="also time the plain solve (one thread, both values) at dx = 1, the anchor")
    parser.add_argument("--single", type=float, default=None, help=argparse.SUPPRESS)
    parser.add_argument("--plain", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.single is not None:
        print(json.dumps(measure(args.single, args.types, args.plain)))
        return 0
    sizes = [dx for dx in args.dx if dx != 1.0] + [1.0]
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    environment = dict(os.environ, PYTHONPATH=root + os.pathsep + os.environ.get("PYTHONPATH", ""))

    def run(dx: float, plain: bool = False) -> dict:
        command = [sys.executable, os.path.abspath(__file__), "--single", str(dx), "--types", args.types]
        output = subprocess.run(command + (["--plain"] if plain else []), check=True, capture_output=True,
                                text=True, env=environment)
        return json.loads(output.stdout.strip().splitlines()[-1])

    if args.baseline:
        plain = run(1.0, plain=True)
        print(f"plain dx=1 (1 thread, both values): wall_s={plain['seconds']:.1f} cpu_s={plain['cpu_seconds']:.1f}"
              f" peak_gib={plain['peak_gib']:.2f}", flush=True)
    result = None
    for dx in sizes:
        result = run(dx)
        shape = "x".join(str(count) for count in result["shape"])
        nodes = result["shape"][0] * result["shape"][1] * result["shape"][2] * result["shape"][3]
        print(f"dx={dx:g} grid={shape} nodes={nodes}"
              f" steps={result['steps']} wall_s={result['seconds']:.1f} cpu_s={result['cpu_seconds']:.1f}"
              f" peak_gib={result['peak_gib']:.2f}", flush=True)
    speedup = plain["seconds"] / result["seconds"] if args.baseline else float("nan")
    if not args.baseline:
        print("--no-baseline: the plain solve was not run, speedup_vs_plain is nan")
    shape = "x".join(str(count) for count in result["shape"])
    print(f"grid_{shape}_s={result['seconds']:.2f} peak_gib={result['peak_gib']:.3f} speedup_vs_plain={speedup:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
