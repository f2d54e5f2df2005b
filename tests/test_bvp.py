"""BVP solver facts: LQ closed form, costate = value gradient, value = cost integral, optimal controls, reference."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import ClassVar

import numpy as np
import pytest
from scipy.linalg import expm

from hjgames_env.games import (
    GAMES, Box, hamiltonian, make_game, namespace, running_cost, sample_states, state_dim, step,
)
from training.groundtruth.bvp import BVPSettings, guess_controls, solve_equilibrium
from training.groundtruth.bvp_system import PontryaginSystem

REFERENCE = Path(__file__).parent / "data" / "intersection_a_a_public.json"  # copy of shared/reference/


@dataclasses.dataclass(frozen=True)
class LinearQuadratic:
    """Two double integrators, l_i = r u_i^2 + q_i (d_1 - d_2)^2, g_i = s v_i^2 + s d_i^2 (no clipping active)."""

    coupling: tuple[float, float] = (0.5, 1.5)
    effort: float = 1.0
    terminal: float = 2.0
    horizon: float = 2.0
    control_low: tuple[float, ...] = (-1e6,)
    control_high: tuple[float, ...] = (1e6,)
    name: ClassVar[str] = "linear_quadratic"
    player_state_names: ClassVar[tuple[str, ...]] = ("d", "v")
    control_names: ClassVar[tuple[str, ...]] = ("acceleration",)
    symmetric: ClassVar[bool] = False

    @property
    def domains(self) -> dict[str, Box]:
        return {"gt": Box((-1.0, -1.0, -1.0, -1.0), (1.0, 1.0, 1.0, 1.0))}

    def dynamics(self, x, u):
        return namespace(x).stack([x[..., 1], u[..., 0, 0], x[..., 3], u[..., 1, 0]], axis=-1)

    def control_cost(self, u):
        return self.effort * u[..., 0] ** 2

    def penalty(self, x):
        gap = (x[..., 0] - x[..., 2]) ** 2
        return namespace(x).stack([self.coupling[0] * gap, self.coupling[1] * gap], axis=-1)

    def terminal_cost(self, x):
        return self.terminal * (x[..., 1::2] ** 2 + x[..., 0::2] ** 2)

    def constraint(self, x):
        return -1.0 + 0.0 * x[..., 0:2]

    def collision_margin(self, x):
        return 1.0 + 0.0 * x[..., 0]

    def optimal_control(self, x, costate):
        return namespace(x).stack([-costate[..., 0, 1:2], -costate[..., 1, 3:4]], axis=-2) / (2 * self.effort)

    def swapped(self):
        return self


def lq_closed_form(game: LinearQuadratic, x0: np.ndarray, times: np.ndarray):
    """Open-loop Nash of the LQ game: z = (x, p_1, p_2), z' = M z, x(0) = x0, p_i(T) = 2 S_i x(T) (transition matrix)."""
    a = np.array([[0, 1, 0, 0], [0, 0, 0, 0], [0, 0, 0, 1], [0, 0, 0, 0]], float)
    b = [np.array([0, 1, 0, 0.0]), np.array([0, 0, 0, 1.0])]
    e = np.array([1, 0, -1, 0.0])
    q = [game.coupling[i] * np.outer(e, e) for i in range(2)]
    s = [game.terminal * np.diag([1, 1, 0, 0.0]), game.terminal * np.diag([0, 0, 1, 1.0])]
    m = np.zeros((12, 12))
    m[:4, :4] = a
    for i in range(2):  # u_i = -b_i . p_i / (2 r); p_i' = -A^T p_i - 2 Q_i x
        m[:4, 4 + 4 * i : 8 + 4 * i] = -np.outer(b[i], b[i]) / (2 * game.effort)
        m[4 + 4 * i : 8 + 4 * i, :4] = -2 * q[i]
        m[4 + 4 * i : 8 + 4 * i, 4 + 4 * i : 8 + 4 * i] = -a.T
    phi = expm(m * game.horizon)
    # unknown p(0): p(T) - 2 S x(T) = 0 with z(T) = phi z(0)
    terminal = np.zeros((8, 12))
    terminal[:, 4:] = np.eye(8)
    terminal[:4, :4] = -2 * s[0]
    terminal[4:, :4] = -2 * s[1]
    lhs = terminal @ phi
    p0 = np.linalg.solve(lhs[:, 4:], -lhs[:, :4] @ x0)
    z0 = np.concatenate([x0, p0])
    step_matrix = expm(m * (times[1] - times[0]))  # uniform times from 0
    z = [z0]
    for _ in times[1:]:
        z.append(step_matrix @ z[-1])
    z = np.array(z)
    x, p = z[:, :4], z[:, 4:].reshape(-1, 2, 4)
    u = np.stack([-p[:, 0, 1], -p[:, 1, 3]], -1) / (2 * game.effort)
    rate = np.stack([game.effort * u[:, i] ** 2 + game.coupling[i] * (x[:, 0] - x[:, 2]) ** 2 for i in range(2)], -1)
    dt = times[1] - times[0]
    tail = np.cumsum(((rate[1:] + rate[:-1]) / 2 * dt)[::-1], 0)[::-1]
    value = np.concatenate([tail, np.zeros((1, 2))]) + game.terminal_cost(x[-1])
    return x, p, value


def test_a_constant_policys_guess_is_the_constant_control_guess():
    """policy_guesses of a policy holding one guess's control, on that guess's mesh, is the multi-start's own
    initial guess (rollout state, stationary costates, carried cost) for it."""
    from training.groundtruth.bvp import _initial_guess, policy_guesses, rollouts

    game = make_game("intersection", types=("a", "na"))
    x0 = sample_states(game, "gt", 1, np.random.default_rng(5))
    controls = guess_controls(game, (6,))
    rolled = rollouts(game, x0[0], controls, 16)
    system = PontryaginSystem(game, x0[0], "numpy")
    for index in (0, 7, 20):
        held = lambda time_to_go, x, u=controls[index]: np.broadcast_to(u, (len(x), *u.shape))
        ((times, guess),) = policy_guesses(game, held, x0, dt=game.horizon / 15)
        assert np.allclose(times, rolled["times"])
        assert np.allclose(guess, _initial_guess(system, rolled, controls, index), rtol=1e-9, atol=1e-9)


def test_searching_each_interaction_class_needs_a_game_that_declares_them():
    with pytest.raises(ValueError, match="declares none"):
        solve_equilibrium(LinearQuadratic(), np.array([0.7, -0.3, -0.4, 0.5]), skip_within_class=True,
                          skip_colliding=True, guess_levels=(2,))


def test_lq_game_matches_closed_form_open_loop_nash():
    game = LinearQuadratic()
    x0 = np.array([0.7, -0.3, -0.4, 0.5])
    equilibrium = solve_equilibrium(game, x0, tolerance=1e-6, coarse_tolerance=1e-4, guess_levels=(2,))
    assert equilibrium.converged, equilibrium.reason
    times = np.linspace(0.0, game.horizon, 4001)
    x, p, value = lq_closed_form(game, x0, times)
    sampled = equilibrium.sample(times)
    scale = np.abs(p).max()
    assert np.abs(sampled["x"] - x).max() < 1e-4
    assert np.abs(sampled["costate"] - p).max() < 1e-4 * scale
    assert np.abs(sampled["value"] - value).max() < 1e-4 * np.abs(value).max()


@pytest.mark.parametrize("name", sorted(GAMES))
def test_complex_step_and_torch_derivatives_agree(name):
    """The numpy complex-step right-hand side equals torch autodiff; difference Jacobian equals autodiff Jacobian."""
    game = make_game(name)
    n = state_dim(game)
    rng = np.random.default_rng(1)
    x0 = sample_states(game, "gt", 1, rng)[0]
    fast, exact = PontryaginSystem(game, x0, "numpy"), PontryaginSystem(game, x0, "torch")
    y = rng.normal(scale=3.0, size=(fast.d, 9))
    y[:n] = sample_states(game, "hj", 9, rng).T
    rhs = exact.fun(None, y)
    assert np.allclose(fast.fun(None, y), rhs, rtol=1e-10, atol=1e-10 * np.abs(rhs).max())
    jacobian = exact.fun_jac(None, y)
    assert np.abs(fast.fun_jac_differences(None, y) - jacobian).max() < 1e-4 * max(1.0, np.abs(jacobian).max())
    assert np.allclose(fast.terminal_gradient(x0), exact.terminal_gradient(x0), atol=1e-12)
    assert np.allclose(fast.terminal_hessian(x0), exact.terminal_hessian(x0), atol=1e-5)


def _reference_rows() -> list[dict]:
    return json.loads(REFERENCE.read_text())["rows"]


@pytest.fixture(scope="module")
def intersection_solution():
    row = _reference_rows()[2]
    game = make_game("intersection", types=tuple(row["types"]))
    return row, solve_equilibrium(game, row["x0"])


def _check_reference(row, equilibrium):
    assert equilibrium.converged, equilibrium.reason
    total, reference = equilibrium.value0.sum(), sum(row["J"])
    assert total <= reference * 1.005, (equilibrium.value0, row["J"])  # same equilibrium or a cheaper one
    if total > reference * 0.995:
        assert np.allclose(equilibrium.value0, row["J"], rtol=5e-3)
        assert equilibrium.collision == row["collision"]


def test_reference_equilibrium_reproduced(intersection_solution):
    _check_reference(*intersection_solution)


@pytest.mark.slow
@pytest.mark.parametrize("row_index", range(8))
def test_all_reference_equilibria(row_index):
    row = _reference_rows()[row_index]
    _check_reference(row, solve_equilibrium(make_game("intersection", types=tuple(row["types"])), row["x0"]))


def _open_loop_cost(game, x0, times, controls):
    """J_i of a rollout from x0 under fixed open-loop controls (midpoint-held, RK4 + Simpson steps)."""
    x, total = np.asarray(x0, float), np.zeros(2)
    for k, dt in enumerate(np.diff(times)):
        result = step(game, x, controls[k], float(dt))
        x, total = result.state, total + result.cost
    return total + game.terminal_cost(x)


def test_costate_at_start_is_open_loop_cost_gradient(intersection_solution):
    """lambda_i(0) = dJ_i/dx0 with both players' open-loop controls u(t) held fixed (envelope theorem).

    This is the open-loop Nash fact. It is NOT the gradient of the equilibrium value V_i(x0): moving x0 also moves
    the other player's equilibrium control, which changes J_i through p_i . df/du_j (about 40 % here; see
    test_lq_costate_differs_from_value_gradient_when_coupled).
    """
    _, equilibrium = intersection_solution
    game = equilibrium.game
    times = np.linspace(0.0, game.horizon, 751)
    midpoints = 0.5 * (times[1:] + times[:-1])
    controls = equilibrium.sample(midpoints)["control"]
    step_size = 1e-3
    gradient = np.zeros((2, 4))
    for k in range(4):
        shift = np.eye(4)[k] * step_size
        gradient[:, k] = (_open_loop_cost(game, equilibrium.x0 + shift, times, controls)
                          - _open_loop_cost(game, equilibrium.x0 - shift, times, controls)) / (2 * step_size)
    assert np.allclose(equilibrium.costate0, gradient, rtol=2e-3, atol=2e-3 * np.abs(gradient).max())


def test_lq_costate_differs_from_value_gradient_when_coupled():
    """In a coupled LQ game the open-loop Nash costate is not dV_i/dx0; uncoupled, it is (closed form both)."""
    times = np.linspace(0.0, 2.0, 4001)
    x0 = np.array([0.7, -0.3, -0.4, 0.5])
    for coupling, equal in (((0.5, 1.5), False), ((0.0, 0.0), True)):
        game = LinearQuadratic(coupling=coupling)
        gradient = np.zeros((2, 4))
        for k in range(4):
            shift = np.eye(4)[k] * 1e-4
            gradient[:, k] = (lq_closed_form(game, x0 + shift, times)[2][0]
                              - lq_closed_form(game, x0 - shift, times)[2][0]) / 2e-4
        assert np.allclose(lq_closed_form(game, x0, times)[1][0], gradient, atol=1e-5) == equal


def test_value_equals_running_cost_integral_plus_terminal(intersection_solution):
    _, equilibrium = intersection_solution
    game = equilibrium.game
    times = np.linspace(0.0, game.horizon, 6001)
    sampled = equilibrium.sample(times)
    rate = running_cost(game, sampled["x"], sampled["control"])
    weights = np.ones(len(times))
    weights[1:-1:2], weights[2:-1:2] = 4, 2
    integral = (weights[:, None] * rate).sum(0) * (times[1] - times[0]) / 3
    total = integral + game.terminal_cost(sampled["x"][-1])
    assert np.allclose(sampled["value"][0], total, rtol=2e-4)
    assert np.allclose(sampled["value"][-1], game.terminal_cost(sampled["x"][-1]), rtol=1e-9)


def test_controls_minimise_each_hamiltonian(intersection_solution):
    """Each player's control minimises its own H over a control grid (the other's control fixed)."""
    _, equilibrium = intersection_solution
    game = equilibrium.game
    trajectory = equilibrium.trajectory(0.25)
    grid = np.linspace(game.control_low[0], game.control_high[0], 301)
    for x, costate, control in zip(trajectory["x"], trajectory["costate"], trajectory["control"]):
        for player in range(2):
            candidates = np.repeat(control[None], len(grid), 0)
            candidates[:, player, 0] = grid
            values = hamiltonian(game, np.repeat(x[None], len(grid), 0), np.repeat(costate[None], len(grid), 0),
                                 candidates)[:, player]
            assert hamiltonian(game, x, costate, control)[player] <= values.min() + 1e-9 * (1 + abs(values.min()))


def test_non_converging_case_is_reported():
    game = make_game("intersection")
    equilibrium = solve_equilibrium(game, [16.0, 24.0, 17.0, 24.0], max_nodes=20, coarse_tolerance=1e-4,
                                    guess_levels=(2,))
    assert not equilibrium.converged
    assert "no guess converged" in equilibrium.reason and "mesh nodes" in equilibrium.reason
    assert all(record.status != 0 for record in equilibrium.guesses) and equilibrium.guesses_tried == 4
    with pytest.raises(ValueError, match="no equilibrium"):
        equilibrium.trajectory()


def test_guess_grid_is_six_by_six_for_the_intersection():
    controls = guess_controls(make_game("intersection"))
    assert controls.shape == (36, 2, 1)
    assert set(controls[:, 0, 0]) == {-5.0, -2.0, 1.0, 4.0, 7.0, 10.0}
    assert len({tuple(c.ravel()) for c in controls}) == 36


def test_bad_settings_raise():
    with pytest.raises(ValueError):
        BVPSettings(search="some")
    with pytest.raises(ValueError, match="class_tries"):
        BVPSettings(class_tries=0)
    with pytest.raises(ValueError, match="class_solutions"):
        BVPSettings(class_solutions=0)
    with pytest.raises(ValueError, match="colliding_class_solutions"):
        BVPSettings(colliding_class_solutions=0)
    with pytest.raises(ValueError, match="initial_nodes"):
        BVPSettings(initial_nodes=0)
    with pytest.raises(ValueError):
        solve_equilibrium(make_game("intersection"), [1.0, 2.0])


def _totals(game, states, **settings):
    return np.array([solve_equilibrium(game, x0, **settings).value0.sum() for x0 in states])


def test_screened_search_finds_the_full_search_optimum_small_grid():
    """Classes (deduplicated, colliding classes skipped once a collision-free one converged) = solving every guess."""
    game = make_game("intersection")
    states = sample_states(game, "gt", 1, np.random.default_rng(4))
    screened, full = _totals(game, states, guess_levels=(3,)), _totals(game, states, guess_levels=(3,), search="all")
    assert np.all(screened <= full * (1 + 1e-3))


@pytest.mark.slow
@pytest.mark.parametrize("types", [("a", "a"), ("a", "na"), ("na", "na")])
def test_screened_search_finds_the_full_search_optimum(types):
    game = make_game("intersection", types=types)
    states = sample_states(game, "gt", 6, np.random.default_rng(7))
    assert np.all(_totals(game, states) <= _totals(game, states, search="all") * (1 + 1e-3))


@pytest.mark.slow
def test_intersection_searches_colliding_rollouts_for_a_cheaper_grazing_equilibrium():
    """(a,na) state 1 of the sample above: the cheapest equilibrium grazes the box and starts from a colliding
    rollout; skipping colliding rollouts once a collision-free equilibrium converged returns a costlier one."""
    game = make_game("intersection", types=("a", "na"))
    x0 = sample_states(game, "gt", 6, np.random.default_rng(7))[1]
    default, skipped = solve_equilibrium(game, x0), solve_equilibrium(game, x0, skip_colliding=True)
    best = solve_equilibrium(game, x0, search="all")
    assert default.value0.sum() <= best.value0.sum() * (1 + 1e-3) < skipped.value0.sum()
    assert default.collision and not skipped.collision


@pytest.mark.slow
def test_drones_search_each_side_until_it_has_a_collision_free_equilibrium():
    """Drones validation state 220 (seed 2000): drone 1 starts below drone 2, and every constant-thrust rollout that
    lifts it over collides. Skipping colliding rollouts once any collision-free equilibrium converged keeps the
    passage below (total about 1,504); searching each side keeps the passage above (about 575), at or below what
    solving every colliding rollout too finds."""
    from training.groundtruth.bvp import solution_class

    game = make_game("two_drones")
    x0 = sample_states(game, "gt", 221, np.random.default_rng(2000))[220]
    each_side, any_side = solve_equilibrium(game, x0), solve_equilibrium(game, x0, skip_within_class=False)
    every = solve_equilibrium(game, x0, skip_colliding=False)
    assert each_side.value0.sum() < 0.5 * any_side.value0.sum()
    assert each_side.value0.sum() <= every.value0.sum() * (1 + 1e-3)
    assert not each_side.collision and not any_side.collision
    assert (solution_class(game, each_side.solution), solution_class(game, any_side.solution)) == (0, 1)


@pytest.mark.slow
def test_a_guess_that_reaches_a_cheaper_equilibrium_is_kept_and_a_costlier_one_is_not():
    """The drones state above, searched on one side only (total about 1,504): given the path of the passage above
    (about 575) as a guess, the solve keeps it (the guess's index, -1); given its own equilibrium's path, the same."""
    game = make_game("two_drones")
    x0 = sample_states(game, "gt", 221, np.random.default_rng(2000))[220]
    cheaper, kept = solve_equilibrium(game, x0), solve_equilibrium(game, x0, skip_within_class=False)

    def path(equilibrium):
        times = equilibrium.solution.x
        return times, equilibrium.solution.sol(times)

    guessed = solve_equilibrium(game, x0, skip_within_class=False, guesses=[path(cheaper)])
    assert guessed.chosen == -1 and abs(guessed.value0.sum() - cheaper.value0.sum()) < 1e-3 * cheaper.value0.sum()
    again = solve_equilibrium(game, x0, skip_within_class=False, guesses=[path(kept)])
    assert again.chosen >= 0 and abs(again.value0.sum() - kept.value0.sum()) < 1e-3 * kept.value0.sum()
    assert {record.stage for record in guessed.guesses} >= {"guess coarse", "guess refined"}


@pytest.mark.slow
def test_colliding_classes_are_searched_for_a_second_equilibrium():
    """(na,na) state 4 of the sample above, on a 16-node guess mesh: the first converging guess of a class reaches a
    colliding equilibrium costing 3069; the class's next converging guess reaches 1557 (the all-guess optimum)."""
    game = make_game("intersection", types=("na", "na"))
    x0 = sample_states(game, "gt", 6, np.random.default_rng(7))[4]
    default, one = (solve_equilibrium(game, x0, initial_nodes=16, colliding_class_solutions=count) for count in (2, 1))
    best = solve_equilibrium(game, x0, search="all")
    assert default.value0.sum() <= best.value0.sum() * (1 + 1e-3) < one.value0.sum()
    assert default.collision


def test_a_class_whose_first_guess_fails_is_represented_by_its_next():
    """(a,na) state 4 of the sample above, on a 16-node guess mesh: the cheapest rollout of one class fails to
    converge and the next one in that class reaches the lowest-cost equilibrium (class_tries=1: a costlier one)."""
    game = make_game("intersection", types=("a", "na"))
    x0 = sample_states(game, "gt", 6, np.random.default_rng(7))[4]
    default, single = (solve_equilibrium(game, x0, initial_nodes=16, class_tries=tries) for tries in (None, 1))
    assert default.value0.sum() < single.value0.sum() * (1 - 1e-2)
    failed = {record.index for record in default.guesses if record.stage == "coarse" and record.status != 0}
    assert failed and default.chosen not in failed


@pytest.mark.parametrize("seed, index, nodes, costlier", [(13, 37, 16, 2030), (11, 12, 32, 1565)])
def test_a_class_whose_first_five_guesses_fail_is_tried_further(seed, index, nodes, costlier):
    """(na,na) X_GT states whose cheapest class converges only at its sixth guess (seed 13 #37 on a 16-node guess
    mesh: 1467, collision-free; seed 11 #12 on the default 32: 1510); five tries keep a costlier equilibrium."""
    game = make_game("intersection", types=("na", "na"))
    x0 = sample_states(game, "gt", 40, np.random.default_rng(seed))[index]
    default, five = (solve_equilibrium(game, x0, initial_nodes=nodes, class_tries=tries) for tries in (None, 5))
    assert default.value0.sum() < five.value0.sum() - 40 and abs(five.value0.sum() - costlier) < 1
    assert not default.collision


def test_equal_coarse_equilibria_are_refined_once():
    game = make_game("intersection")
    equilibrium = solve_equilibrium(game, sample_states(game, "gt", 1, np.random.default_rng(11))[0])
    refined = sorted(record.total_cost for record in equilibrium.guesses if record.stage == "refined")
    assert equilibrium.converged and all(b - a > 1e-3 * abs(a) for a, b in zip(refined, refined[1:]))
    assert len([record for record in equilibrium.guesses if record.stage == "coarse"]) > len(refined)


def test_solve_bvp_block_products_are_batched_and_unchanged():
    """The adapted solve_bvp's stacked Jacobian-block products go to np.matmul with equal results."""
    import scipy.integrate._bvp as scipy_bvp

    from training.groundtruth.scipy_adapter import adapted_module

    assert adapted_module().stacked_matmul is np.matmul
    rng = np.random.default_rng(0)
    first, second = rng.normal(size=(2, 9, 38, 38))
    np.testing.assert_allclose(adapted_module().stacked_matmul(first, second),
                               scipy_bvp.stacked_matmul(first, second), rtol=1e-12, atol=1e-12)


def test_importing_and_solving_leave_scipy_unpatched():
    """SciPy's own module keeps its helpers after the solver is imported and has solved."""
    import scipy.integrate._bvp as scipy_bvp
    from scipy.sparse.linalg import splu

    from training.groundtruth.banded_lu import banded_lu
    from training.groundtruth.scipy_adapter import adaptations

    before = (scipy_bvp.stacked_matmul, scipy_bvp.splu)
    assert before[0] is not np.matmul and before[1] is splu
    game = make_game("intersection")
    assert solve_equilibrium(game, [18.0, 20.0, 17.0, 22.0], guess_levels=(2,)).converged
    assert (scipy_bvp.stacked_matmul, scipy_bvp.splu) == before and scipy_bvp.splu is not banded_lu
    assert adaptations() == ("stacked_matmul", "splu", "construct_global_jac")


def test_adapted_solve_equals_the_stock_solve_to_rounding():
    """One Pontryagin BVP from a rollout guess: the same mesh, and solutions equal to rounding."""
    from scipy.integrate import solve_bvp as stock_solve

    from training.groundtruth.bvp import _initial_guess, rollouts
    from training.groundtruth.scipy_adapter import solve_bvp as adapted_solve

    game = make_game("intersection")
    system = PontryaginSystem(game, np.array([18.0, 20.0, 17.0, 22.0]))
    controls = guess_controls(game, (2,))
    rolled = rollouts(game, system.x0, controls, 32)
    guess = _initial_guess(system, rolled, controls, int(np.argmin(rolled["total"])))
    options = {"fun_jac": system.fun_jac_differences, "bc_jac": system.bc_jac, "tol": 1e-4, "bc_tol": 1e-4}
    stock = stock_solve(system.fun, system.bc, rolled["times"], guess, **options)
    adapted = adapted_solve(system.fun, system.bc, rolled["times"], guess, **options)
    assert stock.status == adapted.status == 0 and stock.niter == adapted.niter
    np.testing.assert_array_equal(adapted.x, stock.x)
    np.testing.assert_allclose(adapted.y, stock.y, rtol=1e-8, atol=1e-8 * np.abs(stock.y).max())


def _collocation_like(rng, nodes: int = 12, width: int = 5, start_rows: int = 3) -> "scipy.sparse.csc_matrix":
    """solve_bvp's layout: collocation blocks, then separated boundary rows stored with explicit zeros."""
    from scipy.sparse import coo_matrix

    size = nodes * width
    dense = np.zeros((size, size))
    for block in range(nodes - 1):
        rows = slice(block * width, (block + 1) * width)
        dense[rows, block * width:(block + 2) * width] = rng.normal(size=(width, 2 * width))
    boundary = np.zeros((width, 2 * width))
    boundary[:start_rows, :width] = rng.normal(size=(start_rows, width))  # rows on y(a) only
    boundary[start_rows:, width:] = rng.normal(size=(width - start_rows, width))  # rows on y(b) only
    dense[-width:, :width], dense[-width:, -width:] = boundary[:, :width], boundary[:, width:]
    rows, columns = np.nonzero(np.ones_like(dense))  # every entry stored, zeros included
    return coo_matrix((dense.ravel(), (rows, columns)), shape=dense.shape).tocsc(), dense


def test_banded_lu_solves_like_superlu_and_reports_singular_factors():
    from scipy.sparse.linalg import splu

    from training.groundtruth.banded_lu import BandedLU, banded_lu

    rng = np.random.default_rng(0)
    matrix, dense = _collocation_like(rng, nodes=40)
    lu = banded_lu(matrix)
    assert isinstance(lu, BandedLU) and (lu.lower, lu.upper) == (3 + 5 - 1, 2 * 5 - 1 - 3)
    rhs = rng.normal(size=dense.shape[0])
    np.testing.assert_allclose(lu.solve(rhs), splu(matrix).solve(rhs), rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(dense @ lu.solve(rhs), rhs, atol=1e-9)
    singular = dense.copy()
    singular[:, 7] = 0.0
    from scipy.sparse import csc_matrix

    with pytest.raises(RuntimeError, match="singular"):
        banded_lu(csc_matrix(singular))
    coupled = dense.copy()
    coupled[-1, :] = rng.normal(size=dense.shape[0])  # a boundary row on every unknown: no band
    assert not isinstance(banded_lu(csc_matrix(coupled)), BandedLU)


def test_collocation_blocks_factorise_like_the_sparse_jacobian():
    """The Jacobian kept as blocks gives SciPy's sparse matrix and the same solves, through its own band."""
    from scipy.integrate._bvp import compute_jac_indices, construct_global_jac
    from scipy.sparse.linalg import splu

    from training.groundtruth.banded_lu import BandedLU, banded_lu, collocation_jacobian

    rng = np.random.default_rng(3)
    width, nodes, start_rows = 6, 40, 4
    h = rng.uniform(0.05, 0.2, nodes - 1)
    df_dy, df_dy_middle = rng.normal(size=(width, width, nodes)), rng.normal(size=(width, width, nodes - 1))
    df_dy[:, 2] = df_dy_middle[:, 2] = 0.0  # a column no right-hand side depends on (as the carried costs)
    start, end = np.zeros((width, width)), np.zeros((width, width))
    start[:start_rows] = rng.normal(size=(start_rows, width))
    end[start_rows:] = rng.normal(size=(width - start_rows, width))
    blocks = collocation_jacobian(width, nodes, h, df_dy, df_dy_middle, start, end)
    rows, columns = compute_jac_indices(width, nodes, 0)
    sparse = construct_global_jac(width, nodes, 0, rows, columns, h, df_dy, df_dy_middle, None, None, start, end,
                                  None)
    # SciPy multiplies the blocks by einsum, the blocks by np.matmul: equal to rounding
    np.testing.assert_allclose(blocks.tocsc().toarray(), sparse.toarray(), rtol=1e-13, atol=1e-15)
    rhs = rng.normal(size=blocks.shape[0])
    lu = banded_lu(blocks)
    assert isinstance(lu, BandedLU)
    assert (lu.lower, lu.upper) == (banded_lu(sparse).lower, banded_lu(sparse).upper)
    np.testing.assert_allclose(lu.solve(rhs), splu(sparse).solve(rhs), rtol=1e-9, atol=1e-9)
    coupled = blocks._replace(end=blocks.end + 1.0)  # boundary rows on both ends: SuperLU's general LU
    assert not isinstance(banded_lu(coupled), BandedLU)
    np.testing.assert_allclose(banded_lu(coupled).solve(rhs), splu(coupled.tocsc()).solve(rhs), rtol=1e-9)
    singular = blocks._replace(diagonal=blocks.diagonal * 0.0, off_diagonal=blocks.off_diagonal * 0.0)
    with pytest.raises(RuntimeError, match="singular"):
        banded_lu(singular)


def test_solve_bvp_factorises_with_the_banded_lu():
    from training.groundtruth.banded_lu import banded_lu
    from training.groundtruth.scipy_adapter import adapted_module

    assert adapted_module().splu is banded_lu


def test_resolved_settings_fill_each_games_defaults_and_keep_explicit_values():
    from training.groundtruth.bvp import resolved

    intersection = resolved(make_game("intersection"), BVPSettings())
    assert (intersection.class_tries, intersection.initial_nodes, intersection.guess_levels) == (8, 32, (6,))
    assert intersection.coarse_max_nodes == 200 and intersection.skip_colliding is False
    assert intersection.skip_within_class is False
    drones = resolved(make_game("two_drones"), BVPSettings(class_tries=2, max_nodes=500))
    assert (drones.class_tries, drones.initial_nodes, drones.coarse_max_nodes, drones.skip_colliding) == (2, 16, 500, True)
    assert drones.skip_within_class is True
    assert resolved(make_game("two_drones"), BVPSettings(skip_within_class=False)).skip_within_class is False
    assert resolved(make_game("intersection"), intersection) == intersection
