"""The folded weights' chain rule: autograd of the network's own forward pass, one state as a batch row, numpy
as torch."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from controllers import ValueNetwork
from controllers.folded import fold, network_and_gradient
from hjgames_env.games import make_game, sample_states

CASES = [("intersection", "shared", "tanh"), ("intersection", "joint", "sin"), ("lane_change", "player_input", "gelu"),
         ("two_drones", "shared", "relu")]


def network_and_inputs(name: str, structure: str, activation: str):
    torch.manual_seed(0)
    game = make_game(name)
    network = ValueNetwork(game, hidden=(16, 12), activation=activation, structure=structure,
                           adaptive=activation == "gelu").double()
    rng = np.random.default_rng(1)
    state = sample_states(game, "hj", 7, rng)
    return network, np.c_[rng.uniform(0.0, game.horizon, 7), state]


@pytest.mark.parametrize("name,structure,activation", CASES)
def test_gradient_equals_autograd_of_the_forward_pass(name, structure, activation):
    network, inputs = network_and_inputs(name, structure, activation)
    leaf = torch.as_tensor(inputs).requires_grad_(True)
    values = network(leaf[:, 0], leaf[:, 1:]) / network.value_scale
    expected = torch.stack([torch.autograd.grad(values[:, i].sum(), leaf, retain_graph=True)[0] for i in (0, 1)], 1)
    with torch.no_grad():
        folded_values, gradient = network_and_gradient(fold(network), torch.as_tensor(inputs))
    torch.testing.assert_close(folded_values, values.detach(), rtol=1e-10, atol=1e-10)
    torch.testing.assert_close(gradient, expected, rtol=1e-9, atol=1e-10)


@pytest.mark.parametrize("name,structure,activation", CASES)
def test_one_state_is_a_batch_row_and_numpy_is_torch(name, structure, activation):
    network, inputs = network_and_inputs(name, structure, activation)
    with torch.no_grad():
        weights = fold(network)
    numpy_values, numpy_gradient = network_and_gradient(weights.numpy(), inputs)
    torch_values, torch_gradient = network_and_gradient(weights.torch(torch.float64), torch.as_tensor(inputs))
    np.testing.assert_allclose(numpy_values, torch_values.numpy(), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(numpy_gradient, torch_gradient.numpy(), rtol=1e-12, atol=1e-12)
    single_values, single_gradient = network_and_gradient(weights.numpy(), inputs[3])
    np.testing.assert_allclose(single_values, numpy_values[3], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(single_gradient, numpy_gradient[3], rtol=1e-12, atol=1e-12)
