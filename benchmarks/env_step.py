"""Env stepping speed: parallel-API steps/s per env (random actions, no rendering), batched agent-steps/s, and
the same loop on mpe2's ``simple_spread_v4`` (N = 2, continuous actions, parallel API) as the anchor.

    python benchmarks/env_step.py [--seconds 2] [--batch 1024] [--repeats 3]

One parallel step advances both players; one batched agent-step is one player of one state advanced once,
so a lock-step of B joint states counts 2 B agent-steps (an mpe2 parallel step counts 2). Each figure is
wall-clock, the median of ``repeats`` runs of ``seconds``; the intersection and the anchor are run in turn, so
a load burst on a shared CPU slows both; the figure per second of this process's CPU time is printed beside it.
The last line is machine-readable (wall-clock): ``intersection_parallel_steps_per_s=...
intersection_batched_agent_steps_per_s=... mpe2_parallel_steps_per_s=... intersection_parallel_vs_mpe2=...
batched_vs_mpe2=...`` (the last three ``nan``, with a line saying why, where mpe2 is not installed: it is in the
``bench`` extra).
"""

from __future__ import annotations

import argparse
import importlib
import statistics
import time

import numpy as np

from hjgames_env.games import sample_states
from hjgames_env.simulator import BatchedSimulator

MODULES = ["intersection_v0", "narrow_road_v0", "lane_change_v0", "two_drones_v0"]


def _rates(count: float, wall: float, cpu: float) -> tuple[float, float]:
    return count / wall, count / max(cpu, 1e-9)


def parallel_steps_per_second(env, seconds: float, seed: int = 0) -> tuple[float, float]:
    """Steps/s of a PettingZoo parallel ``env.step`` with pre-drawn uniform random actions, resetting at episode
    ends."""
    for index, agent in enumerate(env.possible_agents):
        env.action_space(agent).seed(seed + index)
    actions = [{agent: env.action_space(agent).sample() for agent in env.possible_agents} for _ in range(1000)]
    env.reset(seed=seed)
    steps, start, cpu_start = 0, time.perf_counter(), time.process_time()
    while True:
        for action in actions:
            env.step(action)
            if not env.agents:
                env.reset()
        steps += len(actions)
        elapsed = time.perf_counter() - start
        if elapsed >= seconds:
            return _rates(steps, elapsed, time.process_time() - cpu_start)


def batched_agent_steps_per_second(module_name: str, batch: int, seconds: float,
                                   seed: int = 0) -> tuple[float, float]:
    """Agent-steps/s of :class:`BatchedSimulator` stepping ``batch`` states with random controls."""
    game = importlib.import_module(f"hjgames_env.{module_name}").parallel_env().game
    rng = np.random.default_rng(seed)
    simulator = BatchedSimulator(game)
    states = sample_states(game, "gt", batch, rng)
    low, high = np.asarray(game.control_low), np.asarray(game.control_high)
    controls = [low + (high - low) * rng.random((batch, 2, len(low))) for _ in range(16)]
    simulator.reset(states)
    steps, start, cpu_start = 0, time.perf_counter(), time.process_time()
    while True:
        for control in controls:
            simulator.step(control)
            if simulator.done:
                simulator.reset(states)
        steps += len(controls)
        elapsed = time.perf_counter() - start
        if elapsed >= seconds:
            return _rates(2 * batch * steps, elapsed, time.process_time() - cpu_start)


def hjgames_env(module_name: str):
    """The module's ``parallel_env()``."""
    return importlib.import_module(f"hjgames_env.{module_name}").parallel_env()


def anchor_env():
    """mpe2's ``simple_spread_v4`` with two agents and continuous actions, or None where mpe2 is missing."""
    try:
        from mpe2 import simple_spread_v4
    except ImportError:
        return None
    return simple_spread_v4.parallel_env(N=2, continuous_actions=True)


def median_rates(runs: list[tuple[float, float]]) -> tuple[float, float]:
    """Median wall and CPU rates of several runs."""
    return statistics.median(run[0] for run in runs), statistics.median(run[1] for run in runs)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=2.0, help="measuring time per run")
    parser.add_argument("--batch", type=int, default=1024, help="batched simulator batch size B")
    parser.add_argument("--repeats", type=int, default=3, help="runs per figure (median)")
    args = parser.parse_args()
    anchor = anchor_env()
    parallel_runs: dict[str, list] = {name: [] for name in MODULES}
    anchor_runs: list[tuple[float, float]] = []
    for _ in range(args.repeats):  # every env and the anchor in turn
        for name in MODULES:
            parallel_runs[name].append(parallel_steps_per_second(hjgames_env(name), args.seconds))
        if anchor is not None:
            anchor_runs.append(parallel_steps_per_second(anchor, args.seconds))
    figures = {name: (median_rates(parallel_runs[name]),
                      median_rates([batched_agent_steps_per_second(name, args.batch, args.seconds)
                                    for _ in range(args.repeats)])) for name in MODULES}
    for name, (parallel, batched) in figures.items():
        print(f"{name:16s} parallel_steps_per_s={parallel[0]:9.0f} (per CPU s {parallel[1]:9.0f})  "
              f"batched_agent_steps_per_s(B={args.batch})={batched[0]:11.0f} (per CPU s {batched[1]:11.0f})")
    nan = float("nan")
    reference = median_rates(anchor_runs)[0] if anchor is not None else nan
    if anchor is None:
        print("mpe2 is not installed (pip install 'hjgames[bench]'): no anchor, ratios are nan")
    else:
        print(f"{'mpe2 simple_spread_v4 (N=2, continuous)':16s} parallel_steps_per_s={reference:9.0f} "
              f"(per CPU s {median_rates(anchor_runs)[1]:9.0f})")
    (parallel, _), (batched, _) = figures["intersection_v0"]
    print(f"intersection_parallel_steps_per_s={parallel:.1f} intersection_batched_agent_steps_per_s={batched:.1f} "
          f"mpe2_parallel_steps_per_s={reference:.1f} intersection_parallel_vs_mpe2={parallel / reference:.3f} "
          f"batched_vs_mpe2={batched / (2 * reference):.3f}")


if __name__ == "__main__":
    main()
