"""Trainer: resume continues exactly from the saved state, budget stop, CSV log, metadata, settings flags."""

import argparse
import dataclasses
import warnings

import pytest
import torch

from controllers import checkpoint
from scalar_lq import ScalarLQ, exact_dataset
from training.learning.methods import fit
from training.learning.settings import HybridSettings, SupervisedSettings, add_settings_arguments, settings_from_arguments
from training.learning.trainer import state_path


def weights(path):
    return checkpoint.read(path)["state_dict"]


@pytest.mark.parametrize("method", ["sl", "hl"])
def test_resume_after_a_spent_budget_continues_to_the_end(tmp_path, method):
    """A run stopped by its time budget saves its state; resuming it equals the straight run."""
    game = ScalarLQ()
    base = dataclasses.replace(HybridSettings.tiny() if method == "hl" else SupervisedSettings.tiny(),
                               schedule="constant", value_scale=1.0)
    data = exact_dataset(game)
    fit(game, method, base, tmp_path / "straight.pt", data, seed=3, progress=False)
    interrupted = tmp_path / "interrupted.pt"
    with pytest.warns(RuntimeWarning, match=r"budget stopped training at iteration 0 of \d+.*--resume"):
        trainer = fit(game, method, base, interrupted, data, seed=3, progress=False, minutes=0.0)
    assert trainer.iteration == 0 and trainer.stopped_early
    with warnings.catch_warnings():  # saved before warning: with warnings raised as errors nothing is lost
        warnings.simplefilter("error", RuntimeWarning)
        with pytest.raises(RuntimeWarning, match="budget stopped"):
            fit(game, method, base, tmp_path / "strict.pt", data, seed=3, progress=False, minutes=0.0)
    assert checkpoint.read(tmp_path / "strict.pt")["metadata"]["completed"] is False
    assert not checkpoint.read(interrupted)["metadata"]["completed"]
    resumed = fit(game, method, base, interrupted, data, seed=3, progress=False, resume=True)
    assert resumed.iteration == resumed.total
    for key, value in weights(tmp_path / "straight.pt").items():
        assert torch.equal(value, weights(interrupted)[key]), key


def test_resume_midway_matches_straight_run(tmp_path):
    game = ScalarLQ()
    settings = dataclasses.replace(HybridSettings.tiny(), schedule="constant", value_scale=1.0)
    data = exact_dataset(game)
    fit(game, "hl", settings, tmp_path / "straight.pt", data, seed=1, progress=False)
    # stop after the 4th step by raising from the loop (what a killed process leaves behind: the 4-step state)

    class Stop(Exception):
        pass

    from training.learning import trainer as trainer_module

    original = trainer_module.Trainer.step

    def step_then_stop(self, terms, weights_):
        total = original(self, terms, weights_)
        if self.iteration == 4:
            raise Stop
        return total

    trainer_module.Trainer.step = step_then_stop
    try:
        with pytest.raises(Stop):
            fit(game, "hl", settings, tmp_path / "killed.pt", data, seed=1, progress=False)
    finally:
        trainer_module.Trainer.step = original
    assert torch.load(state_path(tmp_path / "killed.pt"), weights_only=False)["iteration"] == 4
    resumed = fit(game, "hl", settings, tmp_path / "killed.pt", data, seed=1, progress=False, resume=True)
    assert resumed.iteration == resumed.total
    for key, value in weights(tmp_path / "straight.pt").items():
        assert torch.allclose(value, weights(tmp_path / "killed.pt")[key], rtol=0, atol=1e-7), key


def test_checkpoint_records_times_and_log(tmp_path):
    game = ScalarLQ()
    trainer = fit(game, "sl", SupervisedSettings.tiny(), tmp_path / "m.pt",
                  exact_dataset(game), progress=False, data_seconds=12.5, data_cpu_seconds=3.5)
    metadata = checkpoint.read(tmp_path / "m.pt")["metadata"]
    assert metadata["data_seconds"] == 12.5 and metadata["data_cpu_seconds"] == 3.5
    assert metadata["training_seconds"] >= 0
    assert metadata["method"] == "sl" and metadata["completed"] and metadata["iteration"] == 6
    header = trainer.log_path.read_text().splitlines()[0]
    assert header == "iteration,elapsed_s,learning_rate,term,value"


def test_settings_flags_override_preset_and_reject_foreign_fields():
    parser = argparse.ArgumentParser()
    add_settings_arguments(parser)
    args = parser.parse_args(["--hidden", "32,32", "--activation", "relu", "--costate-loss", "false"])
    settings = settings_from_arguments("hl", "intersection", args)
    assert settings.hidden == (32, 32) and settings.activation == "relu" and settings.costate_loss is False
    with pytest.raises(ValueError, match="does not apply"):
        settings_from_arguments("pinn", "intersection", parser.parse_args(["--batch-size", "8"]))


def test_collision_free_only_drops_the_grazing_trajectories():
    import numpy as np

    from training.groundtruth.dataset import Dataset

    x = np.arange(12.0).reshape(3, 2, 2)
    dataset = Dataset(t=np.zeros((3, 2)), x=x, value=np.zeros((3, 2, 2)), costate=np.zeros((3, 2, 2, 2)),
                      control=np.zeros((3, 2, 2, 1)), collision=np.array([False, True, False]),
                      converged=np.ones(3, bool), x0=x[:, 0], metadata={"count": 3}, index=np.arange(3))
    kept = dataset.collision_free()
    assert kept.index.tolist() == [0, 2] and np.array_equal(kept.x, dataset.x[[0, 2]])
    assert kept.t.shape == (2, 2) and kept.metadata["trajectories_dropped_colliding"] == 1
