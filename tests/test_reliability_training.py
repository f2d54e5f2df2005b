"""Training under faults: signals save the state, enough checkpoints, no empty runs, resume refuses other settings,
logs stay consistent, a used output needs --overwrite."""

from __future__ import annotations

import csv
import dataclasses
import os
import signal
import subprocess
import sys
import threading
from pathlib import Path

import pytest
import torch

from controllers import checkpoint
from scalar_lq import ScalarLQ, exact_dataset
from training.learning import trainer as trainer_module
from training.learning.methods import fit
from training.learning.settings import HybridSettings, SupervisedSettings
from training.learning.trainer import check_fresh_output, state_path
from training.runtime.atomic import FolderBusy

TESTS = Path(__file__).resolve().parent
#: 50 supervised steps; the state is saved every 5 (a tenth of the run), the CSV log every 2 steps
SETTINGS = dataclasses.replace(SupervisedSettings.tiny(), iterations=50, checkpoint_every=2000, log_every=2,
                               schedule="constant", value_scale=1.0)


def saved_iteration(out: Path) -> int:
    return torch.load(state_path(out), weights_only=False)["iteration"]


def signal_at(monkeypatch, iteration: int, number: int) -> None:
    """Send ``number`` to this process right after the step that reaches ``iteration``."""
    original = trainer_module.Trainer.step

    def step(self, terms, weights):
        total = original(self, terms, weights)
        if self.iteration == iteration:
            os.kill(os.getpid(), number)
        return total

    monkeypatch.setattr(trainer_module.Trainer, "step", step)


def test_sigint_saves_the_state_and_the_resumed_run_equals_the_straight_one(tmp_path, monkeypatch):
    game, data = ScalarLQ(), exact_dataset(ScalarLQ())
    fit(game, "sl", SETTINGS, tmp_path / "straight.pt", data, seed=2, progress=False)
    signal_at(monkeypatch, 7, signal.SIGINT)
    with pytest.raises(KeyboardInterrupt, match="SIGINT.*iteration 7 of 50.*--resume"):
        fit(game, "sl", SETTINGS, tmp_path / "stopped.pt", data, seed=2, progress=False)
    monkeypatch.undo()
    assert saved_iteration(tmp_path / "stopped.pt") == 7
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # handlers restored
    fit(game, "sl", SETTINGS, tmp_path / "stopped.pt", data, seed=2, progress=False, resume=True)
    straight, resumed = (checkpoint.read(tmp_path / name)["state_dict"] for name in ("straight.pt", "stopped.pt"))
    assert all(torch.equal(straight[key], resumed[key]) for key in straight)


def test_sigterm_to_a_training_process_saves_its_state(tmp_path):
    script = f"""
import os, signal, sys, dataclasses
sys.path.insert(0, {str(TESTS)!r})
from scalar_lq import ScalarLQ, exact_dataset
from training.learning import trainer
from training.learning.methods import fit
from training.learning.settings import SupervisedSettings
original = trainer.Trainer.step
def step(self, terms, weights):
    total = original(self, terms, weights)
    if self.iteration == 7:
        os.kill(os.getpid(), signal.SIGTERM)
    return total
trainer.Trainer.step = step
settings = dataclasses.replace(SupervisedSettings.tiny(), iterations=50, checkpoint_every=2000)
fit(ScalarLQ(), "sl", settings, {str(tmp_path / "m.pt")!r}, exact_dataset(ScalarLQ()), progress=False)
"""
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert done.returncode != 0 and "SIGTERM" in done.stderr
    assert saved_iteration(tmp_path / "m.pt") == 7


def test_the_state_is_saved_at_least_ten_times_per_run(tmp_path, monkeypatch):
    saves = []
    original = trainer_module.Trainer.save
    monkeypatch.setattr(trainer_module.Trainer, "save", lambda self: saves.append(self.iteration) or original(self))
    game = ScalarLQ()
    fit(game, "sl", SETTINGS, tmp_path / "m.pt", exact_dataset(game), progress=False)
    assert saves[:10] == list(range(5, 55, 5))


@pytest.mark.parametrize("iterations", [0, -5])
def test_zero_or_negative_iterations_are_refused(iterations):
    with pytest.raises(ValueError, match=r"iterations \(--iterations\) must be a number >= 1, got " + str(iterations)):
        dataclasses.replace(SETTINGS, iterations=iterations)


@pytest.mark.parametrize("field", ["batch_size", "checkpoint_every", "log_every", "learning_rate"])
def test_zero_sizes_and_rates_are_refused_naming_the_field(field):
    with pytest.raises(ValueError, match=field):
        dataclasses.replace(SETTINGS, **{field: 0})


def test_resume_refuses_other_settings_naming_each_difference(tmp_path):
    game, data = ScalarLQ(), exact_dataset(ScalarLQ())
    out = tmp_path / "m.pt"
    with pytest.warns(RuntimeWarning, match="budget"):
        fit(game, "sl", SETTINGS, out, data, seed=3, progress=False, minutes=0.0)
    changed = dataclasses.replace(SETTINGS, learning_rate=5e-4)
    with pytest.raises(ValueError, match=r"seed: 3 -> 4; learning_rate: 0\.002 -> 0\.0005.*--minutes"):
        fit(game, "sl", changed, out, data, seed=4, progress=False, resume=True)
    with pytest.raises(ValueError, match=r"method: 'sl' -> 'hl'"):
        fit(game, "hl", HybridSettings.tiny(), out, data, seed=3, progress=False, resume=True)
    other_data = exact_dataset(game, count=32)
    other_data = dataclasses.replace(other_data, metadata={"count": 32})
    with pytest.raises(ValueError, match="data:"):
        fit(game, "sl", SETTINGS, out, other_data, seed=3, progress=False, resume=True)
    safe = dataclasses.replace(SETTINGS, checkpoint_every=7, log_every=3)  # only what is written when
    assert fit(game, "sl", safe, out, data, seed=3, progress=False, resume=True).iteration == 50


def log_rows(path: Path) -> list[tuple[str, str]]:
    with path.open(newline="") as handle:
        return [(row[0], row[3]) for row in csv.reader(handle)]


def test_the_log_of_a_resumed_run_lists_each_iteration_once(tmp_path, monkeypatch):
    """Killed after logging iteration 4 but before saving it: the resumed log equals the straight run's."""
    game, data = ScalarLQ(), exact_dataset(ScalarLQ())
    fit(game, "sl", SETTINGS, tmp_path / "straight.pt", data, seed=1, progress=False)

    class Killed(Exception):
        pass

    original = trainer_module.Trainer.save

    def save(self):
        if self.iteration == 10:
            raise Killed
        original(self)

    monkeypatch.setattr(trainer_module.Trainer, "save", save)
    with pytest.raises(Killed):
        fit(game, "sl", SETTINGS, tmp_path / "killed.pt", data, seed=1, progress=False)
    monkeypatch.undo()
    assert saved_iteration(tmp_path / "killed.pt") == 5
    fit(game, "sl", SETTINGS, tmp_path / "killed.pt", data, seed=1, progress=False, resume=True)
    assert log_rows(tmp_path / "killed.csv") == log_rows(tmp_path / "straight.csv")


def test_a_fresh_run_into_a_used_output_needs_overwrite_and_starts_a_new_log(tmp_path):
    game, data = ScalarLQ(), exact_dataset(ScalarLQ())
    out = tmp_path / "m.pt"
    check_fresh_output(out, overwrite=False)  # nothing there yet
    fit(game, "sl", SETTINGS, out, data, progress=False)
    with pytest.raises(FileExistsError, match="--resume.*--overwrite"):
        check_fresh_output(out, overwrite=False)
    check_fresh_output(out, overwrite=True)
    first = log_rows(tmp_path / "m.csv")
    fit(game, "sl", SETTINGS, out, data, progress=False)
    assert log_rows(tmp_path / "m.csv") == first and first.count(first[0]) == 1


def test_a_second_run_on_one_output_is_refused_while_the_first_trains(tmp_path, monkeypatch):
    """Run A pauses inside its fifth step; run B on the same --out (with --overwrite, or resuming) is refused and
    writes nothing; A then finishes as a run alone does. A run on another output is not held up."""
    game, data = ScalarLQ(), exact_dataset(ScalarLQ())
    out = tmp_path / "run.pt"
    original = trainer_module.Trainer.step
    stepping, release = threading.Event(), threading.Event()

    def paused_step(self, terms, weights):
        if self.iteration == 4 and self.out == out:
            stepping.set()
            assert release.wait(60)
        return original(self, terms, weights)

    monkeypatch.setattr(trainer_module.Trainer, "step", paused_step)
    first = threading.Thread(target=fit, args=(game, "sl", SETTINGS, out, data), kwargs={"seed": 2, "progress": False})
    first.start()
    assert stepping.wait(60)
    try:
        before = sorted(path.name for path in tmp_path.iterdir())
        for resume in (False, True):
            with pytest.raises(FolderBusy, match=f"{out} is being trained by another process"):
                fit(game, "sl", SETTINGS, out, data, seed=3, progress=False, resume=resume)
        assert sorted(path.name for path in tmp_path.iterdir()) == before
        fit(game, "sl", SETTINGS, tmp_path / "other.pt", data, seed=2, progress=False)
    finally:
        release.set()
        first.join(120)
    monkeypatch.undo()
    fit(game, "sl", SETTINGS, tmp_path / "alone.pt", data, seed=2, progress=False)
    alone, shared = (checkpoint.read(tmp_path / name)["state_dict"] for name in ("alone.pt", "run.pt"))
    assert all(torch.equal(alone[key], shared[key]) for key in alone)
