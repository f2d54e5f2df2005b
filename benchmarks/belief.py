"""Benchmark of one belief update plus both players' decisions (intersection, four 3x64 tanh value networks).

    python benchmarks/belief.py [--seed 0] [--steps 2000] [--pretrained hl]

One step = every type pair's costates at (tau, x) (batch-1 fast path), both players' decisions on their true type
and the other's most likely type, the Boltzmann likelihoods of both actions under the four pairs (16 grid actions
each), the Bayes update and the smoothing. Single thread. Also times a batched step over 600 states. Networks are
randomly initialised (same architecture as the shipped ones) unless ``--pretrained METHOD`` loads the shipped
checkpoints. Last line: ``belief_update_and_decisions_ms=<float>`` (median over steps; on a shared machine the
figure is an upper bound).
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import torch

from controllers import ValueNetwork, ValuePolicy
from controllers.belief import TYPE_PAIRS, BeliefAgents, BeliefSettings
from hjgames_env.games import make_game, sample_states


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
    agents = BeliefAgents(value_functions(args.pretrained, args.seed), BeliefSettings(empathetic=True))
    rng = np.random.default_rng(args.seed)
    game = make_game("intersection")
    states = sample_states(game, "gt", args.steps, rng)
    taus = rng.uniform(0.0, game.horizon, args.steps)
    agents.reset(("a", "na"), prior=(0.8, 0.8))
    times = []
    for tau, state in zip(taus, states):
        start = time.perf_counter()
        agents(tau, state[None])
        times.append(time.perf_counter() - start)
    single_ms = 1e3 * statistics.median(times[len(times) // 10:])

    batch_states = sample_states(game, "gt", args.batch, rng)
    agents.reset(("a", "na"), prior=(0.8, 0.8), count=args.batch)
    batched = []
    for tau in np.linspace(game.horizon, 0.05, 20):
        start = time.perf_counter()
        agents(tau, batch_states)
        batched.append(time.perf_counter() - start)
    print(f"batch 1: median {single_ms:.3f} ms per belief update + both decisions ({args.steps} steps, "
          f"mean {1e3 * statistics.mean(times):.3f} ms)")
    print(f"batch {args.batch}: median {1e3 * statistics.median(batched):.2f} ms per step "
          f"({1e6 * statistics.median(batched) / args.batch:.2f} us per state)")
    print(f"belief_update_and_decisions_ms={single_ms:.4f}")


if __name__ == "__main__":
    main()
