"""RL baselines harness: PPO (parameter sharing) and SAC smoke runs, records, the evaluation adapter."""

from __future__ import annotations

import json
import runpy
from pathlib import Path

import numpy as np
import pytest

from controllers import ValuePolicy, ValueNetwork  # noqa: E402
from hjgames_env.games import make_game  # noqa: E402
from hjgames_env.single_agent import SingleAgentEnv  # noqa: E402
from training.experiments import baselines  # noqa: E402
from training.experiments.baseline_evaluation import Match, RLController, evaluate_match, states_only_test_set  # noqa: E402
from training.experiments.evaluation import EvaluationSettings, evaluate  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning", "ignore::UserWarning")


@pytest.fixture(scope="module")
def ppo_run(tmp_path_factory):
    """A few hundred PPO timesteps on the intersection (2 copies = 4 agent slots, 64-step rollouts)."""
    out = tmp_path_factory.mktemp("ppo")
    settings = baselines.BaselineSettings(algo="ppo", steps=512, copies=2, ppo_rollout=64, ppo_minibatches=4, seed=3)
    model, record = baselines.train(settings, out)
    return out, model, record


def test_ppo_through_the_harness_saves_model_curve_and_record(ppo_run):
    out, model, record = ppo_run
    assert (out / "model.zip").is_file() and (out / "curve.csv").is_file()
    saved = json.loads((out / "run.json").read_text())
    assert saved["settings"]["seed"] == 3 and saved["settings"]["steps"] == 512 and saved["timesteps"] >= 512
    assert saved["game"]["name"] == "intersection" and saved["train_wall_s"] > 0
    header = (out / "curve.csv").read_text().splitlines()[0]
    assert header == "timesteps,wall_s,episode_cost,collided"
    curve = np.loadtxt(out / "curve.csv", delimiter=",", skiprows=1, ndmin=2)
    # 512 steps over 4 slots = 128 joint steps: no 150-step episode has ended, so no row yet
    assert curve.size == 0 and record["episodes"] == 0
    loaded, _ = baselines.load(out)
    observation = np.zeros((3, 5), dtype=np.float32)
    np.testing.assert_array_equal(loaded.predict(observation, deterministic=True)[0],
                                  model.predict(observation, deterministic=True)[0])


def test_ppo_shares_one_policy_over_both_players_of_every_copy():
    env = baselines.shared_vec_env(baselines.BaselineSettings(copies=3))
    assert env.num_envs == 6 and env.observation_space.shape == (5,)
    assert np.all(env.action_space.low == -1) and np.all(env.action_space.high == 1)
    env.seed(0)
    observations = env.reset()
    # slots 2b, 2b+1 are the two players of copy b: the same time to go, swapped own/other blocks
    np.testing.assert_allclose(observations[0, 1:3], observations[1, 3:5])
    env.close()


def test_both_ppo_vector_envs_give_the_same_slots_and_spaces():
    """vector="simulator" (the default) and "supersuit": 2 * copies slots, the parallel env's learner-unit spaces."""
    assert baselines.BaselineSettings().vector == "simulator"
    for game in ("intersection", "lane_change"):
        envs = [baselines.shared_vec_env(baselines.BaselineSettings(game=game, copies=2, vector=vector))
                for vector in baselines.VECTOR_ENVS["ppo"]]
        expected = baselines.scaled_parallel_env(baselines.BaselineSettings(game=game))
        for env in envs:
            assert env.num_envs == 4 and env.observation_space == expected.observation_space("player_0")
            assert env.action_space == expected.action_space("player_0")
            env.close()
    with pytest.raises(ValueError, match="vector"):
        baselines.BaselineSettings(vector="threads")


def test_ppo_is_reproducible_from_its_seed(tmp_path):
    settings = baselines.BaselineSettings(algo="ppo", steps=128, copies=1, ppo_rollout=64, ppo_minibatches=2, seed=7)
    first, _ = baselines.train(settings, tmp_path / "a")
    second, _ = baselines.train(settings, tmp_path / "b")
    observation = np.random.default_rng(0).normal(size=(4, 5)).astype(np.float32)
    np.testing.assert_array_equal(first.predict(observation, deterministic=True)[0],
                                  second.predict(observation, deterministic=True)[0])


def test_sac_a_few_steps_on_the_single_agent_view_records_episodes(tmp_path):
    settings = baselines.BaselineSettings(algo="sac", steps=320, sac_learning_starts=100, batch_size=32, seed=1,
                                          hidden=(16, 16), vector="single")
    model, record = baselines.train(settings, tmp_path, opponent="idle", opponent_name="idle")
    curve = np.loadtxt(tmp_path / "curve.csv", delimiter=",", skiprows=1, ndmin=2)
    assert len(curve) == 2 and record["episodes"] == 2  # 320 steps = two 150-step episodes and a part
    assert np.all(curve[:, 2] > 0) and record["opponent"] == "idle"


def test_rl_controller_in_the_batched_closed_loop_equals_the_single_agent_env(ppo_run):
    _, model, _ = ppo_run
    game = make_game("intersection")
    agent = RLController(model, game, baselines.scaling_for(game))
    test_set = states_only_test_set(game, 3, seed=2)
    evaluation = evaluate_match(Match(game, agent, "idle"), test_set, EvaluationSettings(samples=8))
    for index, state in enumerate(test_set.x0):
        env = SingleAgentEnv("intersection", opponent="idle")
        observation, _ = env.reset(options={"state": state})
        done = False
        while not done:
            observation, _, terminated, truncated, info = env.step(model.predict(observation, deterministic=True)[0])
            done = terminated or truncated
        # the env feeds float32 observations, the batched adapter float64 states: equal to float32 precision
        np.testing.assert_allclose(info["costs"], evaluation.rollout.cost[index], rtol=1e-3)


def test_a_match_of_a_value_policy_with_itself_scores_as_evaluate_does():
    """Same code path: Match(policy, policy) gives evaluate(policy)'s closed-loop metrics; value MAEs are None."""
    import torch

    torch.manual_seed(0)
    game = make_game("intersection")
    policy = ValuePolicy(ValueNetwork(game).double())
    test_set = states_only_test_set(game, 8, seed=0)
    reference = evaluate(policy, test_set).metrics
    match = evaluate_match(Match(game, policy, policy), test_set).metrics
    assert match["collision_rate"] == reference["collision_rate"]
    np.testing.assert_allclose(match["realised_cost_mean"], reference["realised_cost_mean"])
    assert match["value_mae"] is None and match["equilibrium_cost_mean"] is None
    mixed = evaluate_match(Match(game, policy, "idle"), test_set)
    np.testing.assert_allclose(mixed.rollout.controls[:, :, 1, 0], 0.0)  # idle player 1 holds its speed


def test_baseline_command_trains_evaluates_and_then_reuses_the_model(tmp_path, capsys):
    from training.cli import main

    arguments = ["baseline", "--algo", "ppo", "--steps", "256", "--copies", "1", "--ppo-rollout", "64", "--seed", "0",
                 "--out", str(tmp_path), "--states", "6"]
    assert main(arguments) == 0
    report = json.loads((tmp_path / "evaluation.json").read_text())
    assert {"ppo vs ppo", "idle vs idle"} <= set(report["matches"])
    assert report["matches"]["ppo vs ppo"]["n_states"] == 6 and (tmp_path / "curve.png").is_file()
    assert "| ppo vs ppo |" in (tmp_path / "evaluation.md").read_text()
    capsys.readouterr()
    assert main(arguments + ["--no-plots"]) == 0
    assert "reusing the trained model" in capsys.readouterr().out


def test_baseline_command_rejects_a_value_opponent_without_a_policy(tmp_path):
    from training.cli import main

    with pytest.raises(ValueError, match="--value-policy"):
        main(["baseline", "--algo", "sac", "--vector", "single", "--opponent", "value", "--steps", "8",
              "--out", str(tmp_path)])
    assert not (tmp_path / "model.zip").exists()


@pytest.mark.filterwarnings("error:.*infinity", "ignore:reset option 'options' is not used")
def test_the_learner_unit_parallel_env_that_rllib_and_ppo_train_on_passes_pettingzoo_parallel_api_test():
    from pettingzoo.test import parallel_api_test

    for game in ("intersection", "lane_change"):
        env = baselines.scaled_parallel_env(baselines.BaselineSettings(game=game))
        parallel_api_test(env, num_cycles=200)
        observations, _ = env.reset(seed=0)
        assert observations["player_0"].shape == ((5,) if game == "intersection" else (10,))


def test_episode_accumulator_resets_only_finished_slots_even_with_integer_dones():
    episodes = baselines.EpisodeAccumulator(3, reward_scale=0.5)
    episodes.update(3, 0.1, [-1.0, -2.0, -3.0], [0, 0, 0], [False, True, False])
    episodes.update(6, 0.2, [-1.0, -2.0, -3.0], np.array([0, 1, 1]), [False, False, False])
    episodes.update(9, 0.3, [-1.0, -2.0, -3.0], [True, True, False], [False, False, False])
    assert episodes.rows == [(6, 0.2, 8.0, True), (6, 0.2, 12.0, False), (9, 0.3, 6.0, False),
                             (9, 0.3, 4.0, False)]


def test_scripted_and_value_opponents_drive_the_single_agent_view():
    from gymnasium.utils.env_checker import check_env

    from training.commands.baseline import make_opponent

    game = make_game("intersection")
    check_env(SingleAgentEnv("intersection", opponent=make_opponent("scripted", game, None)))
    policy = ValuePolicy(ValueNetwork(game))
    assert make_opponent("value", game, policy) is policy
    check_env(SingleAgentEnv("intersection", opponent=policy, learner="player_1"))
    with pytest.raises(ValueError, match="intersection only"):
        make_opponent("scripted", make_game("two_drones"), None)


def test_a_test_set_of_another_type_pair_is_refused():
    from hjgames_env.games import game_parameters
    from training.commands.baseline import check_test_set_game

    game = make_game("intersection", types=("a", "na"))
    test_set = states_only_test_set(game, 2, seed=0)
    check_test_set_game(test_set.annotated(game=game_parameters(game)), game)
    with pytest.raises(ValueError, match="--types"):
        check_test_set_game(test_set.annotated(game=game_parameters(game)), make_game("intersection"))
