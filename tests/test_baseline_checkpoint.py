"""RL baseline checkpoints: a run killed after a checkpoint resumes from it; shared-policy SAC on the simulator."""

from __future__ import annotations

import json

import numpy as np
import pytest

from training.experiments import baseline_checkpoint, baselines

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning", "ignore::UserWarning")


class Killed(RuntimeError):
    """Stands for a kill right after a checkpoint was written."""


def kill_after_first_checkpoint(monkeypatch):
    save = baseline_checkpoint.save

    def save_then_die(*arguments, **keywords):
        save(*arguments, **keywords)
        raise Killed

    monkeypatch.setattr(baseline_checkpoint, "save", save_then_die)


def test_ppo_rollout_defaults_to_one_episode_of_every_slot():
    settings = baselines.BaselineSettings(copies=64, ppo_minibatches=4)
    assert settings.rollout_steps() == 150 and settings.ppo_batch() == 128 * 150 // 4
    assert baselines.BaselineSettings(game="lane_change").rollout_steps() == 200
    with pytest.raises(ValueError, match="vector"):
        baselines.BaselineSettings(algo="ppo", vector="single")


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_a_run_killed_after_a_checkpoint_resumes_from_it(tmp_path, monkeypatch, algo):
    settings = baselines.BaselineSettings(algo=algo, steps=600, copies=1, seed=2, hidden=(8, 8), batch_size=16,
                                          sac_learning_starts=50, ppo_minibatches=2)
    with monkeypatch.context() as patch:
        kill_after_first_checkpoint(patch)
        with pytest.raises(Killed):
            baselines.train(settings, tmp_path, checkpoint_every=300)
    pointer = json.loads((tmp_path / "checkpoint.json").read_text())
    assert pointer["timesteps"] == 300 and pointer["episodes"] == 2 and not (tmp_path / "run.json").exists()
    model, record = baselines.train(settings, tmp_path, checkpoint_every=300)
    assert record["resumed_at"] == 300 and record["timesteps"] == 600 and record["episodes"] == 4
    curve = np.loadtxt(tmp_path / "curve.csv", delimiter=",", skiprows=1, ndmin=2)
    assert curve[:, 0].tolist() == [300, 300, 600, 600] and np.all(np.diff(curve[:, 1]) >= 0)
    assert not (tmp_path / "checkpoint.json").exists() and not list(tmp_path.glob("checkpoint_*"))
    if algo == "sac":  # the replay buffer came back: 300 joint steps of 2 slots
        assert model.replay_buffer.size() == 300


def test_a_checkpoint_of_other_settings_is_discarded(tmp_path, monkeypatch):
    settings = baselines.BaselineSettings(steps=600, copies=1, hidden=(8, 8), ppo_minibatches=2)
    with monkeypatch.context() as patch:
        kill_after_first_checkpoint(patch)
        with pytest.raises(Killed):
            baselines.train(settings, tmp_path, checkpoint_every=300)
    _, record = baselines.train(baselines.BaselineSettings(steps=300, copies=1, hidden=(8, 8), seed=1,
                                                           ppo_minibatches=2), tmp_path)
    assert record["resumed_at"] is None and record["timesteps"] == 300


def test_shared_sac_trains_one_policy_on_both_players_slots(tmp_path):
    settings = baselines.BaselineSettings(algo="sac", steps=400, copies=2, sac_learning_starts=100, batch_size=16,
                                          hidden=(8, 8), sac_gradient_steps=2)
    model, record = baselines.train(settings, tmp_path)
    assert model.get_env().num_envs == 4 and model.gradient_steps == 2 and record["opponent"] is None
    assert record["episodes"] == 0 and record["timesteps"] == 400
