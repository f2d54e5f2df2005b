"""Dataset generation: shapes, resume after interruption, failures stored, clear errors, CLI smoke run."""

from __future__ import annotations

import importlib.util
import os

import numpy as np
import pytest

from hjgames_env.games import make_game
from training.groundtruth.bvp import BVPSettings
from training.groundtruth.data import DatasetError, generate, initial_states
from training.groundtruth.dataset import Dataset

from dataset_fixtures import FAST, game, states  # noqa: F401  (pytest fixtures)


@pytest.fixture(scope="module")
def dataset_directory(tmp_path_factory, game, states):
    directory = tmp_path_factory.mktemp("dataset")
    generate(game, states, directory, FAST, shard_size=1, workers=1, progress=False, metadata={"seed": 3})
    return directory


def test_initial_states_are_seeded_and_in_domain(game):
    first, second = initial_states(game, 20, "gt", 5), initial_states(game, 20, "gt", 5)
    assert np.array_equal(first, second) and game.domains["gt"].contains(first).all()
    assert not np.array_equal(first, initial_states(game, 20, "gt", 6))
    assert game.domains["xp"].contains(initial_states(game, 20, "xp", 5, "lhs")).all()


def test_load_returns_common_shapes(dataset_directory, states):
    data = Dataset.load(dataset_directory)
    count, steps = 2, 7  # T = 3 s on a 0.5 s grid
    assert data.t.shape == (count, steps) and np.allclose(data.t[0], np.linspace(0, 3, steps))
    assert data.x.shape == (count, steps, 4) and data.value.shape == (count, steps, 2)
    assert data.costate.shape == (count, steps, 2, 4) and data.control.shape == (count, steps, 2, 1)
    assert data.collision.shape == (count,) and data.converged.all()
    assert np.array_equal(data.x0, states) and np.allclose(data.x[:, 0], states)
    metadata = data.metadata
    assert metadata["game"]["types"] == ["a", "a"] and metadata["seed"] == 3
    assert metadata["settings"]["guess_levels"] == [2] and "scipy" in metadata["versions"]
    assert metadata["settings"]["class_tries"] == 8 and metadata["settings"]["initial_nodes"] == 32  # resolved


def test_resume_keeps_finished_shards(dataset_directory, game, states):
    shards = sorted(dataset_directory.glob("shard_*.npz"))
    assert len(shards) == 2
    before = {path.name: path.stat().st_mtime_ns for path in shards}
    shards[1].unlink()  # an interrupted run: shard 1 never got written, a temporary file was left behind
    (dataset_directory / ".shard_00001.npz.999.tmp").write_bytes(b"partial")
    with pytest.raises(FileNotFoundError, match="incomplete"):
        Dataset.load(dataset_directory)
    generate(game, states, dataset_directory, FAST, shard_size=1, workers=1, progress=False, metadata={"seed": 3})
    after = {path.name: path.stat().st_mtime_ns for path in dataset_directory.glob("shard_*.npz")}
    assert after.keys() == before.keys()
    assert after["shard_00000.npz"] == before["shard_00000.npz"]
    assert Dataset.load(dataset_directory).converged.all()


def test_different_dataset_in_same_directory_is_refused(dataset_directory, game, states):
    with pytest.raises(ValueError, match="different"):
        generate(game, states + 0.1, dataset_directory, FAST, shard_size=1, workers=1, progress=False)


def test_failures_are_stored_not_dropped(tmp_path, game, states):
    failing = BVPSettings(guess_levels=(2,), time_step=0.5, max_nodes=32)
    generate(game, states[:1], tmp_path, failing, shard_size=1, workers=1, progress=False)
    data = Dataset.load(tmp_path)
    assert data.x0.shape == (1, 4) and not data.converged[0]
    assert "no guess converged" in data.reason[0] and np.isnan(data.value).all()


@pytest.mark.slow  # spawn + import + one solve: minutes on a loaded 2-core machine
def test_process_pool_writes_every_shard(tmp_path, game, states):
    generate(game, states[:1], tmp_path, FAST, shard_size=1, workers=2, progress=False)
    assert Dataset.load(tmp_path).converged.all()
    assert not list(tmp_path.glob(".*.tmp"))


@pytest.mark.skipif(importlib.util.find_spec("ray") is not None, reason="ray installed")
def test_ray_backend_without_ray_says_how_to_install(tmp_path, game, states):
    with pytest.raises(RuntimeError, match="pip install"):
        generate(game, states[:1], tmp_path, FAST, backend="ray", progress=False)


@pytest.mark.slow
def test_cli_explicit_states(tmp_path, game, states):
    from training.cli import main

    path = tmp_path / "states.npy"
    np.save(path, states[:1])
    out = tmp_path / "out"
    code = main(["data", "--game", "intersection", "--types", "a,a", "--states", str(path), "--out", str(out),
                 "--workers", "1", "--time-step", "0.5", "--quiet"])
    assert code == 0 and Dataset.load(out).x.shape == (1, 7, 4)
    assert os.path.exists(out / "manifest.json")


@pytest.mark.slow
def test_cli_guess_checkpoint_is_hashed_into_the_manifest_and_another_file_is_refused(tmp_path):
    """`--guess-checkpoint`: the closed loop of a value policy is one more guess (the kept totals never rise), its
    sha256 is part of the settings, and a resume with another file at the same path is refused."""
    import json
    import shutil

    from training.cli import main

    pretrained = "controllers/pretrained/intersection_a_a_{}.pt"
    checkpoint = tmp_path / "guess.pt"
    shutil.copy(pretrained.format("hl"), checkpoint)
    base = ["data", "--game", "intersection", "--types", "a,a", "--n", "2", "--seed", "4", "--workers", "1",
            "--time-step", "0.5", "--quiet"]
    assert main(base + ["--out", str(tmp_path / "plain")]) == 0
    assert main(base + ["--out", str(tmp_path / "guessed"), "--guess-checkpoint", str(checkpoint)]) == 0
    plain, guessed = Dataset.load(tmp_path / "plain"), Dataset.load(tmp_path / "guessed")
    assert np.all(guessed.value[:, 0].sum(-1) <= plain.value[:, 0].sum(-1) * (1 + 1e-6))
    settings = json.loads((tmp_path / "guessed" / "manifest.json").read_text())["metadata"]["settings"]
    assert settings["guess_checkpoint"] == str(checkpoint) and len(settings["guess_checkpoint_sha256"]) == 64
    shutil.copy(pretrained.format("sl"), checkpoint)
    with pytest.raises(DatasetError, match="holds a different dataset"):
        main(base + ["--out", str(tmp_path / "guessed"), "--guess-checkpoint", str(checkpoint)])


def test_workers_start_with_one_blas_thread_and_the_parent_environment_is_restored(monkeypatch):
    """Spawned workers see OPENBLAS_NUM_THREADS=1; a user's own setting wins; the parent is left as it was."""
    import os
    from concurrent.futures import ProcessPoolExecutor
    from multiprocessing import get_context

    from training.runtime.worker_environment import single_threaded_children

    monkeypatch.delenv("OPENBLAS_NUM_THREADS", raising=False)
    monkeypatch.setenv("MKL_NUM_THREADS", "3")
    with single_threaded_children(), ProcessPoolExecutor(1, mp_context=get_context("spawn")) as pool:
        seen = [pool.submit(os.getenv, name).result() for name in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")]
    assert seen == ["1", "3"]
    assert "OPENBLAS_NUM_THREADS" not in os.environ and os.environ["MKL_NUM_THREADS"] == "3"


def test_datasets_concatenate_in_order_and_refuse_another_game(tmp_path, game, states):
    first, second = tmp_path / "first", tmp_path / "second"
    generate(game, states[:1], first, FAST, workers=1, progress=False)
    generate(game, states[1:], second, FAST, workers=1, progress=False)
    combined = Dataset.concatenate([Dataset.load(first), Dataset.load(second)])
    assert np.array_equal(combined.x0, states) and combined.index.tolist() == [0, 1]
    assert combined.x.shape[0] == combined.t.shape[0] == 2
    assert combined.metadata["count"] == 2 and len(combined.metadata["parts"]) == 2
    other = Dataset.load(second)
    other = other.annotated(game={"name": "lane_change"})
    with pytest.raises(ValueError, match="different games"):
        Dataset.concatenate([Dataset.load(first), other])
    older = Dataset.load(second)  # made before a game parameter existed: its default is assumed
    older = older.annotated(game={key: value for key, value in older.metadata["game"].items()
                                  if key != "penalty_boxes"})
    assert Dataset.concatenate([Dataset.load(first), older]).metadata["count"] == 2
    from training.commands.train import check_dataset_game

    check_dataset_game(older, game)
    with pytest.raises(ValueError, match="swap-players"):
        check_dataset_game(older, make_game("intersection", types=("a", "na")))


def test_each_state_records_its_solver_cpu_seconds_and_an_older_shard_without_them_still_loads(tmp_path, game, states):
    import time

    from training.commands.train import data_cpu_seconds

    started = time.process_time()
    generate(game, states, tmp_path / "timed", FAST, shard_size=1, workers=1, progress=False)
    spent = time.process_time() - started
    data = Dataset.load(tmp_path / "timed")
    assert data.cpu_seconds.shape == (2,) and (data.cpu_seconds > 0).all()
    assert data.cpu_seconds.sum() <= spent  # the solves are part of this process's CPU time
    assert data_cpu_seconds(data) == pytest.approx(float(data.cpu_seconds.sum()))
    assert np.array_equal(data.swapped().cpu_seconds, data.cpu_seconds)
    shard = tmp_path / "timed" / "shard_00001.npz"  # as written before CPU seconds were recorded
    with np.load(shard) as stored:
        arrays = {key: stored[key] for key in stored.files if key != "cpu_seconds"}
    np.savez(shard, **arrays)
    older = Dataset.load(tmp_path / "timed")
    assert older.cpu_seconds is None and data_cpu_seconds(older) is None
    assert np.array_equal(older.value, data.value, equal_nan=True)
