"""Why wrong priors collide at the intersection: who passes first in each game, and where the belief runs collide.

    python results/intersection/belief_mechanism.py passing TEST_SET [TEST_SET ...]
    python results/intersection/belief_mechanism.py beliefs TEST_SET --true na,na --prior a [--method hl] [--non-empathetic]
    python results/intersection/belief_mechanism.py solve --types a,na --count 100 --seed 21 --penalty-boxes shared

``passing``: for each BVP test set, the share of equilibria in which player 2 leaves the aggressive box first, and
the share in which the order of passage reverses the constant-speed arrival order (one player overtakes the other's
turn). ``beliefs``: rolls the belief agents (shipped checkpoints, the paper's settings: dt 0.05 s, priors 0.8 / 0.2)
from the test states and prints, for the colliding and the other counted states, the arrival gap at x0 and the step
at which both players first act on the true type pair. ``solve``: the passing order of fresh BVP equilibria from
``count`` seeded X_GT states, for either penalty form of the game (``--penalty-boxes paper`` or ``shared``, the
authors' single term).
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from near_ties import arrival_gap, arrival_times, exit_order  # noqa: E402

from hjgames_env.games import game_from_parameters  # noqa: E402
from training.data import load  # noqa: E402

GAP = 0.05  # s: the near-tie band of near_ties.py


def passing_order(game, x: np.ndarray) -> tuple[float, float]:
    """(share of trajectories ``x (B, K, 4)`` where player 2 leaves the box first, share reversing the arrival order)."""
    second_first = exit_order(game, x)
    times = arrival_times(game, x[:, 0])
    arrives_second_first = (times[:, 1] < times[:, 0]).astype(int)
    return float(second_first.mean()), float((second_first != arrives_second_first).mean())


def beliefs(test_set: str, true_types: tuple[str, str], prior: str, method: str, empathetic: bool) -> None:
    from controllers import ValuePolicy, pretrained
    from controllers.belief import TYPE_PAIRS, BeliefAgents, BeliefSettings
    from hjgames_env.simulator import rollout

    dataset = load(test_set)
    used = dataset["converged"].astype(bool)
    x0 = dataset["x"][used][:, 0]
    counted = ~dataset["collision"][used].astype(bool)
    agents = BeliefAgents({pair: ValuePolicy.load(pretrained.path("intersection", pair, method)) for pair in TYPE_PAIRS},
                          BeliefSettings(empathetic=empathetic))
    confident = 0.8 if prior == "a" else 0.2
    agents.reset(true_types=true_types, prior=(confident, confident), count=len(x0))
    game = agents.game(true_types)
    result = rollout(game, agents, x0, dt=0.05, samples=50)
    true_pair = TYPE_PAIRS.index(true_types)
    on_true = (np.array(agents.pair_history) == true_pair).all(-1)  # (K, B): both act on the true pair
    switch = np.where(on_true.any(0), on_true.argmax(0), -1)
    collided = result.collision & counted
    gap = arrival_gap(game, x0)
    print(f"{method} {'empathetic' if empathetic else 'non-empathetic'}, prior {prior}, true {true_types}: "
          f"{100 * collided[counted].mean():.2f} % of {counted.sum()} counted states collide")
    for name, rows in (("colliding", collided), ("others", counted & ~collided)):
        print(f"  {name}: {rows.sum()} states, {(gap[rows] < GAP).sum()} with an arrival gap < {GAP} s at x0; both on "
              f"the true pair from step (median) {np.median(switch[rows]) if rows.any() else float('nan'):.0f}, "
              f"never: {(switch[rows] < 0).sum()}")


def solve(types: tuple[str, str], count: int, seed: int, penalty_boxes: str) -> None:
    from hjgames_env.games import Intersection, sample_states
    from training.bvp import solve_equilibrium

    game = Intersection(types=types, penalty_boxes=penalty_boxes)
    states = sample_states(game, "gt", count, np.random.default_rng(seed))
    equilibria = [solve_equilibrium(game, x0) for x0 in states]
    first, reversed_share = passing_order(game, np.array([e.trajectory(0.01)["x"] for e in equilibria]))
    costs = np.array([e.value0 for e in equilibria])
    print(f"{types} {penalty_boxes} penalty, {count} X_GT states (seed {seed}): player 2 passes first in "
          f"{100 * first:.1f} %, arrival order reversed in {100 * reversed_share:.1f} %, colliding equilibria "
          f"{sum(e.collision for e in equilibria)}, mean costs {np.round(costs.mean(0), 1).tolist()}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("mode", choices=("passing", "beliefs", "solve"))
    parser.add_argument("test_sets", nargs="*")
    parser.add_argument("--true", default="na,na")
    parser.add_argument("--prior", default="a", choices=("a", "na"))
    parser.add_argument("--method", default="hl")
    parser.add_argument("--non-empathetic", action="store_true")
    parser.add_argument("--types", default="a,na")
    parser.add_argument("--count", type=int, default=100)
    parser.add_argument("--seed", type=int, default=21)
    parser.add_argument("--penalty-boxes", default="paper", choices=("paper", "shared"))
    args = parser.parse_args()
    if args.mode == "solve":
        solve(tuple(args.types.split(",")), args.count, args.seed, args.penalty_boxes)
    elif args.mode == "passing":
        for path in args.test_sets:
            dataset = load(path)
            game = game_from_parameters(dataset["metadata"]["game"])
            first, reversed_share = passing_order(game, dataset["x"][dataset["converged"].astype(bool)])
            print(f"{path} {tuple(game.types)}: player 2 passes first in {100 * first:.1f} %, order of passage "
                  f"reverses the constant-speed arrival order in {100 * reversed_share:.1f} %")
    else:
        for path in args.test_sets:
            beliefs(path, tuple(args.true.split(",")), args.prior, args.method, not args.non_empathetic)


if __name__ == "__main__":
    main()
