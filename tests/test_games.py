"""Facts about the four game definitions: shapes, physics by hand, closed-form controls, symmetry, numpy = torch."""

import itertools
import math

import numpy as np
import pytest
import torch

from hjgames_env.games import (
    GAMES, Intersection, clip_control, collided, control_dim, control_hamiltonian, game_from_parameters, game_parameters, hamiltonian,
    make_game, running_cost, sample_states, sigmoid, state_dim, step, swap_players,
)
from hjgames_env.games.core import clipped_exp_times, reversed_axes

ALL_GAMES = sorted(GAMES)


@pytest.fixture(params=ALL_GAMES)
def game(request):
    return make_game(request.param)


def test_shapes(game):
    n, m = state_dim(game), control_dim(game)
    x = sample_states(game, "gt", 7, 0)
    u = np.zeros((7, 2, m))
    p = np.ones((7, 2, n))
    assert x.shape == (7, n)
    assert game.dynamics(x, u).shape == (7, n)
    assert running_cost(game, x, u).shape == (7, 2)
    assert game.terminal_cost(x).shape == (7, 2)
    assert game.constraint(x).shape == (7, 2)
    assert game.collision_margin(x).shape == (7,)
    assert game.optimal_control(x, p).shape == (7, 2, m)
    assert hamiltonian(game, x, p, u).shape == (7, 2)


def test_samples_lie_in_their_domain(game):
    for domain, box in game.domains.items():
        for method in ("uniform", "lhs"):
            assert box.contains(sample_states(game, domain, 50, 1, method)).all()


def test_optimal_control_minimises_hamiltonian_by_brute_force(game):
    """Closed-form u_i* equals argmin of H_i over a fine control grid (other player's control held fixed)."""
    rng = np.random.default_rng(0)
    n, m = state_dim(game), control_dim(game)
    low, high = np.array(game.control_low), np.array(game.control_high)
    points = 61 if m <= 2 else 21
    axes = [np.linspace(lo, hi, points) for lo, hi in zip(low, high)]
    grid = np.array(list(itertools.product(*axes)))  # (G, m)
    for _ in range(20):
        x = sample_states(game, "hj", 1, rng)[0]
        costate = rng.normal(scale=rng.choice([1.0, 30.0, 300.0]), size=(2, n))
        optimum = game.optimal_control(x, costate)
        for player in range(2):
            candidates = np.repeat(optimum[None], len(grid), axis=0)
            candidates[:, player] = grid
            states = np.broadcast_to(x, (len(grid), n))
            values = hamiltonian(game, states, np.broadcast_to(costate, (len(grid), 2, n)), candidates)[:, player]
            best = hamiltonian(game, x, costate, optimum)[player]
            assert best <= values.min() + 1e-9 * max(1.0, abs(values.min()))
            spacing = (high - low) / (points - 1)
            assert np.all(np.abs(grid[values.argmin()] - optimum[player]) <= spacing + 1e-12)


def test_control_hamiltonian_is_the_hamiltonian_less_the_penalty(game):
    """control cost + p . f = H_i - penalty_i(x), for every game, in numpy and torch."""
    rng = np.random.default_rng(1)
    n, m = state_dim(game), control_dim(game)
    x = sample_states(game, "hj", 9, rng)
    low, high = np.array(game.control_low), np.array(game.control_high)
    u = low + (high - low) * rng.random((9, 2, m))
    p = rng.normal(scale=30.0, size=(9, 2, n))
    expected = hamiltonian(game, x, p, u) - game.penalty(x)
    np.testing.assert_allclose(control_hamiltonian(game, x, p, u), expected, rtol=1e-9, atol=1e-6)
    as_torch = [torch.as_tensor(array) for array in (x, p, u)]
    np.testing.assert_allclose(control_hamiltonian(game, *as_torch).numpy(), expected, rtol=1e-9, atol=1e-6)


def test_zero_control_keeps_velocity_constant():
    game = make_game("intersection")
    x = np.array([20.0, 18.0, 17.0, 22.0])
    result = step(game, x, np.zeros((2, 1)), 0.5)
    np.testing.assert_allclose(result.state, [29.0, 18.0, 28.0, 22.0])
    for name in ("narrow_road", "lane_change"):
        car_game = make_game(name)
        x = np.array([1.0, 2.0, 0.0, 20.0, 3.0, 4.0, 0.0, 19.0])
        result = step(car_game, x, np.zeros((2, 2)), 0.1)
        np.testing.assert_allclose(result.state, [3.0, 2.0, 0.0, 20.0, 4.9, 4.0, 0.0, 19.0])
    drones = make_game("two_drones")
    hover = np.array([[0.0, 0.0, 9.81]] * 2)
    x = np.array([0.0, 0.0, 0.0, 1.0, 2.0, 0.5] * 2)
    np.testing.assert_allclose(step(drones, x, hover, 0.2).state, [0.2, 0.4, 0.1, 1.0, 2.0, 0.5] * 2)


def test_constant_acceleration_step_is_exact():
    game = make_game("intersection")
    x = np.array([15.0, 20.0, 16.0, 24.0])
    u = np.array([[4.0], [-5.0]])
    result = step(game, x, u, 0.3)
    np.testing.assert_allclose(result.state, [15 + 6 + 0.18, 21.2, 16 + 7.2 - 0.225, 22.5])
    # running cost: effort u^2 dt, no penalty far from the box
    np.testing.assert_allclose(result.cost, [16 * 0.3, 25 * 0.3], rtol=1e-6)


def test_intersection_collision_box_by_hand():
    game = make_game("intersection")
    assert collided(game, np.array([36.0, 18.0, 37.0, 18.0]))
    assert collided(game, np.array([34.3, 18.0, 38.7, 18.0]))
    assert not collided(game, np.array([34.0, 18.0, 36.0, 18.0]))
    assert not collided(game, np.array([36.0, 18.0, 39.0, 18.0]))
    # non-aggressive player 2 sees a larger box for itself: penalty rises before the physical box
    mixed = make_game("intersection", types=("a", "na"))
    x = np.array([36.0, 18.0, 32.0, 18.0])
    penalty = mixed.penalty(x)
    assert penalty[1] > 0.5 * mixed.penalty_weight and penalty[0] < 1e-3 * mixed.penalty_weight
    assert mixed.constraint(x)[1] > 0 > mixed.constraint(x)[0]


def test_step_detects_a_collision_between_steps():
    """Car 1 enters the box at 6 ms while car 2 leaves it at 10 ms: only the in-step samples see the overlap."""
    game = make_game("intersection")
    x = np.array([34.1, 25.0, 38.5, 25.0])
    result = step(game, x, np.zeros((2, 1)), 0.02)
    assert not collided(game, x) and not collided(game, result.state)
    assert result.margin < 0


@pytest.mark.parametrize("name", ["narrow_road", "two_drones"])
def test_mirror_symmetry(name):
    game = make_game(name)
    x = sample_states(game, "hj", 10, 3)
    u = np.random.default_rng(3).uniform(game.control_low, game.control_high, size=(10, 2, control_dim(game)))
    np.testing.assert_allclose(game.penalty(swap_players(x)), game.penalty(x)[:, ::-1])
    np.testing.assert_allclose(game.terminal_cost(swap_players(x)), game.terminal_cost(x)[:, ::-1])
    np.testing.assert_allclose(game.dynamics(swap_players(x), u[:, ::-1]), swap_players(game.dynamics(x, u)))


@pytest.mark.parametrize("name,parameters", [("intersection", {"types": ("a", "na")}), ("lane_change", {})])
def test_swapped_game_exchanges_roles(name, parameters):
    game = make_game(name, **parameters)
    x = sample_states(game, "hj", 10, 4)
    u = np.random.default_rng(4).uniform(game.control_low, game.control_high, size=(10, 2, control_dim(game)))
    other = game.swapped()
    np.testing.assert_allclose(other.penalty(swap_players(x)), game.penalty(x)[:, ::-1])
    np.testing.assert_allclose(other.terminal_cost(swap_players(x)), game.terminal_cost(x)[:, ::-1])
    np.testing.assert_allclose(running_cost(other, swap_players(x), u[:, ::-1]), running_cost(game, x, u)[:, ::-1])
    assert other.domains["hj"].contains(swap_players(sample_states(game, "hj", 20, 5))).all()


def test_numpy_and_torch_agree(game):
    x = sample_states(game, "hj", 6, 5)
    rng = np.random.default_rng(5)
    u = rng.uniform(game.control_low, game.control_high, size=(6, 2, control_dim(game)))
    p = rng.normal(size=(6, 2, state_dim(game)))
    xt, ut, pt = (torch.tensor(a) for a in (x, u, p))
    for method, args, targs in [
        (game.dynamics, (x, u), (xt, ut)),
        (game.penalty, (x,), (xt,)),
        (game.terminal_cost, (x,), (xt,)),
        (game.constraint, (x,), (xt,)),
        (game.collision_margin, (x,), (xt,)),
        (game.optimal_control, (x, p), (xt, pt)),
    ]:
        np.testing.assert_allclose(method(*targs).numpy(), method(*args), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(step(game, xt, ut, 0.02).state.numpy(), step(game, x, u, 0.02).state, rtol=1e-12)


def far_states(game, count: int = 16) -> np.ndarray:
    """States of the hj box, then the same pushed 1,000 box widths out either way (penalty exponents far past 40)."""
    x = sample_states(game, "hj", count, 6)
    box = game.domains["hj"]
    width = np.asarray(box.high) - np.asarray(box.low)
    return np.concatenate([x, x + 1000.0 * width, x - 1000.0 * width])


@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
def test_penalty_gradient_is_finite_under_autograd(game, dtype):
    x = torch.tensor(far_states(game), dtype=dtype, requires_grad=True)
    penalty = game.penalty(x)
    penalty.sum().backward()
    assert torch.isfinite(penalty).all() and torch.isfinite(x.grad).all()


def test_penalty_has_no_overflow_far_from_the_constraint(game):
    with np.errstate(over="raise", divide="raise", invalid="raise"):  # underflow to 0 is exact enough
        penalty = game.penalty(far_states(game))
    assert np.isfinite(penalty).all() and (penalty >= 0.0).all() and (penalty <= game.penalty_weight).all()


def test_penalty_complex_step_is_its_autograd_gradient(game):
    """Im b(x + i h e_j) / h (the BVP's derivative) = d b / d x_j by torch autograd, float64."""
    x = sample_states(game, "hj", 8, 7)
    n = state_dim(game)
    shifted = x[None] + 1e-30j * np.eye(n)[:, None, :]  # (n, B, n)
    complex_step = np.moveaxis(game.penalty(shifted).imag / 1e-30, 0, -1)  # (B, 2, n)
    xt = torch.tensor(x, requires_grad=True)
    rows = [torch.autograd.grad(game.penalty(xt)[:, i].sum(), xt)[0].numpy() for i in range(2)]
    np.testing.assert_allclose(complex_step, np.stack(rows, axis=1), rtol=1e-9, atol=1e-9 * game.penalty_weight)


def test_sigmoid_is_the_logistic_function_without_overflow():
    z = np.array([-1e6, -745.0, -40.0, -3.0, 0.0, 2.5, 40.0, 1e6])
    with np.errstate(over="raise", divide="raise", invalid="raise"):  # underflow to 0 is exact enough
        values = sigmoid(z)
    expected = [1.0 / (1.0 + math.exp(min(-value, 40.0))) for value in z]
    np.testing.assert_allclose(values, expected, rtol=1e-15)
    assert values[0] < 5e-18 and values[-1] == 1.0 and values[4] == 0.5
    np.testing.assert_allclose(sigmoid(torch.tensor(z)).numpy(), values, rtol=1e-15)


def test_clipped_exp_times_is_the_clipped_exp_of_the_shifted_exponent():
    """min(exp(min(z, 40)) f, exp(40)) = exp(min(z + log f, 40)) for f >= 1, written out with math.exp; in float32
    torch the value and its autograd gradient stay finite far past the clip."""
    z = np.array([-1e4, -745.0, -60.0, -3.0, 0.0, 24.9, 25.1, 39.0, 40.0, 55.0, 1e4])
    factors = np.array([1.0, math.exp(0.5), math.exp(15.0)])
    expected = [[math.exp(min(value + math.log(factor), 40.0)) for factor in factors] for value in z]
    np.testing.assert_allclose(clipped_exp_times(z[:, None], factors), expected, rtol=1e-14, atol=1e-300)
    tensor = torch.tensor(z[:, None], dtype=torch.float32, requires_grad=True)
    result = clipped_exp_times(tensor, torch.tensor(factors, dtype=torch.float32))
    result.sum().backward()
    assert torch.isfinite(result).all() and torch.isfinite(tensor.grad).all()
    np.testing.assert_allclose(result.detach().numpy(), expected, rtol=1e-6, atol=1e-37)
    assert (tensor.grad[z > 40.0] == 0).all()  # flat past the clip, as clipped_exp


def test_reversed_axes_is_a_c_ordered_transpose_in_numpy_and_torch():
    x = np.arange(24.0).reshape(2, 3, 4)[..., ::2]
    for array in (x, torch.tensor(x)):
        result = reversed_axes(array)
        assert tuple(result.shape) == (2, 3, 2)
        np.testing.assert_array_equal(np.asarray(result), x.T)
        assert result.flags["C_CONTIGUOUS"] if isinstance(result, np.ndarray) else result.is_contiguous()
    np.testing.assert_array_equal(reversed_axes(reversed_axes(x)), x)


@pytest.mark.parametrize("types", [("a", "a"), ("a", "na"), ("na", "a"), ("na", "na")])
def test_intersection_penalty_is_the_product_of_soft_boxes(types):
    """b_i = b sigma(d_i, theta) sigma(d_j, theta'), sigma(d) = S(gamma (d - lower)) S(gamma (upper - d)) with the
    logistic S written out here, each player with its penalty_factors."""
    game = make_game("intersection", types=types)
    x = np.concatenate([sample_states(game, "hj", 200, 3), [[35.0, 18.0, 36.0, 18.0], [33.0, 18.0, 38.9, 18.0]]])
    logistic = np.vectorize(lambda z: 1.0 / (1.0 + math.exp(-z)) if z > -700 else 0.0)
    upper = game.box_edges(1.0)[1]

    def soft_box(d, theta):
        return logistic(game.penalty_slope * (d - game.box_edges(theta)[0])) * logistic(game.penalty_slope * (upper - d))

    (first_d1, first_d2), (second_d1, second_d2) = game.penalty_factors
    d1, d2 = x[:, 0], x[:, 2]
    expected = game.penalty_weight * np.stack([soft_box(d1, first_d1) * soft_box(d2, first_d2),
                                               soft_box(d2, second_d2) * soft_box(d1, second_d1)], axis=-1)
    assert expected.max() > 0.5 * game.penalty_weight  # some states are inside the box
    np.testing.assert_allclose(game.penalty(x), expected, rtol=1e-12, atol=1e-12 * game.penalty_weight)


def test_swapped_classes_are_the_classes_of_the_players_exchanged_game(game):
    """interaction_class of the swapped game on the swapped trajectories = swapped_classes[interaction_class]."""
    rng = np.random.default_rng(8)
    times = np.linspace(0.0, game.horizon, 21)
    start = sample_states(game, "gt", 64, 8)
    controls = rng.uniform(game.control_low, game.control_high, size=(64, 2, control_dim(game)))
    path = [start]
    for _ in times[1:]:
        path.append(step(game, path[-1], controls, times[1]).state)
    trajectories = np.stack(path, axis=1)  # (64, K, n)
    classes = game.interaction_class(times, trajectories)
    assert len(set(classes.tolist())) == len(game.interaction_classes)  # both classes occur
    swapped = game.swapped().interaction_class(times, swap_players(trajectories))
    np.testing.assert_array_equal(swapped, np.asarray(game.swapped_classes)[classes])


def test_parameters_round_trip(game):
    assert game_from_parameters(game_parameters(game)) == game


def test_bad_parameters_raise():
    with pytest.raises(ValueError, match="types"):
        Intersection(types=("a", "aggressive"))
    with pytest.raises(ValueError, match="unknown game"):
        make_game("racetrack")
    with pytest.raises(ValueError, match="bad parameters"):
        make_game("narrow_road", types=("a", "a"))


def test_clip_control(game):
    u = np.full((3, 2, control_dim(game)), 1e6)
    np.testing.assert_array_equal(clip_control(game, u), np.broadcast_to(game.control_high, u.shape))


def test_clip_control_keeps_the_dtype_and_agrees_with_torch(game):
    u = np.random.default_rng(0).normal(scale=20.0, size=(5, 2, control_dim(game)))
    clipped = clip_control(game, u.astype(np.float32))
    assert clipped.dtype == np.float32
    np.testing.assert_array_equal(clip_control(game, u), clip_control(game, torch.as_tensor(u)).numpy())
    np.testing.assert_array_equal(clipped, np.clip(u.astype(np.float32), np.float32(game.control_low),
                                                   np.float32(game.control_high)))


def test_shared_penalty_boxes_are_the_authors_single_term_for_both_players():
    """penalty_boxes="shared": l_i = u_i^2 + b sigma(d_1, theta_1) sigma(d_2, theta_2) for both players (authors'
    code); "paper" (default): b sigma(d_i, theta_i) sigma(d_j, 1). Checked against the logistic formula by hand."""
    from scipy.special import expit

    paper, shared = (Intersection(types=("a", "na"), penalty_boxes=form) for form in ("paper", "shared"))
    rng = np.random.default_rng(0)
    x = np.stack([rng.uniform(30, 40, 50), rng.uniform(15, 25, 50), rng.uniform(30, 40, 50), rng.uniform(15, 25, 50)], 1)
    R, W, L, b, gamma = 70.0, 1.5, 3.0, 1e4, 5.0

    def sigma(d, theta):
        return expit(gamma * (d - R / 2 + theta * W / 2)) * expit(-gamma * (d - (R + W) / 2 - L))

    both = b * sigma(x[:, 0], 1.0) * sigma(x[:, 2], 5.0)
    np.testing.assert_allclose(shared.penalty(x), np.stack([both, both], 1), rtol=1e-10, atol=1e-8)
    np.testing.assert_allclose(paper.penalty(x), np.stack([b * sigma(x[:, 0], 1.0) * sigma(x[:, 2], 1.0),
                                                           b * sigma(x[:, 2], 5.0) * sigma(x[:, 0], 1.0)], 1),
                               rtol=1e-10, atol=1e-8)
    assert np.all(shared.constraint(x)[:, 0] == shared.constraint(x)[:, 1])
    assert shared.swapped().penalty_boxes == "shared"
    with pytest.raises(ValueError, match="penalty_boxes"):
        Intersection(penalty_boxes="other")


def test_stored_game_descriptions_without_new_parameters_take_their_defaults():
    from hjgames_env.games import canonical_parameters, game_parameters

    description = game_parameters(Intersection(types=("a", "na")))
    del description["penalty_boxes"]  # as written before the parameter existed
    assert canonical_parameters(description) == game_parameters(Intersection(types=("a", "na")))
