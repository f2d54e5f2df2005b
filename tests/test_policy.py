"""ValuePolicy facts: Riccati feedback on an LQ game, batched = single decisions, PettingZoo loop, checkpoints."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from lq_game import LQGame, RiccatiValueFunction, riccati

from controllers import ValueNetwork, ValuePolicy, checkpoint
from hjgames_env.env import GameEnv
from hjgames_env.games import make_game, sample_states, swap_players


def zero_output(network: ValueNetwork) -> ValueNetwork:
    with torch.no_grad():
        network.mlp.layers[-1].weight.zero_()
        network.mlp.layers[-1].bias.zero_()
    return network


@pytest.mark.parametrize("fast", [True, False])
@pytest.mark.parametrize("structure", ["joint", "player_input"])
def test_exact_quadratic_network_gives_riccati_feedback(fast, structure):
    """A network equal to the exact value x^T G_i x (stationary LQ game) yields u_i = -B_i^T G_i x."""
    game = LQGame.stationary()
    terminal = np.asarray(game.terminal_weights)
    time_to_go = np.linspace(0.0, game.horizon, 7)
    np.testing.assert_allclose(riccati(game, time_to_go), np.broadcast_to(terminal, (7, 2, 2, 2)), atol=1e-8)
    network = zero_output(ValueNetwork(game, structure=structure, terminal_form=True).double())
    policy = ValuePolicy(network, fast=fast)
    state = np.random.default_rng(0).uniform(-2.0, 2.0, (7, 2))
    gains = np.stack([terminal[0][0], terminal[1][1]])  # K_i = B_i^T G_i
    np.testing.assert_allclose(policy.controls(time_to_go, state)[..., 0], -state @ gains.T, atol=1e-9)
    values, _ = policy.value_and_costate(time_to_go, state)
    np.testing.assert_allclose(values, np.einsum("ka,iab,kb->ki", state, terminal, state), atol=1e-9)


def test_riccati_value_function_drives_policy():
    """Any value-function object drives ValuePolicy: the exact LQ value gives u = -K(tau) x."""
    game = LQGame()
    policy = ValuePolicy(RiccatiValueFunction(game))
    time_to_go, state = np.array([0.3, 1.1, 2.0]), np.array([[1.0, -0.5], [0.2, 0.7], [-1.0, 1.0]])
    p = riccati(game, time_to_go)
    expected = -np.stack([np.einsum("kb,kb->k", p[:, 0, 0], state), np.einsum("kb,kb->k", p[:, 1, 1], state)], 1)
    np.testing.assert_allclose(policy.controls(time_to_go, state)[..., 0], expected, rtol=1e-9)


@pytest.mark.parametrize("name", ["intersection", "narrow_road", "lane_change", "two_drones"])
def test_single_decisions_equal_batched(name):
    torch.manual_seed(0)
    game = make_game(name)
    policy = ValuePolicy(ValueNetwork(game, value_scale=30.0))
    rng = np.random.default_rng(1)
    state = sample_states(game, "gt", 5, rng)
    time_to_go = rng.uniform(0, game.horizon, 5)
    batched = policy.controls(time_to_go, state)
    single = np.stack([policy.joint_controls(t, x) for t, x in zip(time_to_go, state)])
    np.testing.assert_allclose(single, batched, rtol=1e-5, atol=1e-5 * np.abs(batched).max())
    assert np.all(batched >= np.asarray(game.control_low) - 1e-12)
    assert np.all(batched <= np.asarray(game.control_high) + 1e-12)


@pytest.mark.parametrize("name", ["intersection", "lane_change"])
def test_pettingzoo_loop(name, tmp_path):
    """policy(observations) plays a whole episode; act() agrees; player_1's view rebuilds the joint state."""
    torch.manual_seed(0)
    game = make_game(name)
    path = checkpoint.save(tmp_path / "model.pt", ValueNetwork(game, value_scale=30.0), {"method": "test"})
    policy = ValuePolicy.load(path, game=game)
    assert policy.metadata == {"method": "test"}
    env = GameEnv(game)
    observations, infos = env.reset(seed=3)
    steps = 0
    while env.agents:
        time_to_go, state = policy.joint_state("player_1", observations["player_1"])
        np.testing.assert_allclose(state, env.state(), rtol=1e-6)
        actions = policy(observations)
        assert set(actions) == set(env.agents)
        for agent, action in actions.items():
            assert env.action_space(agent).contains(action)
            np.testing.assert_allclose(policy.act(agent, observations[agent]), action, rtol=1e-5, atol=1e-6)
        observations, rewards, terminations, truncations, infos = env.step(actions)
        steps += 1
    assert steps == round(game.horizon / env.dt)


def test_observation_errors():
    policy = ValuePolicy(ValueNetwork(make_game("intersection")))
    with pytest.raises(ValueError, match="shape"):
        policy.act("player_0", np.zeros(4))
    with pytest.raises(ValueError, match="unknown agent"):
        policy.act("player_2", np.zeros(5))
    with pytest.raises(ValueError, match="value_and_costate"):
        ValuePolicy(object())
    assert policy({}) == {}


def test_player_two_acts_on_swapped_view():
    """Observations of player_1 are ego-first: its block comes first, the joint state is swapped back."""
    policy = ValuePolicy(ValueNetwork(make_game("intersection", types=("a", "na")), value_scale=30.0))
    state = np.array([20.0, 19.0, 17.0, 24.0])
    observation = np.concatenate([[1.2], swap_players(state)]).astype(np.float32)
    np.testing.assert_allclose(policy.act("player_1", observation), policy.joint_controls(1.2, state)[1], rtol=1e-5)
