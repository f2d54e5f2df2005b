"""Benchmark of a batched decision of a branch value model against the smooth value network it replaces.

    python benchmarks/branch_policy.py [--states 4096] [--repeats 7] [--checkpoint branch.pt] [--control costate]
                                       [--hidden 128,128,128] [--colliding-heads]

Both players' controls for a batch of states of the intersection's X_GT box at tau = T: the shipped (na,na) HL
network (3x64 tanh, FastValueFunction) and a branch model (one 3x64 joint head per passing order plus the 32x32
feasibility network, with ``--control costate`` also a 3x64 costate head per order; ``--hidden`` other widths;
``--colliding-heads`` two heads per order, as ``hjgames train --colliding-heads true`` makes;
``--checkpoint`` or an untrained one of that size: the cost does not depend on the weights; a checkpoint is timed on
its own type pair, against that pair's shipped HL),
timed in turn on the same thread(s), medians. Last line: ``smooth_states_per_s=... branch_states_per_s=...
branch_vs_smooth=...`` (the branch model's time per decision over the smooth network's; the target is <= 2).
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import torch

from controllers import ValuePolicy
from controllers.branch import BranchValueNetwork
from hjgames_env.games import make_game, sample_states


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--states", type=int, default=4096)
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--checkpoint", default=None, help="a branch checkpoint (default: untrained, same sizes)")
    parser.add_argument("--control", default="gradient", choices=("gradient", "costate"),
                        help="the untrained model's control source (controllers.branch)")
    parser.add_argument("--hidden", default="64,64,64", help="the untrained model's head widths")
    parser.add_argument("--colliding-heads", action="store_true",
                        help="the untrained model has a second head per class for its colliding equilibria")
    args = parser.parse_args()
    game = make_game("intersection", types=("na", "na"))
    if args.checkpoint:  # its own game and type pair, against the shipped HL of that pair
        branch = ValuePolicy.load(args.checkpoint)
        game = branch.game
    smooth = ValuePolicy.pretrained(game, method="hl")
    if not args.checkpoint:
        torch.manual_seed(0)
        hidden = [int(width) for width in args.hidden.split(",")]
        branch = ValuePolicy(BranchValueNetwork(game, hidden, value_scale=100.0, control=args.control,
                                                colliding_heads=args.colliding_heads))
    states = sample_states(game, "gt", args.states, np.random.default_rng(0))
    time_to_go = np.full(args.states, game.horizon)
    policies = {"smooth": smooth, "branch": branch}
    times = {name: [] for name in policies}
    for policy in policies.values():
        policy.controls(time_to_go, states)  # warm-up (and kernel calibration)
    for _ in range(args.repeats):
        for name, policy in policies.items():
            start = time.perf_counter()
            policy.controls(time_to_go, states)
            times[name].append(time.perf_counter() - start)
    median = {name: statistics.median(values) for name, values in times.items()}
    for name, seconds in median.items():
        print(f"{name}: {seconds * 1e3:.2f} ms per batch of {args.states} ({args.states / seconds:,.0f} states/s)")
    print(f"smooth_states_per_s={args.states / median['smooth']:.0f} branch_states_per_s="
          f"{args.states / median['branch']:.0f} branch_vs_smooth={median['branch'] / median['smooth']:.2f}")


if __name__ == "__main__":
    main()
