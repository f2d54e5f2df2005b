"""The Ray paths on one local two-CPU cluster: BVP datasets equal to the process pool's, resumed shards, a sweep,
RLlib PPO with a shared policy scored by the RL evaluation."""

from __future__ import annotations

import json
import os
import runpy
from pathlib import Path

import numpy as np
import pytest

from dataset_fixtures import FAST, game, states  # noqa: F401  (pytest fixtures)
from training.groundtruth.data import generate, initial_states
from training.groundtruth.dataset import Dataset

ray = pytest.importorskip("ray", reason="Ray is not installed: the Ray tests need the ray extra "
                                        "(pip install 'hjgames[ray]'; the dev extra includes it)")
pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning", "ignore::FutureWarning")


@pytest.fixture(scope="module")
def cluster():
    """One local Ray cluster of two CPUs for the whole module, shut down after it."""
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    ray.shutdown()


@pytest.fixture(scope="module")
def four_states(game):  # noqa: F811 - the fixture above
    return initial_states(game, 4, "gt", seed=5)


def test_ray_dataset_arrays_equal_the_process_pool_arrays_exactly(tmp_path, cluster, game, four_states):  # noqa: F811
    pool = Dataset.load(generate(game, four_states, tmp_path / "pool", FAST, shard_size=1, workers=2,
                                 progress=False))
    on_ray = Dataset.load(generate(game, four_states, tmp_path / "ray", FAST, shard_size=1, backend="ray",
                                   progress=False))
    assert on_ray.converged.any() and on_ray.index.tolist() == [0, 1, 2, 3]
    for key in ("t", "x", "value", "costate", "control", "collision", "converged", "x0", "reason", "guesses_tried"):
        np.testing.assert_array_equal(getattr(on_ray, key), getattr(pool, key), err_msg=key)
    assert cluster.is_initialized()  # a cluster that was running is left running


def test_ray_resumes_only_the_missing_shard(tmp_path, cluster, game, four_states):  # noqa: F811
    generate(game, four_states[:2], tmp_path, FAST, shard_size=1, backend="ray", progress=False)
    kept = tmp_path / "shard_00000.npz"
    before = kept.stat().st_mtime_ns
    (tmp_path / "shard_00001.npz").unlink()
    generate(game, four_states[:2], tmp_path, FAST, shard_size=1, backend="ray", progress=False)
    assert kept.stat().st_mtime_ns == before and Dataset.load(tmp_path).index.tolist() == [0, 1]


def test_a_failed_shard_task_is_named_and_the_other_shards_are_kept(tmp_path, cluster, game, four_states):  # noqa: F811
    import dataclasses

    from hjgames_env.games import game_parameters
    from training.groundtruth.data import _run_ray
    from training.runtime.ray_cluster import RayJobError

    fields = dataclasses.asdict(FAST)
    good, bad = tmp_path / "shard_00000.npz", tmp_path / "missing_folder" / "shard_00001.npz"
    jobs = [(game_parameters(game), fields, four_states[:1], 0, str(good)),
            (game_parameters(game), fields, four_states[1:2], 1, str(bad))]
    with pytest.raises(RayJobError, match=r"1 shard task\(s\) failed on Ray: shard_00001.npz .*rerun the same"):
        _run_ray(jobs, type("Bar", (), {"update": lambda self, count: None})(), None, None)
    assert good.is_file() and not bad.exists()


def test_ray_workers_get_one_blas_thread(cluster):
    from training.runtime.ray_cluster import single_threaded_runtime
    from training.runtime.worker_environment import SINGLE_THREAD

    @cluster.remote(runtime_env=single_threaded_runtime())
    def environment():
        return {name: os.environ.get(name) for name in SINGLE_THREAD}

    assert cluster.get(environment.remote()) == SINGLE_THREAD


def test_data_command_joins_a_running_cluster_by_address(tmp_path, cluster):
    import subprocess
    import sys

    address = cluster.get_runtime_context().gcs_address
    out = tmp_path / "data"
    # another process, as a user's command would be: it joins the module's cluster instead of starting one
    finished = subprocess.run([sys.executable, "-m", "training", "data", "--game", "intersection", "--n", "1", "--seed",
                               "3", "--time-step", "0.5", "--backend", "ray", "--address", address, "--out", str(out),
                               "--quiet"], capture_output=True, text=True, timeout=300)
    assert finished.returncode == 0, finished.stderr[-2000:]
    assert Dataset.load(out).metadata["count"] == 1
    assert f"Connecting to existing Ray cluster at address: {address}" in finished.stderr


def test_address_without_the_ray_backend_is_refused(tmp_path):
    from training.cli import main

    with pytest.raises(ValueError, match="--backend ray"):
        main(["data", "--n", "1", "--address", "auto", "--out", str(tmp_path)])


def test_a_sweep_on_ray_writes_a_row_per_seed(tmp_path, cluster, game, states):  # noqa: F811
    from training.cli import main

    test_set = generate(game, states[:1], tmp_path / "test", FAST, workers=1, progress=False)
    results = tmp_path / "results"
    assert main(["sweep", "--label", "sl", "--seeds", "0,1", "--out", str(tmp_path / "runs"), "--results",
                 str(results), "--test", f"gt={test_set}", "--backend", "ray", "--", "--game", "intersection",
                 "--method", "sl", "--data", str(test_set), "--iterations", "3", "--batch-size", "4"]) == 0
    rows = [json.loads(path.read_text()) for path in sorted((results / "rows").glob("*.json"))]
    assert [row["seed"] for row in rows] == [0, 1] and all(row["tests"]["gt"]["n_test_states"] == 1 for row in rows)


def test_rllib_shared_ppo_trains_and_the_rl_evaluation_scores_it(tmp_path, cluster):
    pytest.importorskip("ray.rllib", reason="RLlib is not installed: pip install 'ray[rllib]' (the ray extra)")
    from training.experiments import rllib_ppo
    from training.experiments.baselines import BaselineSettings

    settings = BaselineSettings(game="intersection", seed=0, hidden=(16, 16))
    predictor, record = rllib_ppo.train(rllib_ppo.local_config(settings, batch=300), 1, tmp_path)
    assert record["iterations"] == 1 and record["env_steps"] >= 300 and (tmp_path / "run.json").is_file()
    observations = np.random.default_rng(0).uniform(-1, 1, size=(6, 5)).astype(np.float32)
    actions, _ = predictor.predict(observations)
    assert actions.shape == (6, 1) and np.all(np.abs(actions) <= 1)
    np.testing.assert_array_equal(rllib_ppo.load(tmp_path).predict(observations)[0], actions)
    example = runpy.run_path(str(Path(__file__).resolve().parents[1] / "examples" / "rllib_parallel.py"),
                             run_name="example")
    matches = example["score"](predictor, settings, states=4)
    assert matches["rllib-ppo vs rllib-ppo"]["n_states"] == 4 and matches["idle vs idle"]["n_states"] == 4
    assert np.all(np.asarray(matches["rllib-ppo vs rllib-ppo"]["realised_cost_mean"]) > 0)  # one per player
