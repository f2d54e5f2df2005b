"""The SuperSuit + Stable-Baselines3 recipe: distinct copies, working seeds, the example script."""

from __future__ import annotations

import copy
import pickle
import runpy
from pathlib import Path

import numpy as np
import pytest
import supersuit

from hjgames_env import ENVS
from hjgames_env.sb3 import sb3_vec_env

ROOT = Path(__file__).resolve().parents[1]


def test_unseeded_copies_and_unpickled_envs_draw_different_initial_states():
    env = ENVS["intersection"].parallel_env()
    states = [copy.deepcopy(env).reset()[1]["player_0"]["state"] for _ in range(4)]
    states += [pickle.loads(pickle.dumps(env)).reset()[1]["player_0"]["state"] for _ in range(4)]
    assert len(np.unique(np.round(states, 9), axis=0)) == 8


def test_a_seeded_env_copies_its_generator():
    env = ENVS["intersection"].parallel_env()
    env.reset(seed=3)
    clones = [copy.deepcopy(env), pickle.loads(pickle.dumps(env))]
    expected = env.reset()[1]["player_0"]["state"]
    for clone in clones:
        np.testing.assert_array_equal(clone.reset()[1]["player_0"]["state"], expected)


def test_the_plain_supersuit_tutorial_recipe_gives_distinct_copies():
    """pettingzoo_env_to_vec_env_v1 + concat_vec_envs_v1(..., base_class="stable_baselines3"), unseeded."""
    vector = supersuit.pettingzoo_env_to_vec_env_v1(ENVS["lane_change"].parallel_env())
    venv = supersuit.concat_vec_envs_v1(vector, 8, num_cpus=0, base_class="stable_baselines3")
    observations = venv.reset()
    assert observations.shape[0] == 16
    assert len(np.unique(observations[0::2].round(6), axis=0)) == 8
    venv.close()


def test_seeding_through_the_vector_env_is_reproducible_and_still_distinct():
    first, second = (sb3_vec_env(ENVS["narrow_road"].parallel_env(normalize=True), 4) for _ in range(2))
    assert first.seed(7) == [7, 7, 8, 8, 9, 9, 10, 10]
    second.seed(7)
    a, b = first.reset(), second.reset()
    np.testing.assert_array_equal(a, b)
    assert len(np.unique(a[0::2].round(6), axis=0)) == 4
    np.testing.assert_array_equal(first.reset(seed=1), second.reset(seed=1))
    with pytest.raises(ValueError, match="copies"):
        sb3_vec_env(ENVS["narrow_road"].parallel_env(), 0)


def test_ppo_trains_with_a_seed_on_eight_distinct_copies_and_is_reproducible():
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback

    class FirstObservations(BaseCallback):
        """Keeps the observations PPO's first rollout starts from (all 16 slots)."""

        def _on_training_start(self) -> None:
            self.first = self.model._last_obs.copy()

        def _on_step(self) -> bool:
            return True

    predictions, starts = [], []
    for _ in range(2):
        venv = sb3_vec_env(ENVS["intersection"].parallel_env(normalize=True), 8)
        model = PPO("MlpPolicy", venv, n_steps=16, batch_size=64, n_epochs=1, seed=0, device="cpu")
        record = FirstObservations()
        model.learn(total_timesteps=256, callback=record)
        assert record.first.shape == (16, 5) and len(np.unique(record.first[0::2].round(6), axis=0)) == 8
        starts.append(record.first)
        probe = np.random.default_rng(0).uniform(-1, 1, (3, 5)).astype(np.float32)
        predictions.append(model.predict(probe, deterministic=True)[0])
    np.testing.assert_array_equal(*starts)
    np.testing.assert_array_equal(*predictions)


def test_the_documented_example_runs_at_a_tiny_size(capsys):
    namespace = runpy.run_path(str(ROOT / "examples" / "supersuit_sb3_ppo.py"), run_name="example")
    model = namespace["main"](namespace["Args"](steps=64, copies=2, rollout=16))
    assert model.num_timesteps >= 64
    assert "2 distinct initial states over 2 copies" in capsys.readouterr().out
