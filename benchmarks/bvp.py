"""BVP solver benchmark: seconds per initial state on one core, success rate and mean guesses tried, per game.

    python benchmarks/bvp.py                 # 20 X_GT states per game, seed 0
    python benchmarks/bvp.py --count 5 --games intersection

Single process, one torch thread and one BLAS thread (as in ``hjgames data``'s workers). Both wall-clock and
process CPU seconds are printed; the last line reports CPU seconds per state (= seconds per state per core,
robust to other jobs sharing the cores; on a loaded machine even CPU time is inflated by cache contention, so it
is an upper bound): ``intersection_s_per_state=... narrow_road_s_per_state=... lane_change_s_per_state=...
two_drones_s_per_state=...`` (``nan`` for a game not run).
"""

from __future__ import annotations

import argparse
import time

from training import worker_environment

worker_environment.apply()  # one BLAS thread, before numpy loads

import numpy as np  # noqa: E402
import torch  # noqa: E402

from hjgames_env.games import GAMES, make_game, sample_states  # noqa: E402
from training.bvp import solve_equilibrium  # noqa: E402


def benchmark(name: str, count: int, seed: int) -> dict:
    """Solve ``count`` seeded X_GT states of game ``name``; timing, success and guesses tried."""
    game = make_game(name)
    states = sample_states(game, "gt", count, np.random.default_rng(seed))
    converged, guesses, collisions, failures = 0, [], 0, []
    start, cpu = time.perf_counter(), time.process_time()
    for x0 in states:
        equilibrium = solve_equilibrium(game, x0)
        guesses.append(equilibrium.guesses_tried)
        if equilibrium.converged:
            converged += 1
            collisions += equilibrium.collision
        else:
            failures.append(equilibrium.reason[:120])
    seconds = (time.perf_counter() - start) / count
    return {"seconds": seconds, "cpu": (time.process_time() - cpu) / count, "success": converged / count, "guesses": float(np.mean(guesses)),
            "collisions": collisions, "failures": failures}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=20, help="initial states per game")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--games", default=",".join(GAMES), help="comma-separated game names")
    args = parser.parse_args()
    torch.set_num_threads(1)
    solve_equilibrium(make_game("intersection"), [18.0, 20.0, 17.0, 22.0])  # imports and caches out of the timing
    seconds = {}
    for name in args.games.split(","):
        result = benchmark(name, args.count, args.seed)
        seconds[name] = result["cpu"]
        print(f"{name}: {result['cpu']:.3f} CPU s/state ({result['seconds']:.3f} wall), success {100 * result['success']:.1f}% "
              f"of {args.count}, mean guesses tried {result['guesses']:.2f}, colliding equilibria "
              f"{result['collisions']}", flush=True)
        for reason in result["failures"]:
            print(f"  failed: {reason}")
    print(" ".join(f"{name}_s_per_state={seconds.get(name, float('nan')):.4f}" for name in GAMES))


if __name__ == "__main__":
    main()
