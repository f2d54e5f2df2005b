"""ValueNetwork facts: physical-unit costates, player structures, terminal form, fast path = autograd, checkpoints."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
import torch

from controllers import FastValueFunction, ValueNetwork, checkpoint
from hjgames_env.games import make_game, sample_states, swap_players

GAMES = [("intersection", {}), ("intersection", {"types": ("a", "na")}), ("narrow_road", {}),
         ("lane_change", {}), ("two_drones", {})]
ACTIVATIONS = ["tanh", "relu", "sin", "gelu"]


def structures(game):
    return ["shared", "player_input", "joint"] if game.symmetric else ["player_input", "joint"]


def inputs(game, count=6, seed=0):
    rng = np.random.default_rng(seed)
    state = sample_states(game, "hj", count, rng, "uniform")
    return rng.uniform(0.0, game.horizon, count), state


def perturb_adaptive(network):
    with torch.no_grad():
        for activation in network.mlp.activations:
            if activation.adaptive:
                activation.slope.fill_(0.13)


@pytest.mark.parametrize("name,parameters", GAMES)
def test_costate_is_physical_gradient(name, parameters):
    """Autograd costate equals central finite differences of the values in physical units."""
    torch.manual_seed(0)
    game = make_game(name, **parameters)
    for structure in structures(game):
        network = ValueNetwork(game, structure=structure, value_scale=3.0).double()
        time_to_go, state = map(torch.as_tensor, inputs(game))
        _, costate = network.value_and_costate_torch(time_to_go, state)
        step = 1e-6 * torch.as_tensor(game.domains["hj"].half_width)
        for j in range(state.shape[1]):
            shift = torch.zeros_like(state)
            shift[:, j] = step[j]
            difference = (network(time_to_go, state + shift) - network(time_to_go, state - shift)) / (2 * step[j])
            torch.testing.assert_close(costate[:, :, j], difference, rtol=1e-5, atol=1e-7)


@pytest.mark.parametrize("name,parameters", [g for g in GAMES if make_game(g[0], **g[1]).symmetric])
def test_shared_network_is_ego_first(name, parameters):
    """Shared structure: V_2(x) = V_1(swap_players(x)) for symmetric games."""
    game = make_game(name, **parameters)
    network = ValueNetwork(game, structure="shared").double()
    time_to_go, state = map(torch.as_tensor, inputs(game))
    values = network(time_to_go, state)
    swapped = network(time_to_go, swap_players(state))
    torch.testing.assert_close(values, swapped.flip(-1))


def test_shared_needs_symmetric_game():
    with pytest.raises(ValueError, match="symmetric"):
        ValueNetwork(make_game("lane_change"), structure="shared")
    with pytest.raises(ValueError, match="activation"):
        ValueNetwork(make_game("intersection"), activation="swish")
    with pytest.raises(ValueError, match="structure"):
        ValueNetwork(make_game("intersection"), structure="both")


@pytest.mark.parametrize("name,parameters", GAMES)
def test_terminal_form_meets_terminal_condition(name, parameters):
    """terminal_form: V(tau = 0, x) = g(x) exactly whatever the weights."""
    game = make_game(name, **parameters)
    network = ValueNetwork(game, terminal_form=True, value_scale=50.0).double()
    _, state = inputs(game)
    state = torch.as_tensor(state)
    torch.testing.assert_close(network(torch.zeros(len(state), dtype=torch.float64), state),
                               game.terminal_cost(state))


def test_costate_graph_reaches_parameters():
    """create_graph=True: a costate loss back-propagates into the weights."""
    game = make_game("intersection")
    network = ValueNetwork(game)
    time_to_go, state = map(lambda a: torch.as_tensor(a, dtype=torch.float32), inputs(game))
    _, costate = network.value_and_costate_torch(time_to_go, state, create_graph=True)
    costate.abs().sum().backward()
    assert network.mlp.layers[0].weight.grad.abs().sum() > 0


@pytest.mark.parametrize("name,parameters", GAMES)
@pytest.mark.parametrize("activation", ACTIVATIONS)
def test_fast_path_equals_autograd(name, parameters, activation):
    """Hand-derived values and costates (batched torch and batch-1 numpy) equal autograd's."""
    torch.manual_seed(1)
    game = make_game(name, **parameters)
    for structure in structures(game):
        for terminal_form in (False, True):
            network = ValueNetwork(game, activation=activation, adaptive=activation != "relu",
                                   structure=structure, terminal_form=terminal_form, value_scale=7.0).double()
            perturb_adaptive(network)
            time_to_go, state = inputs(game)
            values, costate = network.value_and_costate_torch(torch.as_tensor(time_to_go), torch.as_tensor(state))
            fast = FastValueFunction(network, dtype=torch.float64)
            fast_values, fast_costate = fast.value_and_costate(time_to_go, state)
            np.testing.assert_allclose(fast_values, values.numpy(), rtol=1e-10, atol=1e-9)
            np.testing.assert_allclose(fast_costate, costate.numpy(), rtol=1e-7, atol=1e-7)
            np.testing.assert_allclose(fast.costate_single(time_to_go[0], state[0]), costate[0].numpy(),
                                       rtol=1e-7, atol=1e-7)


def test_fast_path_float32_chunks():
    """The float32 batched path, split into chunks, agrees with float64 autograd to float32 accuracy."""
    game = make_game("intersection")
    network = ValueNetwork(game)
    time_to_go, state = inputs(game, count=5000)
    fast = FastValueFunction(network)
    fast.chunk = 777
    _, costate = fast.value_and_costate(time_to_go, state)
    _, reference = network.double().value_and_costate_torch(torch.as_tensor(time_to_go), torch.as_tensor(state))
    np.testing.assert_allclose(costate, reference.numpy(), rtol=1e-4, atol=1e-5)


def test_fast_path_threads_give_identical_results_and_restore_torch_threads():
    """Chunks shared by 1 or 3 threads give the same numbers; torch's own thread setting is left as it was."""
    game = make_game("two_drones")
    network = ValueNetwork(game)
    time_to_go, state = inputs(game, count=3000)
    single, pooled = FastValueFunction(network, threads=1), FastValueFunction(network, threads=3)
    single.chunk = pooled.chunk = 256
    before = torch.get_num_threads()
    for first, second in zip(single.value_and_costate(time_to_go, state), pooled.value_and_costate(time_to_go, state)):
        np.testing.assert_array_equal(first, second)
    assert torch.get_num_threads() == before
    copied = pickle.loads(pickle.dumps(pooled))  # after its pool started: the pool is not pickled
    np.testing.assert_array_equal(copied.value_and_costate(time_to_go, state)[1],
                                  single.value_and_costate(time_to_go, state)[1])
    with pytest.raises(ValueError, match="threads"):
        FastValueFunction(network, threads=0)


@pytest.mark.parametrize("name,parameters", [GAMES[0], GAMES[-1]])
def test_fast_controls_in_chunks_equal_the_optimal_control_of_the_costates(name, parameters):
    """FastValueFunction.controls (controls computed inside threaded chunks) = game.optimal_control(x, p)."""
    game = make_game(name, **parameters)
    network = ValueNetwork(game, value_scale=30.0, terminal_form=True)
    time_to_go, state = inputs(game, count=2500)
    fast = FastValueFunction(network, threads=2)
    fast.chunk = 300
    _, costate = fast.value_and_costate(time_to_go, state)
    controls = fast.controls(time_to_go, state)
    np.testing.assert_allclose(controls, game.optimal_control(state, costate), rtol=1e-12, atol=1e-12)
    assert controls.dtype == np.float64 and np.all(controls >= np.asarray(game.control_low))


def test_checkpoint_round_trip(tmp_path):
    game = make_game("lane_change")
    network = ValueNetwork(game, hidden=(16, 8), activation="sin", adaptive=True, terminal_form=True,
                           value_scale=20.0)
    perturb_adaptive(network)
    metadata = {"method": "sl", "settings": {"lr": 1e-3}, "wall_s": np.float64(1.5), "data": "x/y"}
    path = checkpoint.save(tmp_path / "model.pt", network, metadata)
    loaded, stored = checkpoint.load(path, game=game)
    assert stored == {"method": "sl", "settings": {"lr": 0.001}, "wall_s": 1.5, "data": "x/y"}
    assert loaded.architecture == network.architecture
    time_to_go, state = map(lambda a: torch.as_tensor(a, dtype=torch.float32), inputs(game))
    torch.testing.assert_close(loaded(time_to_go, state), network(time_to_go, state))
    assert not list(tmp_path.glob(".*tmp"))  # atomic write leaves no temporary file


def test_checkpoint_mismatches(tmp_path):
    network = ValueNetwork(make_game("intersection", types=("a", "na")), hidden=(8,))
    path = checkpoint.save(tmp_path / "model.pt", network, {})
    with pytest.raises(ValueError, match="types"):
        checkpoint.load(path, game=make_game("intersection", types=("a", "a")))
    with pytest.raises(ValueError, match="another game"):
        checkpoint.load(path, game=make_game("narrow_road"))
    with pytest.raises(ValueError, match="horizon"):
        checkpoint.load(path, game=make_game("intersection", types=("a", "na"), horizon=4.0))
    truncated = tmp_path / "truncated.pt"
    truncated.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    with pytest.raises(ValueError, match="corrupted or truncated"):
        checkpoint.load(truncated)
    garbage = tmp_path / "garbage.pt"
    garbage.write_bytes(b"not a checkpoint at all")
    with pytest.raises(ValueError, match="corrupted or truncated"):
        checkpoint.load(garbage)
    payload = torch.load(path, weights_only=True)
    for key in ("game", "state_dict", "metadata"):
        partial = {k: v for k, v in payload.items() if k != key}
        torch.save(partial, tmp_path / "partial.pt")
        with pytest.raises(ValueError, match=f"lacks the keys \\['{key}'\\]"):
            checkpoint.load(tmp_path / "partial.pt")
    torch.save({**payload, "format": "other/1"}, tmp_path / "other.pt")
    with pytest.raises(ValueError, match="not an hjgames"):
        checkpoint.load(tmp_path / "other.pt")
    torch.save({**payload, "state_dict": {}}, tmp_path / "empty.pt")
    with pytest.raises(ValueError, match="weights do not fit"):
        checkpoint.load(tmp_path / "empty.pt")
    with pytest.raises(ValueError, match="not plain data"):
        checkpoint.save(tmp_path / "bad.pt", network, {"object": object()})
    with pytest.raises(FileNotFoundError):
        checkpoint.load(tmp_path / "missing.pt")


@pytest.mark.parametrize("activation,adaptive", [("tanh", False), ("tanh", True), ("sin", False)])
def test_input_frequency_scales_the_first_layer_and_survives_fast_path_and_checkpoint(activation, adaptive,
                                                                                     tmp_path):
    """phi(w0 (W z + b)) in the first layer only: equal to w0 x the first layer's weights at w0 = 1."""
    game = make_game("lane_change")
    torch.manual_seed(3)
    plain = ValueNetwork(game, activation=activation, adaptive=adaptive).double()
    torch.manual_seed(3)
    scaled = ValueNetwork(game, activation=activation, adaptive=adaptive, input_frequency=4.0).double()
    with torch.no_grad():
        plain.mlp.layers[0].weight.mul_(4.0)
        plain.mlp.layers[0].bias.mul_(4.0)
    time_to_go, state = map(torch.as_tensor, inputs(game))
    torch.testing.assert_close(scaled(time_to_go, state), plain(time_to_go, state))
    values, costate = scaled.value_and_costate_torch(time_to_go, state)
    fast_values, fast_costate = FastValueFunction(scaled, dtype=torch.float64).value_and_costate(*inputs(game))
    np.testing.assert_allclose(fast_values, values.numpy(), rtol=1e-10, atol=1e-9)
    np.testing.assert_allclose(fast_costate, costate.numpy(), rtol=1e-7, atol=1e-7)
    loaded, _ = checkpoint.load(checkpoint.save(tmp_path / "m.pt", scaled.float(), {}), game=game)
    assert loaded.architecture["input_frequency"] == 4.0
    with pytest.raises(ValueError, match="input_frequency"):
        ValueNetwork(game, input_frequency=0.0)


def autograd_derivatives(network, time_to_go, state):
    """V, dV/dtau, dV/dx by autograd with the graph kept (the reference for ValueNetwork.derivatives)."""
    time_to_go = time_to_go.clone().requires_grad_(True)
    state = state.clone().requires_grad_(True)
    values = network(time_to_go, state)
    parts = [torch.autograd.grad(values[:, i].sum(), (time_to_go, state), create_graph=True) for i in (0, 1)]
    return values, torch.stack([p[0] for p in parts], -1), torch.stack([p[1] for p in parts], -2)


@pytest.mark.parametrize("name,parameters", GAMES)
@pytest.mark.parametrize("activation", ACTIVATIONS)
def test_explicit_derivatives_equal_autograd_with_parameter_gradients(name, parameters, activation):
    """ValueNetwork.derivatives (explicit chain rule, one graph) = autograd's values, dV/dtau and dV/dx, and a loss
    on them has the same parameter gradients (what training uses): every structure, terminal form, adaptive
    slopes, an input frequency."""
    torch.manual_seed(2)
    game = make_game(name, **parameters)
    for structure in structures(game):
        for terminal_form in (False, True):
            network = ValueNetwork(game, hidden=(24, 16), activation=activation, adaptive=activation != "relu",
                                   structure=structure, terminal_form=terminal_form, value_scale=7.0,
                                   input_frequency=1.5 if activation == "tanh" else 1.0).double()
            perturb_adaptive(network)
            time_to_go, state = (torch.as_tensor(a) for a in inputs(game, count=9, seed=3))
            explicit = network.derivatives(time_to_go, state)
            reference = autograd_derivatives(network, time_to_go, state)
            for ours, theirs in zip(explicit, reference):
                np.testing.assert_allclose(ours.detach().numpy(), theirs.detach().numpy(), rtol=1e-9, atol=1e-9)
            gradients = []
            for derivatives in (explicit, reference):
                network.zero_grad()
                values, time_derivative, costate = derivatives
                (values.abs().mean() + (time_derivative ** 2).mean() + costate.abs().sum(-1).mean()).backward()
                gradients.append([parameter.grad.clone() for parameter in network.parameters()])
            for ours, theirs in zip(*gradients):
                np.testing.assert_allclose(ours.numpy(), theirs.numpy(), rtol=1e-8, atol=1e-10)


def test_explicit_derivatives_train_adaptive_slopes_in_float32_at_initialisation():
    """float32, slopes at their initial 1 / n (scale exactly 1.0): the slopes still get autograd's gradients."""
    torch.manual_seed(4)
    game = make_game("intersection")
    network = ValueNetwork(game, hidden=(16, 16), adaptive=True, input_frequency=1.0)
    assert all(float(activation.scale()) == 1.0 for activation in network.mlp.activations)
    time_to_go, state = (torch.as_tensor(a, dtype=torch.float32) for a in inputs(game, count=7, seed=4))
    gradients = []
    for derivatives in (network.derivatives(time_to_go, state), autograd_derivatives(network, time_to_go, state)):
        network.zero_grad()
        (derivatives[0].abs().mean() + derivatives[2].abs().mean()).backward()
        gradients.append([activation.slope.grad for activation in network.mlp.activations])
    for ours, theirs in zip(*gradients):
        assert ours is not None and theirs is not None
        torch.testing.assert_close(ours, theirs, rtol=1e-4, atol=1e-6)


def test_explicit_costate_is_differentiable_in_the_state_with_the_terminal_form():
    """With a state that requires grad, d(dV/dx)/dx includes the terminal cost's Hessian, as autograd's does."""
    torch.manual_seed(5)
    game = make_game("intersection")
    network = ValueNetwork(game, hidden=(16,), terminal_form=True).double()
    time_to_go, state = (torch.as_tensor(a) for a in inputs(game, count=4, seed=5))
    hessians = []
    for derivatives in (network.derivatives, lambda t, x: autograd_derivatives(network, t, x)):
        leaf = state.clone().requires_grad_(True)
        costate = derivatives(time_to_go, leaf)[2]
        hessians.append(torch.autograd.grad(costate[:, 0, 1].sum(), leaf)[0])
    torch.testing.assert_close(hessians[0], hessians[1], rtol=1e-9, atol=1e-9)
