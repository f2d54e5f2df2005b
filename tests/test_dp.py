"""Facts about the grid DP solver (training.dp.solver): convergence against exact solutions, terminal condition,
symmetry, interpolation, resumable checkpoints, agreement with the BVP, and the command line."""

import json

import numpy as np
import pytest

from hjgames_env.games import Box, make_game, swap_players
from training.dp.solver import DPSettings, solve
from training.dp.schemes import eno2_derivatives, shift_along
from training.dp.value import DPValue

SMALL_BOX = Box((30.0, 15.0, 30.0, 15.0), (45.0, 32.0, 45.0, 32.0))


def _slope(steps, errors) -> float:
    return float(np.polyfit(np.log(steps), np.log(errors), 1)[0])


def test_lq_value_converges_at_second_order_or_better():
    """b = 0, mu = 0: each value is the 1D double-integrator LQ value V = (v - 18)^2 / (1 + tau).

    For v in [16, 23] the optimal control -(v - 18)/(1 + tau) stays inside [-5, 10] and the optimal speeds stay
    in [16, 23] (they move toward 18), so the control bounds never bind in the region tested.
    """
    game = make_game("intersection", penalty_weight=0.0, progress_weight=0.0)
    box = Box((15.0, 15.0, 15.0, 15.0), (20.0, 32.0, 20.0, 32.0))
    steps, errors = [], []
    for intervals in (8, 16, 32):
        solution = solve(game, DPSettings(position_step=2.5, speed_step=17 / intervals, box=box,
                                          snapshot_interval=3.0), progress=False)
        speed = solution.axes[1]
        exact = (speed - 18.0) ** 2 / (1.0 + game.horizon)
        inside = (speed >= 16.0) & (speed <= 23.0)
        error = max(np.abs(solution.grids[-1, 0, 1, :, 1, 0] - exact)[inside].max(),
                    np.abs(solution.grids[-1, 1, 1, 0, 1, :] - exact)[inside].max())
        steps.append(speed[1] - speed[0])
        errors.append(error)
    assert errors[-1] < 0.01
    assert _slope(steps, errors) > 1.8, errors  # ENO2 + SSP-RK2: second order (more here: V is quadratic in v)


def test_characteristic_shift_is_fourth_order_where_monotone_and_creates_no_extrema():
    """The transport step samples V(x + c) by limited cubic interpolation: error O(h^4) for smooth monotone V
    (the limiter idle), and a step stays within its range (the limiter active)."""
    steps, errors = [], []
    cells = np.array([0.3, 0.75, 1.4])
    for count in (41, 81, 161):
        x = np.linspace(0.0, 2.0, count)
        h = x[1] - x[0]
        shifted = shift_along(np.exp(x)[:, None] * np.ones(3), 0, cells, 1)
        exact = np.exp(x[:, None] + cells[None] * h)
        errors.append(np.abs(shifted - exact)[2:-4].max())
        steps.append(h)
    assert _slope(steps, errors) > 3.5, errors
    step = (np.arange(40) >= 20).astype(float)[:, None] * np.ones(3)
    limited = shift_along(step, 0, cells, 1)
    assert limited.min() >= 0.0 and limited.max() <= 1.0
    assert shift_along(step, 0, cells, 1, monotone=False).min() < -0.01  # what the limiter removes


def test_eno2_derivatives_are_exact_for_quadratics_and_one_sided():
    x = np.linspace(-1.0, 2.0, 31)
    h = x[1] - x[0]
    minus, plus = eno2_derivatives(x**2 - 3 * x, 0, h)
    np.testing.assert_allclose(minus[2:-2], 2 * x[2:-2] - 3, atol=1e-12)
    np.testing.assert_allclose(plus[2:-2], 2 * x[2:-2] - 3, atol=1e-12)
    kink = np.abs(x - x[15])
    minus, plus = eno2_derivatives(kink, 0, h)
    assert minus[15] == pytest.approx(-1.0) and plus[15] == pytest.approx(1.0)


@pytest.fixture(scope="module")
def coarse_mixed():
    """(a, na) on a small box around the intersection, with snapshots every 0.25 s."""
    game = make_game("intersection", types=("a", "na"))
    settings = DPSettings(position_step=1.5, speed_step=17 / 6, box=SMALL_BOX, snapshot_interval=0.25)
    return solve(game, settings, progress=False)


def test_terminal_condition_holds_at_tau_zero(coarse_mixed):
    game = coarse_mixed.game
    grid = np.stack(np.meshgrid(*coarse_mixed.axes, indexing="ij"), -1)
    np.testing.assert_array_equal(coarse_mixed.times[0], 0.0)
    np.testing.assert_allclose(coarse_mixed.grids[0], np.moveaxis(game.terminal_cost(grid), -1, 0), rtol=1e-6)
    rng = np.random.default_rng(0)
    interior = grid[1:-1, 1:-1, 1:-1, 1:-1].reshape(-1, 4)[rng.choice(1000, 50)]
    values, costate = coarse_mixed.value_and_costate(np.zeros(len(interior)), interior)
    np.testing.assert_allclose(values, game.terminal_cost(interior), rtol=1e-5, atol=1e-4)
    exact_gradient = np.zeros((len(interior), 2, 4))
    exact_gradient[:, 0, 0] = exact_gradient[:, 1, 2] = -game.progress_weight
    exact_gradient[:, 0, 1] = 2 * (interior[:, 1] - game.target_speed)
    exact_gradient[:, 1, 3] = 2 * (interior[:, 3] - game.target_speed)
    np.testing.assert_allclose(costate, exact_gradient, atol=2e-3)  # central differences of a quadratic


def test_values_are_costs_bounded_below_and_grow_with_horizon(coarse_mixed):
    """Running costs are >= 0, so V_i(tau) >= min g_i; the solution stays free of undershoots."""
    floor = coarse_mixed.grids[0].reshape(2, -1).min(1)
    assert np.all(coarse_mixed.grids.reshape(len(coarse_mixed.times), 2, -1).min(2) >= floor - 1e-3)
    assert coarse_mixed.grids[-1].max() > 100.0  # the penalty is felt near the box


def test_swapping_types_swaps_the_values(coarse_mixed):
    """V_1 of (a, na) at x equals V_2 of (na, a) at swap(x) (the scheme treats the players alike)."""
    game = make_game("intersection", types=("na", "a"))
    settings = DPSettings(position_step=1.5, speed_step=17 / 6, box=SMALL_BOX, snapshot_interval=3.0)
    swapped = solve(game, settings, progress=False)
    first = coarse_mixed.grids[-1]
    second = np.transpose(swapped.grids[-1][::-1], (0, 3, 4, 1, 2))
    np.testing.assert_allclose(first, second, rtol=1e-4, atol=1e-2)


def test_symmetric_pairs_solve_one_value_and_threads_change_nothing():
    """For (a, a) V_1 alone (V_2 its transpose) equals the two-value solve up to rounding; threads are exact."""
    game = make_game("intersection", types=("a", "a"))
    settings = DPSettings(position_step=1.5, speed_step=17 / 6, box=SMALL_BOX, snapshot_interval=3.0)
    plain = solve(game, settings, progress=False, threads=1, use_symmetry=False).grids
    threaded = solve(game, settings, progress=False, threads=2, use_symmetry=False).grids
    mirrored = solve(game, settings, progress=False, threads=2).grids
    np.testing.assert_array_equal(threaded, plain)
    np.testing.assert_allclose(mirrored, plain, rtol=1e-5, atol=1e-3)
    np.testing.assert_array_equal(mirrored[:, 1], np.transpose(mirrored[:, 0], (0, 3, 4, 1, 2)))
    assert plain[-1].max() > 100.0  # the penalty is felt, so the comparison is not between near-constants
    with pytest.raises(ValueError, match="threads"):
        solve(game, settings, progress=False, threads=0)


def test_interpolation_is_exact_for_multilinear_grids(tmp_path):
    game = make_game("intersection")
    axes = [np.linspace(0, 4, 5), np.linspace(10, 13, 4), np.linspace(-1, 1, 3), np.linspace(0, 2, 6)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1)
    coefficients = np.array([[1.0, -2.0, 0.5, 3.0], [0.0, 1.0, -1.0, 2.0]])
    field = lambda x, tau: (x @ coefficients.T) * (1 + tau) + 0.25 * (x[..., 0] * x[..., 2])[..., None]  # noqa: E731
    times = np.array([0.0, 1.0, 3.0])
    grids = np.stack([np.moveaxis(field(grid, tau), -1, 0) for tau in times]).astype(np.float32)
    value = DPValue(game, axes, times, grids, {"game": {}})
    rng = np.random.default_rng(1)
    states = rng.uniform([0.5, 10.5, -0.5, 0.5], [3.5, 12.5, 0.5, 1.5], size=(40, 4))
    tau = rng.uniform(0, 3, 40)
    values, costate = value.value_and_costate(tau, states)
    np.testing.assert_allclose(values, field(states, tau[:, None]), rtol=1e-5, atol=1e-5)
    gradient = coefficients[None] * (1 + tau)[:, None, None]
    gradient[:, :, 0] += 0.25 * states[:, None, 2]
    gradient[:, :, 2] += 0.25 * states[:, None, 0]
    np.testing.assert_allclose(costate, gradient, atol=0.13)  # the bilinear term's gradient is interpolated
    with pytest.raises(ValueError):
        value.value_and_costate(tau, states[:, :3])


def test_save_load_round_trip_and_checkpoint_resume(tmp_path):
    game = make_game("intersection")
    settings = DPSettings(position_step=3.0, speed_step=17 / 4, box=SMALL_BOX, snapshot_interval=0.5)
    checkpoint = str(tmp_path / "run.checkpoint.npz")
    first = solve(game, settings, progress=False, checkpoint=checkpoint, checkpoint_every=0.0)
    assert (tmp_path / "run.checkpoint.npz").exists()  # the last checkpoint, one step before the end
    resumed = solve(game, settings, progress=False, checkpoint=checkpoint)
    np.testing.assert_array_equal(first.grids, resumed.grids)
    path = str(tmp_path / "grid.npz")
    first.save(path)
    loaded = DPValue.load(path, game=game)
    np.testing.assert_array_equal(loaded.grids, first.grids)
    assert loaded.metadata["steps"] == first.metadata["steps"]
    with pytest.raises(ValueError):
        DPValue.load(path, game=make_game("intersection", types=("a", "na")))


def test_bad_settings_are_refused():
    with pytest.raises(ValueError):
        DPSettings(cfl=1.5)
    with pytest.raises(ValueError):
        solve(make_game("narrow_road"), DPSettings(position_step=5.0), progress=False)


def test_dp_agrees_with_bvp_away_from_the_collision_region():
    """Coarse grid (1.5 m, 1.4 m/s) on d in [15, 60]: past 60 m no penalty acts, so each value is affine in d
    there and the linear ghost cells are exact. For X_GT states whose BVP equilibria pass the box without
    meeting (collision-free, one a close pass) the DP's feedback values match the BVP's open-loop values."""
    bvp = pytest.importorskip("training.groundtruth.bvp")
    game = make_game("intersection")
    box = Box((15.0, 15.0, 15.0, 15.0), (60.0, 32.0, 60.0, 32.0))
    solution = solve(game, DPSettings(position_step=1.5, speed_step=17 / 12, box=box, snapshot_interval=3.0),
                     progress=False)
    states = np.array([[15.0, 18.0, 30.0, 18.0], [20.0, 22.0, 15.0, 19.0], [17.0, 24.0, 15.0, 18.0],
                       [15.0, 20.0, 20.0, 25.0]])
    dp_values, _ = solution.value_and_costate(np.full(len(states), game.horizon), states)
    for state, dp_value in zip(states, dp_values):
        equilibrium = bvp.solve_equilibrium(game, state)
        assert equilibrium.converged and not equilibrium.collision
        np.testing.assert_allclose(dp_value, equilibrium.value0, atol=0.5, err_msg=str(state))


def test_command_line_solves_and_saves(tmp_path, capsys):
    from training.cli import main

    output = str(tmp_path / "dp.npz")
    assert main(["dp", "--types", "a,na", "--dx", "5", "--snapshot-interval", "1", "--output", output,
                 "--no-progress"]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["shape"] == [19, 4, 19, 4] and summary["output"] == output
    loaded = DPValue.load(output)
    assert loaded.game.types == ("a", "na") and loaded.times[-1] == pytest.approx(3.0)
    values, costate = loaded.value_and_costate(np.array([3.0]), np.array([[20.0, 18.0, 20.0, 18.0]]))
    assert values.shape == (1, 2) and costate.shape == (1, 2, 4) and np.isfinite(values).all()


def test_example_runs(capsys):
    import runpy
    import sys
    from pathlib import Path

    script = Path(__file__).resolve().parents[1] / "examples" / "dp_value.py"
    argv = sys.argv
    try:
        sys.argv = [str(script), "--dx", "3"]
        runpy.run_path(str(script), run_name="__main__")
    finally:
        sys.argv = argv
    output = capsys.readouterr().out
    assert "solved 16x7x16x7 grid" in output and "rollouts from X_GT" in output
