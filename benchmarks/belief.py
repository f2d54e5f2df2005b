"""Benchmark of one belief update plus both players' decisions per decision rule (intersection, four value networks).

    python benchmarks/belief.py [--seed 0] [--steps 2000] [--pretrained hl]

One step = every type pair's costates at (tau, x) (batch-1 fast path), both players' decisions by the rule (map:
the other's most likely type; expected: the belief-weighted costate; cautious: map plus a held-control prediction
under each plausible type; priority: cautious plus the constant-speed passing order; order: map plus that order),
the Boltzmann likelihoods of both actions under the four pairs (16 grid actions each),
the Bayes update and the smoothing. Single thread, true types (na, na) with wrong priors. Also times a batched step
over ``--batch`` states. Networks are randomly initialised (same architecture as the shipped ones) unless
``--pretrained METHOD`` loads the shipped checkpoints. Last line: ``belief_update_and_decisions_ms=<map, median>``,
each rule's median ms and its ratio to map measured in the same run. Batch-1 figures are this thread's CPU time
(so load from other processes does not count); the batched ones are wall-clock.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import torch

from controllers import ValueNetwork, ValuePolicy
from controllers.belief import TYPE_PAIRS, BeliefAgents, BeliefSettings
from controllers.belief_rules import RULES
from controllers.native import cpu_model
from hjgames_env.games import make_game, sample_states
from training.experiments.belief import decision_time


def value_functions(method: str | None, seed: int) -> dict:
    """The four type pairs' value policies: shipped checkpoints of ``method`` or seeded random networks."""
    if method:
        from controllers.pretrained import path

        return {pair: ValuePolicy.load(path("intersection", pair, method)) for pair in TYPE_PAIRS}
    torch.manual_seed(seed)
    return {pair: ValuePolicy(ValueNetwork(make_game("intersection", types=pair), value_scale=100.0).double())
            for pair in TYPE_PAIRS}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--batch", type=int, default=600)
    parser.add_argument("--pretrained", default=None, help="method of the shipped checkpoints (e.g. hl)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    values = value_functions(args.pretrained, args.seed)
    game = make_game("intersection")
    print(f"CPU: {cpu_model()}; one thread; networks: {args.pretrained or 'random'}")
    milliseconds = {}
    for rule in RULES:
        settings = BeliefSettings(empathetic=True, rule=rule)
        milliseconds[rule] = 1e3 * decision_time(values, settings, steps=args.steps, seed=args.seed)
        agents = BeliefAgents(values, settings)
        batch_states = sample_states(game, "gt", args.batch, np.random.default_rng(args.seed + 1))
        agents.reset(("na", "na"), prior=(0.8, 0.8), count=args.batch)
        batched = []
        for tau in np.linspace(game.horizon, 0.05, 20):
            start = time.perf_counter()
            agents(tau, batch_states)
            batched.append(time.perf_counter() - start)
        print(f"{rule}: batch 1 median {milliseconds[rule]:.3f} CPU ms per belief update + both decisions "
              f"({args.steps} steps); batch {args.batch}: median {1e3 * statistics.median(batched):.2f} ms per step "
              f"({1e6 * statistics.median(batched) / args.batch:.2f} us per state)")
    print(f"belief_update_and_decisions_ms={milliseconds['map']:.4f} "
          + " ".join(f"{rule}_ms={ms:.4f} {rule}_vs_map={ms / milliseconds['map']:.3f}"
                     for rule, ms in milliseconds.items() if rule != "map"))


if __name__ == "__main__":
    main()
