"""BVP solver benchmark: seconds per initial state on one core, success rate and mean guesses tried, per game.

    python benchmarks/bvp.py                 # 20 X_GT states per game, seed 0
    python benchmarks/bvp.py --count 5 --games intersection
    python benchmarks/bvp.py --games intersection --types a,na --count 30 --seed 11 --against-all

``--against-all`` also solves every state with ``search="all"`` (every guess coarse-solved) and counts the
states where the default screened search kept a costlier equilibrium (total cost above the all-guess one by
more than 0.1 %), with the time ratio. ``--against-four`` counts the states where four guesses (both players'
constant controls at the bounds, every guess solved: a stand-in for the authors' four) miss the default's
lowest cost. ``--types`` sets the intersection's player types (default a,a).

The anchor, run on the same intersection states in the same process: SciPy's stock ``solve_bvp`` (not the
adapted copy of :mod:`training.groundtruth.scipy_adapter`; default tolerance and mesh limit, its own
finite-difference Jacobians) of the same Pontryagin system from the four constant-control guesses at the control
bounds (each player braking or accelerating fully), the cheapest converged one kept, as the authors solve it.

Single process, one torch thread and one BLAS thread (as in ``hjgames data``'s workers). Both wall-clock and
process CPU seconds are printed; the last line reports CPU seconds per state (= seconds per state per core,
robust to other jobs sharing the cores; on a loaded machine even CPU time is inflated by cache contention, so it
is an upper bound) and the anchor's CPU time over the intersection's: ``intersection_s_per_state=...
narrow_road_s_per_state=... lane_change_s_per_state=... two_drones_s_per_state=... intersection_vs_four_guess=...``
(``nan`` for a game not run).
"""

from __future__ import annotations

import argparse
import time
import warnings

from training.runtime import worker_environment

worker_environment.apply()  # one BLAS thread, before numpy loads

import numpy as np  # noqa: E402
import torch  # noqa: E402
from scipy.integrate import solve_bvp  # noqa: E402

from hjgames_env.games import GAMES, Intersection, control_dim, make_game, parameter_names, sample_states  # noqa: E402
from training.groundtruth.bvp import _initial_guess, guess_controls, rollouts, solve_equilibrium  # noqa: E402
from training.groundtruth.bvp_system import PontryaginSystem  # noqa: E402


def benchmark(game, count: int, seed: int, **settings) -> dict:
    """Solve ``count`` seeded X_GT states of ``game``; timing, success, guesses tried and total costs."""
    states = sample_states(game, "gt", count, np.random.default_rng(seed))
    converged, guesses, collisions, failures, totals = 0, [], 0, [], []
    start, cpu = time.perf_counter(), time.process_time()
    for x0 in states:
        equilibrium = solve_equilibrium(game, x0, **settings)
        guesses.append(equilibrium.guesses_tried)
        totals.append(equilibrium.value0.sum() if equilibrium.converged else np.inf)
        if equilibrium.converged:
            converged += 1
            collisions += equilibrium.collision
        else:
            failures.append(equilibrium.reason[:120])
    seconds = (time.perf_counter() - start) / count
    return {"seconds": seconds, "cpu": (time.process_time() - cpu) / count, "success": converged / count,
            "guesses": float(np.mean(guesses)), "collisions": collisions, "failures": failures,
            "totals": np.array(totals)}


def four_guess(game, count: int, seed: int) -> dict:
    """The anchor on the same ``count`` seeded X_GT states: stock ``solve_bvp`` (default settings) from the four
    bound-control guesses, the cheapest converged kept; CPU and wall seconds per state, success, total costs."""
    states = sample_states(game, "gt", count, np.random.default_rng(seed))
    controls = guess_controls(game, (2,) * control_dim(game))  # both players at each control bound
    totals = []
    start, cpu = time.perf_counter(), time.process_time()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        for x0 in states:
            system = PontryaginSystem(game, x0)
            rolled = rollouts(game, system.x0, controls, 16)
            best = np.inf
            for index in range(len(controls)):
                result = solve_bvp(system.fun, system.bc, rolled["times"],
                                   _initial_guess(system, rolled, controls, index))
                if result.status == 0:
                    n = system.n
                    best = min(best, float(result.y[3 * n:, -1].sum() + game.terminal_cost(result.y[:n, -1]).sum()))
            totals.append(best)
    totals = np.array(totals)
    return {"seconds": (time.perf_counter() - start) / count, "cpu": (time.process_time() - cpu) / count,
            "success": float(np.isfinite(totals).mean()), "totals": totals}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=20, help="initial states per game")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--games", default=",".join(GAMES), help="comma-separated game names")
    parser.add_argument("--types", default="a,a", help="intersection player types, e.g. a,na")
    parser.add_argument("--against-all", action="store_true", help="also solve every guess and count misses")
    parser.add_argument("--against-four", action="store_true",
                        help="also solve from the four bound-control guesses only (guess_levels 2, every guess "
                             "solved) and count the states where they miss the default's lowest cost")
    args = parser.parse_args()
    torch.set_num_threads(1)
    solve_equilibrium(make_game("intersection"), [18.0, 20.0, 17.0, 22.0])  # imports and caches out of the timing
    seconds, ratio = {}, float("nan")
    for name in args.games.split(","):
        options = {"types": tuple(args.types.split(","))} if "types" in parameter_names(name) else {}
        game = make_game(name, **options)
        result = benchmark(game, args.count, args.seed)
        seconds[name] = result["cpu"]
        print(f"{name}: {result['cpu']:.3f} CPU s/state ({result['seconds']:.3f} wall), success {100 * result['success']:.1f}% "
              f"of {args.count}, mean guesses tried {result['guesses']:.2f}, colliding equilibria "
              f"{result['collisions']}", flush=True)
        for reason in result["failures"]:
            print(f"  failed: {reason}")
        if isinstance(game, Intersection):  # the anchor: the authors' four guesses, an intersection method
            anchor = four_guess(game, args.count, args.seed)
            ratio = anchor["cpu"] / result["cpu"]
            costlier = int(np.sum(anchor["totals"] > result["totals"] * (1 + 1e-3) + 1e-9))
            print(f"  anchor, stock solve_bvp from four bound guesses: {anchor['cpu']:.3f} CPU s/state "
                  f"({anchor['seconds']:.3f} wall), {100 * anchor['success']:.0f}% converged, costlier than (or "
                  f"missing) the default's equilibrium on {costlier} of {args.count} states; "
                  f"intersection_vs_four_guess={ratio:.2f}", flush=True)
        if args.against_all:
            full = benchmark(game, args.count, args.seed, search="all")
            missed = np.flatnonzero(result["totals"] > full["totals"] * (1 + 1e-3) + 1e-9)
            print(f"  search='all': {full['cpu']:.3f} CPU s/state; screened search costlier on {missed.size} of "
                  f"{args.count} states {missed.tolist()} (screened/all time {result['cpu'] / full['cpu']:.3f})",
                  flush=True)
        if args.against_four:
            four = benchmark(game, args.count, args.seed, search="all", guess_levels=(2,) * control_dim(game))
            costlier = np.flatnonzero(four["totals"] > result["totals"] * (1 + 1e-3) + 1e-9)
            print(f"  four guesses: costlier than the default on {costlier.size} of {args.count} states "
                  f"{costlier.tolist()}, {100 * four['success']:.0f}% converged", flush=True)
    print(" ".join(f"{name}_s_per_state={seconds.get(name, float('nan')):.4f}" for name in GAMES)
          + f" intersection_vs_four_guess={ratio:.3f}")


if __name__ == "__main__":
    main()
