"""``hjgames sweep`` on the local process pool: a row per seed, resumed runs, the seed chosen on validation."""

from __future__ import annotations

import json

import pytest

from dataset_fixtures import FAST, game, states  # noqa: F401  (pytest fixtures)
from training.cli import main
from training.experiments.sweep import parse_seeds, parse_variant, plan
from training.groundtruth.data import generate

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")
RECIPE = ["--game", "intersection", "--method", "sl", "--iterations", "3", "--batch-size", "4"]


@pytest.fixture(scope="module")
def test_set(tmp_path_factory, game, states):  # noqa: F811
    return generate(game, states[:1], tmp_path_factory.mktemp("test_set"), FAST, workers=1, progress=False)


def sweep_arguments(tmp_path, test_set, seeds: str) -> list[str]:
    return ["sweep", "--label", "sl", "--seeds", seeds, "--out", str(tmp_path / "runs"), "--results",
            str(tmp_path / "results"), "--test", f"gt={test_set}", "--validation", f"gt={test_set}",
            "--workers", "2", "--", *RECIPE, "--data", str(test_set)]


def rows(tmp_path) -> list[dict]:
    return [json.loads(path.read_text()) for path in sorted((tmp_path / "results" / "rows").glob("*.json"))]


def test_an_interrupted_sweep_resumes_without_redoing_finished_runs(tmp_path, test_set, capsys):
    assert main(sweep_arguments(tmp_path, test_set, "0,1")) == 0
    finished = {seed: (tmp_path / "runs" / "sl" / f"seed{seed}" / "model.pt").stat().st_mtime_ns for seed in (0, 1)}
    # seed 2 interrupted at its first iteration: a saved state, an incomplete checkpoint, no row
    stopped = tmp_path / "runs" / "sl" / "seed2" / "model.pt"
    with pytest.warns(RuntimeWarning, match="budget stopped"):
        main(["train", *RECIPE, "--data", str(test_set), "--seed", "2", "--out", str(stopped), "--minutes", "1e-9",
              "--quiet"])
    capsys.readouterr()
    assert main(sweep_arguments(tmp_path, test_set, "0-2")) == 0
    printed = capsys.readouterr().out
    assert "sl seed 0: kept" in printed and "sl seed 1: kept" in printed and "sl seed 2: resumed" in printed
    assert {seed: (tmp_path / "runs" / "sl" / f"seed{seed}" / "model.pt").stat().st_mtime_ns
            for seed in (0, 1)} == finished
    recorded = rows(tmp_path)
    assert [row["seed"] for row in recorded] == [0, 1, 2] and all(row["validation"]["gt"] for row in recorded)
    assert "--seed 2" in recorded[2]["command"] and recorded[2]["iteration"] == 3
    assert "chosen on validation" in printed and "| sl |" in (tmp_path / "results" / "tables.md").read_text()


def test_variants_get_their_own_labels_and_folders(tmp_path):
    runs = plan("sl", parse_seeds("0,1"), ("--method", "sl"), tmp_path, (parse_variant("relu=--activation relu"),
                                                                          parse_variant("sin=--activation sin")))
    assert [(run.label, run.seed) for run in runs] == [("sl-relu", 0), ("sl-relu", 1), ("sl-sin", 0), ("sl-sin", 1)]
    assert runs[3].train_arguments == ("--method", "sl", "--activation", "sin")
    assert len({run.folder for run in runs}) == 4


@pytest.mark.parametrize("flags, message", [(["--seed", "4"], "--seeds"), (["--out=x.pt"], "drop")])
def test_train_flags_the_sweep_owns_are_refused(tmp_path, flags, message):
    with pytest.raises(ValueError, match=message):
        plan("sl", (0,), ("--method", "sl", *flags), tmp_path)


@pytest.mark.parametrize("text", ["", "a,b", "1,1", "-1"])
def test_bad_seed_lists_say_what_they_take(text):
    with pytest.raises(ValueError, match="--seeds"):
        parse_seeds(text)


def test_ship_without_validation_is_refused_before_training(tmp_path, test_set):
    arguments = sweep_arguments(tmp_path, test_set, "0")
    arguments.remove(f"gt={test_set}")
    arguments.remove("--validation")
    with pytest.raises(ValueError, match="--validation"):
        main(arguments[:1] + ["--ship"] + arguments[1:])
    assert not (tmp_path / "runs").exists()


def test_the_ray_backend_without_ray_says_how_to_install(tmp_path, test_set, monkeypatch):
    import sys

    from training.runtime.ray_cluster import RayUnavailable

    monkeypatch.setitem(sys.modules, "ray", None)  # import ray now raises ImportError
    arguments = sweep_arguments(tmp_path, test_set, "0")
    with pytest.raises(RayUnavailable, match=r"pip install 'hjgames\[ray\]'"):
        main(arguments[:1] + ["--backend", "ray"] + arguments[1:])


def test_a_failing_run_is_reported_and_the_others_finish(tmp_path, test_set, capsys):
    arguments = sweep_arguments(tmp_path, test_set, "0")
    variants = ["--variant", "good=", "--variant", f"bad=--data {tmp_path / 'no_such_dataset'}"]
    assert main(arguments[:1] + variants + arguments[1:]) == 1
    printed = capsys.readouterr().out
    assert "sl-bad seed 0: failed: " in printed and "no_such_dataset" in printed
    assert [row["label"] for row in rows(tmp_path)] == ["sl-good"]


def test_a_misspelt_train_flag_stops_the_sweep_before_any_run(tmp_path, test_set):
    arguments = sweep_arguments(tmp_path, test_set, "0,1") + ["--no-such-flag", "1"]
    with pytest.raises(SystemExit):
        main(arguments)
    assert not (tmp_path / "runs").exists()


def test_local_workers_get_one_blas_thread(tmp_path, monkeypatch):
    from training.experiments import sweep
    from training.runtime.worker_environment import SINGLE_THREAD

    for name in SINGLE_THREAD:
        monkeypatch.delenv(name, raising=False)
    run = sweep.SweepRun("environment", 0, (), str(tmp_path))
    monkeypatch.setattr(sweep, "execute", _environment)  # pickled by name: the workers run this module's function
    [(index, result)] = list(sweep.run_locally([run], (), workers=1))
    assert index == 0 and result == SINGLE_THREAD


def _environment(run, record_arguments) -> dict:
    import os

    from training.runtime.worker_environment import SINGLE_THREAD

    return {name: os.environ.get(name) for name in SINGLE_THREAD}
