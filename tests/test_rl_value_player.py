"""A value policy as a player: it checks the env's game and types, and predicts in any env's units (SB3-style)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from controllers import ValueNetwork, ValuePolicy
from controllers.value_predictor import ValuePredictor
from hjgames_env import ENVS
from hjgames_env.games import AGENTS, GAMES, make_game
from hjgames_env.sb3 import sb3_vec_env
from hjgames_env.single_agent import SingleAgentEnv


def policy_of(game) -> ValuePolicy:
    torch.manual_seed(0)
    return ValuePolicy(ValueNetwork(game).double())


def test_a_policy_refuses_an_env_of_other_types_or_another_game():
    policy = policy_of(make_game("intersection"))
    with pytest.raises(ValueError, match=r"types \('a', 'a'\).*types \('a', 'na'\)"):
        policy.check_env(ENVS["intersection"].parallel_env(types=("a", "na")))
    with pytest.raises(ValueError, match="narrow_road"):
        policy.check_env(ENVS["narrow_road"].parallel_env())
    with pytest.raises(ValueError, match="types"):
        SingleAgentEnv("intersection", types=("na", "na"), opponent=policy)
    with pytest.raises(ValueError, match="ValuePredictor"):
        policy.check_env(ENVS["intersection"].parallel_env(normalize=True))
    assert policy.check_env(ENVS["intersection"].parallel_env()) is policy


def test_a_policy_reads_the_player_flag_and_refuses_the_wrong_one():
    game = make_game("lane_change")
    policy = policy_of(game)
    env = ENVS["lane_change"].parallel_env()
    observations, _ = env.reset(seed=0)
    actions = policy(observations)
    np.testing.assert_array_equal(actions["player_1"], policy.act("player_1", observations["player_1"][:-1]))
    with pytest.raises(ValueError, match="player flag"):
        policy.act("player_0", observations["player_1"])


@pytest.mark.parametrize("name", sorted(GAMES))
@pytest.mark.parametrize("normalize", [False, True])
def test_predict_gives_the_policys_control_in_the_envs_units(name, normalize):
    game = make_game(name)
    policy = policy_of(game)
    env = ENVS[name].parallel_env(normalize=normalize)
    player = ValuePredictor.for_env(policy, env)
    observations, _ = env.reset(seed=1)
    physical = ENVS[name].parallel_env(indicator=False)
    reference, _ = physical.reset(seed=1)
    batch = np.stack([observations["player_0"], observations["player_1"]])
    actions, state = player.predict(batch, deterministic=True)
    assert state is None and actions.dtype == np.float32 and actions.shape == (2, len(game.control_names))
    for index, agent in enumerate(AGENTS):
        if not env.indicator and index == 1:
            continue  # without a flag a row is read as `agent`'s (player_0's) own view
        expected = policy.act(agent, reference[agent])
        control = env.scaling.action(actions[index]) if normalize else actions[index]
        np.testing.assert_allclose(control, expected, rtol=1e-5, atol=1e-5)
    single, _ = player.predict(batch[0])
    np.testing.assert_array_equal(single, actions[0])
    with pytest.raises(ValueError, match="observations must have shape"):
        player.predict(batch[:, :-1])


def test_a_value_player_acts_in_a_supersuit_vector_env():
    game = make_game("lane_change")
    parallel = ENVS["lane_change"].parallel_env(normalize=True)
    player = ValuePredictor(policy_of(game), parallel.scaling)
    venv = sb3_vec_env(parallel, 2)
    observations = venv.reset()
    for _ in range(3):
        actions, _ = player.predict(observations)
        assert np.all(np.abs(actions) <= 1.0)
        observations, rewards, dones, infos = venv.step(actions)
    assert observations.shape == (4, 10) and np.isfinite(rewards).all()
    with pytest.raises(ValueError, match="types"):
        ValuePredictor(policy_of(make_game("intersection")), ENVS["intersection"].parallel_env(
            types=("a", "na")).scaling)


def test_predict_acts_as_the_gymnasium_views_learner():
    game = make_game("intersection", types=("a", "na"))
    policy = policy_of(game)
    view = SingleAgentEnv(game, learner="player_1")
    player = ValuePredictor.for_env(policy, view)
    observation, _ = view.reset(seed=2)
    action, _ = player.predict(observation)
    time_to_go, state = view.parallel_env.horizon, view.state()
    np.testing.assert_allclose(view.scaling.action(action), policy.joint_controls(time_to_go, state)[1], rtol=1e-5)
