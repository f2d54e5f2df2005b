"""Loss functions: exact LQ values have zero HJI / epigraphical residual, zero boundary and supervised loss."""

import math

import numpy as np
import pytest
import torch

from scalar_lq import ExactValue, ScalarLQ, exact_dataset
from training.learning import losses
from training.learning.methods.common import SupervisedPoints


@pytest.fixture
def game():
    return ScalarLQ()


def samples(game, count=256, seed=0):
    generator = torch.Generator().manual_seed(seed)
    time_to_go = torch.rand(count, generator=generator, dtype=torch.float64) * game.horizon
    state = (torch.rand(count, 2, generator=generator, dtype=torch.float64) - 0.5) * 4
    return time_to_go, state


def test_exact_lq_value_has_zero_hji_residual(game):
    residual = losses.hji_residual(game, ExactValue(game), *samples(game))
    assert residual.shape == (256, 2)
    assert residual.abs().max() < 1e-10


def test_time_reversed_value_has_large_residual(game):
    """Sign check: the same Riccati solution run the wrong way in tau violates dV/dtau = H."""
    residual = losses.hji_residual(game, ExactValue(game, sign=-1.0), *samples(game))
    assert residual.abs().mean() > 0.1


def test_exact_value_meets_boundary_and_supervised_targets(game):
    _, state = samples(game)
    assert losses.boundary_loss(game, ExactValue(game), state, "l1") < 1e-12
    assert losses.boundary_loss(game, ExactValue(game), state, "l2") < 1e-12
    points = SupervisedPoints(exact_dataset(game), game)
    batch = [tensor.double() for tensor in points.sample(128, torch.Generator().manual_seed(1))]
    terms = losses.supervised_losses(ExactValue(game), *batch)
    assert terms["value"] < 1e-6 and terms["costate"] < 1e-6


def test_exact_augmented_value_has_zero_epigraph_residual():
    """With c = -1 (never violated) and no soft penalty the augmented value is max(-1, V - z): A = -1, B = V."""
    game = ScalarLQ(state_weight=0.0)
    time_to_go, state = samples(game)
    a = lambda tau, x: -torch.ones(x.shape[0], 2, dtype=x.dtype) + 0 * x.sum() + 0 * tau.sum()  # noqa: E731
    levels = torch.rand(state.shape[0], 2, dtype=torch.float64, generator=torch.Generator().manual_seed(2)) * 6 - 2
    residual = losses.epigraph_residual(game, a, ExactValue(game), time_to_go, state, levels)
    assert residual.abs().max() < 1e-10
    assert losses.epigraph_boundary_loss(game, a, ExactValue(game), state) < 1e-12
    wrong = losses.epigraph_residual(game, a, ExactValue(game, sign=-1.0), time_to_go, state, levels)
    assert wrong.abs().mean() > 0.05


def test_reduce_norms_and_bad_norm():
    r = torch.tensor([1.0, -3.0])
    assert losses.reduce(r, "l1") == 2.0 and losses.reduce(r, "l2") == 5.0
    with pytest.raises(ValueError, match="norm"):
        losses.reduce(r, "l3")


def test_lq_dataset_is_consistent(game):
    """The helper's trajectories follow the closed loop (value decreases like the LQ cost-to-go)."""
    data = exact_dataset(game)
    assert np.allclose(data.costate[..., 0, 0], 2 * data.value[..., 0] / data.x[..., 0])
    assert math.isclose(np.tanh(math.atanh(0.5)), 0.5)


def test_costate_normalisation_weighs_each_component_by_its_spread(game):
    points = SupervisedPoints(exact_dataset(game), game)
    assert points.costate_scale("none") is None
    scale = points.costate_scale("std")
    assert scale.shape == points.costate.shape[1:]
    spread = points.costate.std(0)  # components that never vary are floored at 1e-3 x the largest spread
    torch.testing.assert_close(scale, 1.0 / torch.clamp(spread, min=1e-3 * float(spread.max())))
    time_to_go, state, value, costate = [t.double() for t in points.sample(64, torch.Generator().manual_seed(2))]
    shifted = costate + 0.5  # a known costate error of 0.5 in every component
    plain = losses.supervised_losses(ExactValue(game), time_to_go, state, value, shifted)["costate"]
    weighted = losses.supervised_losses(ExactValue(game), time_to_go, state, value, shifted, scale.double())["costate"]
    n = costate.shape[-1]
    assert math.isclose(float(plain), 0.5 * math.sqrt(n), rel_tol=1e-6)
    expected = 0.5 * torch.linalg.vector_norm(scale.double(), dim=-1).mean()
    assert math.isclose(float(weighted), float(expected), rel_tol=1e-6)
    with pytest.raises(ValueError, match="costate_normalisation"):
        points.costate_scale("whiten")


def test_relative_costate_error_counts_large_costates_by_their_relative_error(game):
    """Reference 10: a target of norm under 10 counts its plain error, one near 100 its error / (norm / 10)."""
    points = SupervisedPoints(exact_dataset(game), game)
    time_to_go, state, value, costate = [t.double() for t in points.sample(2, torch.Generator().manual_seed(2))]
    n = costate.shape[-1]
    network = ConstantCostate(torch.zeros(2, 2, n, dtype=torch.float64))
    target = torch.full((2, 2, n), -0.5, dtype=torch.float64)
    target[0, :, 0], target[1, :, 0] = 1.0, 100.0  # the network's costate is 0: the error is the target itself
    errors = torch.linalg.vector_norm(network.costate - target, dim=-1)  # (2, 2)
    plain = losses.supervised_losses(network, time_to_go, state, value, target)["costate"]
    relative = losses.supervised_losses(network, time_to_go, state, value, target,
                                        costate_reference=10.0)["costate"]
    assert math.isclose(float(plain), float(errors.mean()), rel_tol=1e-9)
    norms = torch.linalg.vector_norm(target, dim=-1)
    assert float(norms[0].max()) < 10.0 < float(norms[1].min())  # first point absolute, second relative
    expected = (2 * float(norms[0, 0]) + 2 * 10.0) / 4  # ||t|| / (||t|| / 10) = 10 for the large target
    assert math.isclose(float(relative), float(expected), rel_tol=1e-9)
    assert points.costate_scale("relative") is None


def test_costate_options_pass_the_reference_only_for_relative(game):
    import dataclasses

    from training.learning.settings import SupervisedSettings

    points = SupervisedPoints(exact_dataset(game), game)
    settings = SupervisedSettings.tiny()
    assert points.costate_options(settings) == {"costate_scale": None, "costate_reference": None}
    relative = dataclasses.replace(settings, costate_normalisation="relative", costate_reference=7.0)
    assert points.costate_options(relative) == {"costate_scale": None, "costate_reference": 7.0}
    with pytest.raises(ValueError, match="costate_reference"):
        points.costate_options(dataclasses.replace(relative, costate_reference=0.0))


class ConstantCostate(torch.nn.Module):
    """dV/dx = a fixed costate (B, 2, n) through V = sum_k costate_k x_k (values irrelevant here)."""

    def __init__(self, costate):
        super().__init__()
        self.costate = costate

    def forward(self, time_to_go, state):
        return (self.costate * state[:, None, :]).sum(-1) + 0 * time_to_go[:, None]


class AutogradOnly(torch.nn.Module):
    """A ValueNetwork hidden behind a plain module: the losses then take autograd's path (the reference)."""

    def __init__(self, network):
        super().__init__()
        self.network = network

    def forward(self, time_to_go, state):
        return self.network(time_to_go, state)


@pytest.mark.parametrize("name", ["intersection", "two_drones"])
def test_explicit_paths_equal_autograd_for_residuals_and_their_gradients(name):
    """HJI and epigraph residuals from ValueNetwork.derivatives equal autograd's, parameter gradients included."""
    from controllers import ValueNetwork
    from hjgames_env.games import make_game, sample_states

    torch.manual_seed(6)
    game = make_game(name)
    a, b = ValueNetwork(game, hidden=(16, 16)).double(), ValueNetwork(game, hidden=(16, 16)).double()
    rng = np.random.default_rng(1)
    state = torch.as_tensor(sample_states(game, "hj", 40, rng))
    time_to_go = torch.as_tensor(rng.uniform(0, game.horizon, 40))
    level = torch.as_tensor(rng.uniform(-50, 50, (40, 2)))
    a_side = (a(time_to_go, state) >= b(time_to_go, state) - level).double().mean()
    assert 0.1 < a_side < 0.9  # both branches of max(A, B - z) are exercised
    cases = [(lambda f: losses.hji_residual(game, f(a), time_to_go, state), [a]),
             (lambda f: losses.epigraph_residual(game, f(a), f(b), time_to_go, state, level), [a, b])]
    for residual_of, networks in cases:
        results = []
        for wrap in (lambda network: network, AutogradOnly):
            for network in networks:
                network.zero_grad()
            residual = residual_of(wrap)
            residual.abs().mean().backward()
            gradients = [torch.zeros_like(p) if p.grad is None else p.grad.clone()
                         for network in networks for p in network.parameters()]
            results.append((residual.detach(), gradients))
        (explicit, explicit_gradients), (reference, reference_gradients) = results
        torch.testing.assert_close(explicit, reference, rtol=1e-9, atol=1e-9)
        for ours, theirs in zip(explicit_gradients, reference_gradients):
            torch.testing.assert_close(ours, theirs, rtol=1e-8, atol=1e-10)


def test_autograd_derivatives_without_graph_are_detached():
    """derivatives(create_graph=False) on a plain module: both players' gradients, nothing left attached."""
    from controllers import ValueNetwork
    from hjgames_env.games import make_game, sample_states

    game = make_game("intersection")
    module = AutogradOnly(ValueNetwork(game, hidden=(8,)))
    state = torch.as_tensor(sample_states(game, "hj", 5, np.random.default_rng(0)), dtype=torch.float32)
    result = losses.derivatives(module, torch.ones(5), state, create_graph=False)
    assert all(not part.requires_grad for part in result) and result.costate.shape == (5, 2, 4)


def test_empty_collocation_domain_names_are_refused():
    from hjgames_env.games import make_game
    from training.learning.methods.common import sample_states as sample_training_states

    for domain in ("", "hj+", "+xp"):
        with pytest.raises(ValueError, match="empty domain name"):
            sample_training_states(make_game("intersection"), 4, torch.Generator(), domain)
