"""Env stepping speed: parallel-API steps/s per env (random actions, no rendering), batched agent-steps/s.

    python benchmarks/env_step.py [--seconds 2] [--batch 1024]

One parallel step advances both players; one batched agent-step is one player of one state advanced once,
so a lock-step of B joint states counts 2 B agent-steps. Each figure is wall-clock; the figure per second of
this process's CPU time is printed beside it, since on a shared machine the two differ. The last line is
machine-readable (wall-clock).
"""

from __future__ import annotations

import argparse
import importlib
import time

import numpy as np

from hjgames_env.games import sample_states
from hjgames_env.simulator import BatchedSimulator

MODULES = ["intersection_v0", "narrow_road_v0", "lane_change_v0", "two_drones_v0"]


def _rates(count: float, wall: float, cpu: float) -> tuple[float, float]:
    return count / wall, count / max(cpu, 1e-9)


def parallel_steps_per_second(module_name: str, seconds: float, seed: int = 0) -> tuple[float, float]:
    """Steps/s of ``parallel_env().step`` with pre-drawn uniform random actions, resetting at episode ends."""
    env = importlib.import_module(f"hjgames_env.{module_name}").parallel_env()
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=2.0, help="measuring time per figure")
    parser.add_argument("--batch", type=int, default=1024, help="batched simulator batch size B")
    args = parser.parse_args()
    figures = {}
    for name in MODULES:
        parallel = parallel_steps_per_second(name, args.seconds)
        batched = batched_agent_steps_per_second(name, args.batch, args.seconds)
        figures[name] = (parallel, batched)
        print(f"{name:16s} parallel_steps_per_s={parallel[0]:9.0f} (per CPU s {parallel[1]:9.0f})  "
              f"batched_agent_steps_per_s(B={args.batch})={batched[0]:11.0f} (per CPU s {batched[1]:11.0f})")
    (parallel, _), (batched, _) = figures["intersection_v0"]
    print(f"intersection_parallel_steps_per_s={parallel:.1f} intersection_batched_agent_steps_per_s={batched:.1f}")


if __name__ == "__main__":
    main()
