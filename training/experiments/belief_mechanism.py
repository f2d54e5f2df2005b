"""Why wrong priors collide at the intersection: who passes first in each game, and where the belief runs collide.

    python -m training.experiments.belief_mechanism passing TEST_SET [TEST_SET ...]
    python -m training.experiments.belief_mechanism beliefs TEST_SET --true na,na --prior a [--method hl]
        [--non-empathetic] [--rule map|expected|cautious] [--recover N]
    python -m training.experiments.belief_mechanism solve --types a,na --count 100 --seed 21 --penalty-boxes shared

``passing``: for each BVP test set, the share of equilibria in which player 2 leaves the aggressive box first, and
the share in which the order of passage reverses the constant-speed arrival order (one player overtakes the other's
turn); in a mixed pair also how often the non-aggressive player, where it passes first at constant speeds, passes
first in the equilibrium (what the ``order`` rule relies on). ``beliefs``: rolls the belief agents (shipped
checkpoints, the paper's settings: dt 0.05 s, priors 0.8 / 0.2; the
decision rule of ``--rule`` with its default settings)
from the test states and prints, for the colliding and the other counted states, the arrival gap at x0 and the step
at which both players first act on the true type pair; ``--recover N`` then takes, for up to N colliding runs, the
state at that step and reports whether any controls still avoid the collision from it (and from which step on none
do), whether the true game's lowest-cost equilibrium from it is collision-free (BVP over the remaining horizon), and
whether the true pair's policy alone avoids it. ``solve``: the passing order of fresh BVP equilibria from
``count`` seeded X_GT states, for either penalty form of the game (``--penalty-boxes paper`` or ``shared``, the
authors' single term).
"""

from __future__ import annotations

import argparse

import numpy as np

from controllers.belief_rules import RULES
from hjgames_env.games import game_from_parameters
from training.experiments.near_ties import arrival_gap, arrival_times, exit_order
from training.groundtruth.dataset import Dataset

GAP = 0.05  # s: the near-tie band of training.experiments.near_ties


def passing_order(game, x: np.ndarray) -> tuple[float, float]:
    """(share of trajectories ``x (B, K, 4)`` where player 2 leaves the box first, share reversing the arrival order)."""
    second_first = exit_order(game, x)
    times = arrival_times(game, x[:, 0])
    arrives_second_first = (times[:, 1] < times[:, 0]).astype(int)
    return float(second_first.mean()), float((second_first != arrives_second_first).mean())


def convention_agreement(game, times: np.ndarray, x: np.ndarray) -> tuple[int, float] | None:
    """In a mixed pair: among trajectories ``x (B, K, 4)`` at ``times (K,)`` whose non-aggressive player passes first
    if both hold their speed (``belief_rules.right_of_way`` at x(0)), (how many, the share in which it passes first:
    the game's interaction class); None if the pair is not mixed. The ``order`` rule relies on that share."""
    from controllers.belief_rules import right_of_way

    if game.types[0] == game.types[1]:
        return None
    gentle = game.types.index("na")
    leads = right_of_way(game, x[:, 0])[:, gentle]
    passes = game.interaction_class(times, x[leads]) == gentle
    return int(leads.sum()), float(passes.mean()) if leads.any() else float("nan")


def recoverable(game, result, switch, collided, method, true_types, count) -> None:
    """For ``count`` colliding belief runs: is the state where both first act on the true pair still solvable?

    Solves the true game's BVP from that state over the remaining horizon and rolls the true pair's value policy
    (complete information, same dt) from it: a collision-free equilibrium the policy misses is the policy's fault.
    """
    import dataclasses

    from controllers import ValuePolicy, pretrained
    from hjgames_env.simulator import rollout
    from training.groundtruth.bvp import solve_equilibrium

    before = collided & (switch > 0) & (result.collision_step < switch)  # crashed before both acted on the truth
    rows = np.flatnonzero(collided & (switch > 0) & ~before)[:count]
    print(f"  {before.sum()} colliding runs collided before both players acted on the true pair (left out below)")
    policy = ValuePolicy.load(pretrained.path("intersection", true_types, method))
    dt = float(result.times[1] - result.times[0])

    def from_step(k: int):
        """The game over the horizon left after step k."""
        return dataclasses.replace(game, horizon=game.horizon - k * dt)

    free = policy_free = failed = feasible = 0
    lost_steps = []
    for row in rows:
        step = int(switch[row])
        state = result.states[row, step]
        short = from_step(step)
        equilibrium = solve_equilibrium(short, state)
        closed = rollout(short, policy.controls, state[None], dt=dt, samples=50)
        status = "failed" if not equilibrium.converged else "colliding" if equilibrium.collision else "collision-free"
        free, failed = free + (status == "collision-free"), failed + (status == "failed")
        policy_free += bool(not closed.collision[0])
        # once no controls avoid the collision, none do later: avoidable at the switch iff never lost up to it
        lost = next((k for k in range(step + 1) if not physically_avoidable(from_step(k), result.states[row, k], dt)),
                    -1)
        avoidable = lost < 0
        feasible += avoidable
        lost_steps.append(lost)
        print(f"    state {row}: step {step}, x {np.round(state, 2).tolist()}, equilibrium {status}, "
              f"{'avoidable' if avoidable else f'unavoidable by any controls from step {lost}'}, "
              f"policy from there {'collides' if closed.collision[0] else 'free'}, gap {arrival_gap(game, state[None])[0]:.3f}")
    print(f"  of {len(rows)} colliding runs: from the switch state {feasible} can avoid the collision at all, {free} "
          f"have a collision-free lowest-cost equilibrium ({failed} BVPs failed), the {method} policy alone avoids "
          f"collision from {policy_free}")
    lost_steps = np.array(lost_steps)
    print(f"  first step from which the collision is unavoidable: " + ", ".join(
        f"step {k}: {(lost_steps == k).sum()}" for k in np.unique(lost_steps[lost_steps >= 0])))


def physically_avoidable(game, state: np.ndarray, dt: float) -> bool:
    """Whether any controls avoid the collision from ``state (4,)``: one car at full throttle, the other braking.

    While no car can stop within the horizon (both speeds above |u_min| times it: positions only increase, so each
    car's time in the box is one interval), that pair separates the cars most for a given order of passage, and the
    collision is unavoidable from ``state`` exactly when both orders collide. Slower states raise ValueError (a car
    that reverses could enter and leave the box, which this test does not cover).
    """
    from hjgames_env.simulator import rollout

    low, high = game.control_low, game.control_high
    if state[1::2].min() < -low[0] * game.horizon:  # the speeds v_1, v_2 of x = (d_1, v_1, d_2, v_2)
        raise ValueError(f"a car can stop within the horizon from {state.tolist()}: the two-order test is not exact")
    for first in (0, 1):
        controls = np.empty((1, 2, 1))
        controls[0, first], controls[0, 1 - first] = high[0], low[0]
        result = rollout(game, lambda time_to_go, x: np.repeat(controls, len(x), 0), state[None], dt=dt, samples=50)
        if not result.collision[0]:
            return True
    return False


def beliefs(test_set: str, true_types: tuple[str, str], prior: str, method: str, empathetic: bool,
            recover: int = 0, rule: str = "map") -> None:
    """Roll the belief agents from ``test_set``'s states and print where (arrival gap, switch step) they collide."""
    from controllers import ValuePolicy, pretrained
    from controllers.belief import TYPE_PAIRS, BeliefAgents, BeliefSettings
    from hjgames_env.simulator import rollout

    dataset = Dataset.load(test_set)
    used = dataset.converged.astype(bool)
    x0 = dataset.x[used][:, 0]
    counted = ~dataset.collision[used].astype(bool)
    agents = BeliefAgents({pair: ValuePolicy.load(pretrained.path("intersection", pair, method)) for pair in TYPE_PAIRS},
                          BeliefSettings(empathetic=empathetic, rule=rule))
    confident = 0.8 if prior == "a" else 0.2
    agents.reset(true_types=true_types, prior=(confident, confident), count=len(x0))
    game = agents.game(true_types)
    result = rollout(game, agents, x0, dt=0.05, samples=50)
    true_pair = TYPE_PAIRS.index(true_types)
    on_true = (np.array(agents.pair_history) == true_pair).all(-1)  # (K, B): both act on the true pair
    switch = np.where(on_true.any(0), on_true.argmax(0), -1)
    collided = result.collision & counted
    gap = arrival_gap(game, x0)
    if recover:
        recoverable(game, result, switch, collided, method, true_types, recover)
    print(f"{method} {'empathetic' if empathetic else 'non-empathetic'} {rule}, prior {prior}, true {true_types}: "
          f"{100 * collided[counted].mean():.2f} % of {counted.sum()} counted states collide")
    for name, rows in (("colliding", collided), ("others", counted & ~collided)):
        print(f"  {name}: {rows.sum()} states, {(gap[rows] < GAP).sum()} with an arrival gap < {GAP} s at x0; both on "
              f"the true pair from step (median) {np.median(switch[rows]) if rows.any() else float('nan'):.0f}, "
              f"never: {(switch[rows] < 0).sum()}")


def solve(types: tuple[str, str], count: int, seed: int, penalty_boxes: str) -> None:
    """Print the passing order of fresh BVP equilibria from ``count`` seeded X_GT states of one penalty form."""
    from hjgames_env.games import Intersection, sample_states
    from training.groundtruth.bvp import solve_equilibrium

    game = Intersection(types=types, penalty_boxes=penalty_boxes)
    states = sample_states(game, "gt", count, np.random.default_rng(seed))
    equilibria = [solve_equilibrium(game, x0) for x0 in states]
    first, reversed_share = passing_order(game, np.array([e.trajectory(0.01)["x"] for e in equilibria]))
    costs = np.array([e.value0 for e in equilibria])
    print(f"{types} {penalty_boxes} penalty, {count} X_GT states (seed {seed}): player 2 passes first in "
          f"{100 * first:.1f} %, arrival order reversed in {100 * reversed_share:.1f} %, colliding equilibria "
          f"{sum(e.collision for e in equilibria)}, mean costs {np.round(costs.mean(0), 1).tolist()}")


def main() -> None:
    """The command line of the module docstring."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("mode", choices=("passing", "beliefs", "solve"))
    parser.add_argument("test_sets", nargs="*")
    parser.add_argument("--true", default="na,na")
    parser.add_argument("--prior", default="a", choices=("a", "na"))
    parser.add_argument("--method", default="hl")
    parser.add_argument("--non-empathetic", action="store_true")
    parser.add_argument("--rule", default="map", choices=sorted(RULES))
    parser.add_argument("--recover", type=int, default=0, help="check this many colliding runs' switch states")
    parser.add_argument("--types", default="a,na")
    parser.add_argument("--count", type=int, default=100)
    parser.add_argument("--seed", type=int, default=21)
    parser.add_argument("--penalty-boxes", default="paper", choices=("paper", "shared"))
    args = parser.parse_args()
    if args.mode == "solve":
        solve(tuple(args.types.split(",")), args.count, args.seed, args.penalty_boxes)
    elif args.mode == "passing":
        for path in args.test_sets:
            dataset = Dataset.load(path)
            game = game_from_parameters(dataset.metadata["game"])
            first, reversed_share = passing_order(game, dataset.x[dataset.converged.astype(bool)])
            print(f"{path} {tuple(game.types)}: player 2 passes first in {100 * first:.1f} %, order of passage "
                  f"reverses the constant-speed arrival order in {100 * reversed_share:.1f} %")
            converged = dataset.converged.astype(bool)
            agreement = convention_agreement(game, dataset.t[converged][0], dataset.x[converged])
            if agreement is not None:
                print(f"  where the non-aggressive player passes first at constant speeds ({agreement[0]} "
                      f"equilibria), it passes first in {100 * agreement[1]:.1f} %")
    else:
        for path in args.test_sets:
            beliefs(path, tuple(args.true.split(",")), args.prior, args.method, not args.non_empathetic,
                    args.recover, args.rule)


if __name__ == "__main__":
    main()
