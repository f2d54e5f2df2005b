"""Data generation throughput: the process pool against Ray, at 1 and 2 local workers, on the same states.

    python benchmarks/data_backends.py                       # 8 intersection X_GT states, seed 0, 1 state a shard
    python benchmarks/data_backends.py --count 16 --game narrow_road --workers 1,2 --repeats 2

Each configuration solves the same states with ``hjgames data``'s :func:`training.groundtruth.data.generate` (default
BVP settings, 0.1 s output grid) into a fresh folder; Ray runs on a local cluster of that many CPUs, started for it
(its start-up is not counted). ``--repeats`` runs every configuration that many times, round by round, and keeps
each one's fastest run: the least disturbed by other jobs on the machine. Every run's arrays are checked equal to
the first's. The last line: ``pool_1=... pool_2=... ray_1=... ray_2=...`` in states per second, then the speed-ups
``pool_speedup=...`` (pool 2 over pool 1) and ``ray_speedup=...`` (Ray 2 over Ray 1) and ``ray_over_pool=...`` (Ray
over the pool at the largest worker count).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from training.runtime import worker_environment

worker_environment.apply()  # one BLAS thread, before numpy loads

import numpy as np  # noqa: E402

from hjgames_env.games import make_game  # noqa: E402
from training.groundtruth.bvp import BVPSettings  # noqa: E402
from training.groundtruth.data import generate, initial_states  # noqa: E402
from training.groundtruth.dataset import Dataset  # noqa: E402

COMPARED = ("x", "value", "costate", "control", "collision", "converged")


def timed(game, states, folder: Path, backend: str, workers: int) -> tuple[float, dict]:
    """Wall seconds of one generation (Ray's cluster start excluded) and its dataset."""
    settings = BVPSettings(time_step=0.1)
    if backend == "ray":
        import ray

        ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
    try:
        start = time.perf_counter()
        generate(game, states, folder, settings, shard_size=1, workers=workers, backend=backend, progress=False)
        seconds = time.perf_counter() - start
    finally:
        if backend == "ray":
            ray.shutdown()
    return seconds, Dataset.load(folder)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--game", default="intersection")
    parser.add_argument("--count", type=int, default=8)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", default="1,2", help="worker counts, e.g. 1,2")
    parser.add_argument("--repeats", type=int, default=1, help="rounds; each configuration's fastest is kept")
    args = parser.parse_args()
    game = make_game(args.game)
    states = initial_states(game, args.count, "gt", args.seed)
    counts = [int(part) for part in args.workers.split(",")]
    rates, reference = {}, None
    with tempfile.TemporaryDirectory() as scratch:
        for round_ in range(args.repeats):
            for backend, name in (("process", "pool"), ("ray", "ray")):
                for workers in counts:
                    folder = Path(scratch) / f"{name}_{workers}_{round_}"
                    seconds, dataset = timed(game, states, folder, backend, workers)
                    reference = reference or dataset
                    for key in COMPARED:
                        np.testing.assert_array_equal(getattr(dataset, key), getattr(reference, key), err_msg=f"{name} {workers}: {key}")
                    key = f"{name}_{workers}"
                    rates[key] = max(rates.get(key, 0.0), args.count / seconds)
                    print(f"round {round_ + 1}: {name} with {workers} worker(s): {seconds:.1f} s for {args.count} "
                          f"states ({args.count / seconds:.3f} states/s), "
                          f"{float(dataset.seconds.sum()) / args.count:.2f} solver s per state", flush=True)
    low, high = min(counts), max(counts)
    figures = {**{key: f"{value:.3f}" for key, value in rates.items()},
               "pool_speedup": f"{rates[f'pool_{high}'] / rates[f'pool_{low}']:.2f}",
               "ray_speedup": f"{rates[f'ray_{high}'] / rates[f'ray_{low}']:.2f}",
               "ray_over_pool": f"{rates[f'ray_{high}'] / rates[f'pool_{high}']:.2f}"}
    print(" ".join(f"{key}={value}" for key, value in figures.items()))


if __name__ == "__main__":
    main()
