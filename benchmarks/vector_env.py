"""Vector env speed for RL libraries: the batched simulator as a Gymnasium vector env and as SB3 PPO's rollout env,
beside the SuperSuit recipe and mpe2's ``simple_spread_v4`` (N = 2, continuous) through that recipe as anchors.

    python benchmarks/vector_env.py [--game intersection] [--games 1024] [--copies 8] [--repeats 3] [--threads 1]

An agent-step is one slot advanced once: a lock-step of B games counts 2 B. (a) ``GameVectorEnv(normalize=True)``
with pre-drawn uniform actions in [-1, 1] for ``seconds``. (b) SB3 PPO (``MlpPolicy``, device cpu) filling one
rollout buffer with ``collect_rollouts`` (``n_steps`` default: the horizon's steps, so one buffer spans one
episode of every slot and its autoreset); only the collection is timed. The anchors are collected the same way:
the SuperSuit recipe (:func:`hjgames_env.sb3.sb3_vec_env`, ``copies`` copies of the learner-unit parallel env)
and mpe2 (:func:`env_step.anchor_env`) through the same recipe. The collections take turns in each of
``repeats`` rounds (medians), so a load burst on a shared CPU slows all of them; the figure per second of this
process's CPU time is printed beside each. torch runs on ``threads`` threads.
The last line is machine-readable (wall-clock): ``vector_env_agent_steps_per_s=... ppo_collect_agent_steps_per_s=...
supersuit_collect_agent_steps_per_s=... mpe2_collect_agent_steps_per_s=... collect_vs_supersuit=...
collect_vs_mpe2=...`` (the mpe2 figures ``nan``, with a line saying why, where mpe2 is not installed).
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from env_step import anchor_env  # noqa: E402

from hjgames_env.env import GameEnv  # noqa: E402
from hjgames_env.sb3 import sb3_vec_env  # noqa: E402
from hjgames_env.sb3_vector import simulator_vec_env  # noqa: E402
from hjgames_env.vector import GameVectorEnv  # noqa: E402


def cpu_name() -> str:
    """The CPU's model name (``/proc/cpuinfo``, else ``platform.processor()``) and the logical CPU count."""
    name = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                name = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{name}, {os.cpu_count()} logical CPUs"


def vector_env_rate(game: str, games: int, seconds: float, seed: int = 0) -> tuple[float, float]:
    """(wall, CPU) agent-steps/s of :class:`GameVectorEnv` in learner units with uniform random actions."""
    env = GameVectorEnv(game, games, normalize=True)
    rng = np.random.default_rng(seed)
    actions = [rng.uniform(-1.0, 1.0, env.action_space.shape).astype(np.float32) for _ in range(16)]
    env.reset(seed=seed)
    steps, start, cpu_start = 0, time.perf_counter(), time.process_time()
    while True:
        for action in actions:
            env.step(action)
        steps += len(actions)
        elapsed = time.perf_counter() - start
        if elapsed >= seconds:
            return env.num_envs * steps / elapsed, env.num_envs * steps / max(time.process_time() - cpu_start, 1e-9)


class Collector:
    """SB3 PPO on ``venv`` ready to fill its rollout buffer of ``n_steps`` per slot, as ``learn`` would."""

    def __init__(self, venv, n_steps: int, seed: int = 0) -> None:
        from stable_baselines3 import PPO

        self.model = PPO("MlpPolicy", venv, n_steps=n_steps, batch_size=n_steps * venv.num_envs, device="cpu",
                         seed=seed)
        _, self.callback = self.model._setup_learn(10**12, callback=None)
        self.callback.on_training_start(locals(), globals())
        self.agent_steps = n_steps * venv.num_envs

    def rate(self) -> tuple[float, float]:
        """(wall, CPU) agent-steps/s of one ``collect_rollouts`` filling the buffer."""
        model = self.model
        start, cpu_start = time.perf_counter(), time.process_time()
        model.collect_rollouts(model.env, self.callback, model.rollout_buffer, n_rollout_steps=model.n_steps)
        wall, cpu = time.perf_counter() - start, time.process_time() - cpu_start
        return self.agent_steps / wall, self.agent_steps / max(cpu, 1e-9)


def median_rates(runs: list[tuple[float, float]]) -> tuple[float, float]:
    """Median wall and CPU rates of several runs."""
    return statistics.median(run[0] for run in runs), statistics.median(run[1] for run in runs)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--game", default="intersection", help="a name of hjgames_env.games.GAMES")
    parser.add_argument("--games", type=int, default=1024, help="simulator batch B (2 B slots)")
    parser.add_argument("--copies", type=int, default=8, help="parallel env copies of the SuperSuit anchors")
    parser.add_argument("--n-steps", type=int, default=None, help="PPO n_steps per slot (default: the horizon's)")
    parser.add_argument("--seconds", type=float, default=2.0, help="measuring time of each raw vector env run")
    parser.add_argument("--repeats", type=int, default=3, help="rounds per figure (median)")
    parser.add_argument("--threads", type=int, default=1, help="torch threads")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    parallel_env = GameEnv(args.game, normalize=True)
    n_steps = parallel_env.horizon_steps if args.n_steps is None else args.n_steps
    collectors = {"simulator": Collector(simulator_vec_env(args.game, args.games), n_steps),
                  "supersuit": Collector(sb3_vec_env(parallel_env, args.copies), n_steps)}
    anchor = anchor_env()
    if anchor is not None:
        collectors["mpe2"] = Collector(sb3_vec_env(anchor, args.copies), n_steps)
    runs: dict[str, list] = {name: [] for name in collectors}
    raw_runs = []
    for name, collector in collectors.items():  # warm-up: the first collection also starts the episodes
        collector.rate()
    for _ in range(args.repeats):
        raw_runs.append(vector_env_rate(args.game, args.games, args.seconds))
        for name, collector in collectors.items():
            runs[name].append(collector.rate())
    print(f"cpu: {cpu_name()}; torch threads {torch.get_num_threads()}; load average "
          f"{', '.join(f'{load:.1f}' for load in os.getloadavg())}")
    raw = median_rates(raw_runs)
    print(f"{args.game} GameVectorEnv(B={args.games}, normalize=True) random actions: agent_steps_per_s={raw[0]:.0f} "
          f"(per CPU s {raw[1]:.0f})")
    labels = {"simulator": f"{args.game} simulator_vec_env(B={args.games}, {2 * args.games} slots)",
              "supersuit": f"{args.game} sb3_vec_env({args.copies} copies, {2 * args.copies} slots)",
              "mpe2": f"mpe2 simple_spread_v4 (N=2, continuous) sb3_vec_env({args.copies} copies)"}
    figures = {name: median_rates(runs[name]) for name in collectors}
    for name, (wall, cpu) in figures.items():
        print(f"{labels[name]} PPO collect_rollouts (n_steps={n_steps}): agent_steps_per_s={wall:.0f} "
              f"(per CPU s {cpu:.0f})")
    nan = float("nan")
    if anchor is None:
        print("mpe2 is not installed (pip install 'hjgames[bench]'): no mpe2 anchor, its figures are nan")
    collect, supersuit = figures["simulator"][0], figures["supersuit"][0]
    mpe2 = figures["mpe2"][0] if anchor is not None else nan
    print(f"vector_env_agent_steps_per_s={raw[0]:.1f} ppo_collect_agent_steps_per_s={collect:.1f} "
          f"supersuit_collect_agent_steps_per_s={supersuit:.1f} mpe2_collect_agent_steps_per_s={mpe2:.1f} "
          f"collect_vs_supersuit={collect / supersuit:.3f} collect_vs_mpe2={collect / mpe2:.3f}")


if __name__ == "__main__":
    main()
