"""The batched simulator and closed-loop rollouts (the vector envs over it: tests/test_vector.py)."""

from __future__ import annotations

import numpy as np
import pytest

from hjgames_env.env import GameEnv
from hjgames_env.games import GAMES, make_game, sample_states, step
from hjgames_env.simulator import BatchedSimulator, rollout


@pytest.fixture(params=sorted(GAMES))
def game(request):
    return make_game(request.param)


def random_controls(game, batch: int, rng: np.random.Generator) -> np.ndarray:
    low, high = np.asarray(game.control_low), np.asarray(game.control_high)
    return low + (high - low) * rng.random((batch, 2, len(low)))


def test_batched_step_equals_the_games_step_row_by_row(game):
    rng = np.random.default_rng(0)
    states = sample_states(game, "hj", 5, rng)
    controls = random_controls(game, 5, rng)
    simulator = BatchedSimulator(game)
    simulator.reset(states)
    result = simulator.step(controls)
    for row in range(5):
        single = step(game, states[row], controls[row], simulator.dt)
        np.testing.assert_allclose(result.state[row], single.state, rtol=1e-13, atol=1e-12)
        np.testing.assert_allclose(result.cost[row], single.cost, rtol=1e-12)
        np.testing.assert_allclose(result.margin[row], single.margin, rtol=1e-12, atol=1e-12)


def test_out_of_range_controls_are_clipped(game):
    simulator = BatchedSimulator(game)
    simulator.reset(sample_states(game, "gt", 2, 0))
    high = np.asarray(game.control_high)
    result = simulator.step(np.broadcast_to(high + 50.0, (2, 2, len(high))))
    np.testing.assert_array_equal(result.control, np.broadcast_to(high, (2, 2, len(high))))


def test_bad_inputs_raise(game):
    simulator = BatchedSimulator(game)
    n = 2 * len(game.player_state_names)
    with pytest.raises(ValueError, match="shape"):
        simulator.reset(np.zeros((3, n + 1)))
    with pytest.raises(ValueError, match="finite"):
        simulator.reset(np.full((3, n), np.nan))
    simulator.reset(sample_states(game, "gt", 3, 0))
    controls = random_controls(game, 3, np.random.default_rng(0))
    with pytest.raises(ValueError, match="shape"):
        simulator.step(controls[:2])
    controls[1, 1, 0] = np.nan
    with pytest.raises(ValueError, match="state 1, player_1"):
        simulator.step(controls)


def test_rollout_matches_env_episodes(game):
    """A lock-step rollout of B states equals B separate env episodes under the same feedback policy."""
    x0 = sample_states(game, "gt", 3, 1)
    low, high = np.asarray(game.control_low), np.asarray(game.control_high)

    def policy(time_to_go, states):  # a state feedback that differs between states and players
        phase = np.sin(states[:, :1] + 3.0 * time_to_go[:, None])
        level = 0.5 + 0.5 * np.stack([phase, -phase], axis=1)  # (B, 2, 1)
        return low + (high - low) * level

    result = rollout(game, policy, x0, dt=0.05)
    env = GameEnv(game, dt=0.05)
    assert result.states.shape == (3, env.horizon_steps + 1, x0.shape[1])
    for row in range(3):
        env.reset(options={"state": x0[row]})
        returns, collided = np.zeros(2), False
        while env.agents:
            control = policy(np.array([env.horizon - env.time]), env.state()[None])[0]
            _, rewards, _, _, infos = env.step({"player_0": control[0], "player_1": control[1]})
            returns += [rewards["player_0"], rewards["player_1"]]
            collided |= infos["player_0"]["collision"]
        np.testing.assert_allclose(result.states[row, -1], env.state(), rtol=1e-12)
        np.testing.assert_allclose(result.cost[row], -returns, rtol=1e-10)
        assert result.collision[row] == collided


def test_rollout_records_the_first_collision_step():
    game = make_game("intersection")
    x0 = np.array([[30.0, 20.0, 30.0, 20.0], [15.0, 18.0, 60.0, 18.0]])  # the first pair meets at 0.21 s
    result = rollout(game, lambda tau, x: np.zeros((len(x), 2, 1)), x0)
    assert result.collision.tolist() == [True, False]
    # Fronts enter the box at d = 34.25 m: (34.25 - 30) / 20 = 0.2125 s, inside step 10 (0.20 .. 0.22 s).
    assert result.collision_step[0] == 10
    assert result.margin[0] < 0 < result.margin[1]


def devices():
    """torch devices to run the simulator on: the CPU always, CUDA where it exists (skipped with a reason else)."""
    import torch

    return ["cpu", pytest.param("cuda", marks=pytest.mark.skipif(not torch.cuda.is_available(),
                                                                 reason="no CUDA device"))]


@pytest.mark.parametrize("device", devices())
def test_simulator_on_a_torch_device_equals_numpy(game, device):
    """With device, states, costs, margins and collisions are tensors there, equal to the numpy simulator's."""
    import torch

    rng = np.random.default_rng(2)
    states = sample_states(game, "gt", 6, rng)
    controls = [random_controls(game, 6, rng) for _ in range(3)]
    plain, on_device = BatchedSimulator(game), BatchedSimulator(game, device=device)
    plain.reset(states)
    observations = on_device.reset(states)
    assert observations.device.type == device and observations.dtype == torch.float32
    for control in controls:
        expected = plain.step(control)
        result = on_device.step(torch.as_tensor(control, device=device))
        assert result.state.device.type == device
        for value, reference in zip(result, expected):
            np.testing.assert_allclose(value.cpu().numpy(), reference, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("device", devices())
def test_rollout_on_a_torch_device_equals_numpy(device):
    """A closed-loop rollout of the batched value policy on the device equals the numpy rollout of the same
    network (the policy's controls computed on the device)."""
    import torch

    from controllers import FastValueFunction, ValueNetwork

    torch.manual_seed(0)
    game = make_game("intersection")
    network = ValueNetwork(game, hidden=(16, 16))
    states = sample_states(game, "gt", 8, 0)
    on_device = FastValueFunction(network.to(device), dtype=torch.float64, device=device)
    plain = FastValueFunction(network.cpu(), dtype=torch.float64, native=False)
    result = rollout(game, on_device.controls_torch, states, dt=0.1, device=device)
    expected = rollout(game, plain.controls, states, dt=0.1)
    assert result.states.device.type == device and result.collision.device.type == device
    np.testing.assert_allclose(result.states.cpu().numpy(), expected.states, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(result.cost.cpu().numpy(), expected.cost, rtol=1e-9, atol=1e-9)
    np.testing.assert_array_equal(result.collision_step.cpu().numpy(), expected.collision_step)
