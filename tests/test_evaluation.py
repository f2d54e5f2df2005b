"""Closed-loop evaluation on hand-made test sets with known outcomes."""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np
import pytest
from lq_game import LQGame, RiccatiValueFunction, riccati

from controllers import ValuePolicy
from hjgames_env.games import make_game
from training.experiments.evaluation import EvaluationSettings, evaluate, markdown_table
from training.groundtruth.dataset import Dataset


@dataclass
class CoastingValueFunction:
    """Constant values and zero costate: every player coasts (u = clip(0) = 0) at constant speed."""

    game: object
    value: tuple = (10.0, 20.0)

    def value_and_costate(self, time_to_go, state):
        values = np.broadcast_to(np.asarray(self.value), (len(state), 2)).copy()
        return values, np.zeros((len(state), 2, state.shape[1]))


def coasting_test_set(game, states, collision, converged, times=np.linspace(0.0, 3.0, 4)):
    """A test set whose 'BVP' trajectories coast; values 1 and 3 above the policy's, controls 0.5 off."""
    states = np.asarray(states, dtype=float)
    count, steps = len(states), len(times)
    x = np.repeat(states[:, None], steps, 1)
    x[..., 0::2] += states[:, None, 1::2] * times[None, :, None]
    return Dataset(
        t=np.broadcast_to(times, (count, steps)).copy(), x=x,
        value=np.broadcast_to([11.0, 23.0], (count, steps, 2)).copy(),
        costate=np.zeros((count, steps, 2, 4)), control=np.full((count, steps, 2, 1), 0.5),
        collision=np.asarray(collision), converged=np.asarray(converged), x0=states,
        metadata={"game": {"name": game.name}},
    )


# Constant-speed crossings of the box [34.25, 38.75] (T = 3 s):
HEAD_ON = [20.0, 20.0, 20.0, 20.0]  # both inside over [0.7125, 0.9375] s: collides
APART = [15.0, 18.0, 20.0, 25.0]  # car 1 inside [1.069, 1.319] s, car 2 [0.57, 0.75] s: no collision
GRAZE = [19.35, 20.0, 20.0, 25.0]  # car 1 enters at 0.745 s, car 2 leaves at 0.75 s: 5 ms overlap
TWINS = [15.0, 18.0, 15.0, 18.0]  # collides, but so does its BVP equilibrium: excluded from the rate


def test_collision_rate_on_known_outcomes():
    game = make_game("intersection")
    states = [HEAD_ON, APART, GRAZE, TWINS, HEAD_ON]
    test_set = coasting_test_set(game, states, collision=[False, False, False, True, False],
                                 converged=[True, True, True, True, False])
    result = evaluate(ValuePolicy(CoastingValueFunction(game)), test_set)
    metrics = result.metrics
    assert metrics["n_states"] == 4 and metrics["n_unconverged"] == 1
    np.testing.assert_array_equal(result.rollout.collision, [True, False, True, True])
    assert metrics["collision_rate"] == pytest.approx(2 / 3)
    assert metrics["raw_collision_fraction"] == pytest.approx(3 / 4)
    assert metrics["value_mae"] == pytest.approx(2.0)
    assert metrics["value_mae_per_player"] == pytest.approx([1.0, 3.0])
    assert metrics["control_mae"] == pytest.approx(0.5)
    # coasting: the closed loop is the straight line, so the graze is seen only between control instants
    np.testing.assert_allclose(result.rollout.states[:, -1, 0::2], np.asarray(states)[:4, 0::2] + 3 * np.asarray(
        states)[:4, 1::2], rtol=1e-12)
    assert not (game.collision_margin(result.rollout.states[2]) < 0).any()
    json.dumps(metrics)
    assert "| collision_rate | 0.6667 |" in markdown_table(metrics)


def test_collision_free_maes_leave_out_colliding_equilibria():
    """A colliding equilibrium's large value error enters value_mae but not value_mae_collision_free."""
    game = make_game("intersection")
    test_set = coasting_test_set(game, [HEAD_ON, APART, TWINS], collision=[False, False, True],
                                 converged=[True, True, True])
    test_set.value[2] = [41.0, 53.0]  # errors 31 and 33 on the colliding equilibrium's trajectory
    test_set.control[2] = 2.5  # control error 2.5 there
    metrics = evaluate(ValuePolicy(CoastingValueFunction(game)), test_set).metrics
    assert metrics["value_mae"] == pytest.approx((2.0 + 2.0 + 32.0) / 3)
    assert metrics["value_mae_collision_free"] == pytest.approx(2.0)
    assert metrics["control_mae"] == pytest.approx((0.5 + 0.5 + 2.5) / 3)
    assert metrics["control_mae_collision_free"] == pytest.approx(0.5)


def test_coarse_sampling_misses_the_graze():
    """With 2 samples per 20 ms step the 5 ms graze falls between sample points: the fine check matters."""
    game = make_game("intersection")
    test_set = coasting_test_set(game, [GRAZE], collision=[False], converged=[True])
    coarse = evaluate(ValuePolicy(CoastingValueFunction(game)), test_set, EvaluationSettings(samples=2))
    assert coarse.metrics["collision_rate"] == 0.0
    fine = evaluate(ValuePolicy(CoastingValueFunction(game)), test_set)
    assert fine.metrics["collision_rate"] == 1.0


def test_exact_lq_value_realises_equilibrium_cost():
    """With the exact Riccati value, value/control MAE vanish and realised cost = V(0, x0) up to O(dt)."""
    game = LQGame()
    rng = np.random.default_rng(0)
    x0 = rng.uniform(-1.0, 1.0, (8, 2))
    times = np.linspace(0.0, game.horizon, 41)
    exact = RiccatiValueFunction(game)
    x = np.empty((8, 41, 2))
    x[:, 0] = x0
    from scipy.integrate import solve_ivp

    def closed_loop(t, state):
        p = riccati(game, np.array([game.horizon - t]))[0]
        return np.asarray(game.drift) @ state - np.array([p[0, 0] @ state, p[1, 1] @ state])

    for index in range(8):
        x[index] = solve_ivp(closed_loop, (0, game.horizon), x0[index], t_eval=times, rtol=1e-10, atol=1e-12).y.T
    tau = np.broadcast_to(game.horizon - times, (8, 41)).reshape(-1)
    values, costate = exact.value_and_costate(tau, x.reshape(-1, 2))
    test_set = Dataset(t=np.broadcast_to(times, (8, 41)).copy(), x=x, value=values.reshape(8, 41, 2),
                       costate=costate.reshape(8, 41, 2, 2),
                       control=game.optimal_control(x.reshape(-1, 2), costate).reshape(8, 41, 2, 1),
                       collision=np.zeros(8, bool), converged=np.ones(8, bool), x0=x0)
    result = evaluate(ValuePolicy(exact), test_set, EvaluationSettings(dt=0.005))
    assert result.metrics["value_mae"] < 1e-12 and result.metrics["control_mae"] < 1e-12
    np.testing.assert_allclose(result.rollout.cost, values.reshape(8, 41, 2)[:, 0], rtol=2e-3, atol=2e-4)
    assert result.metrics["collision_rate"] == 0.0


def test_no_converged_state_is_an_error():
    game = make_game("intersection")
    test_set = coasting_test_set(game, [APART], collision=[False], converged=[False])
    with pytest.raises(ValueError, match="no converged"):
        evaluate(ValuePolicy(CoastingValueFunction(game)), test_set)
    fields = {name: getattr(test_set, name) for name in ("t", "x", "value", "costate", "collision", "converged", "x0")}
    with pytest.raises(TypeError, match="control"):
        Dataset(**fields)


@pytest.mark.parametrize("name", ["intersection", "narrow_road"])
def test_figures_are_written(name, tmp_path):
    from hjgames_env.games import control_dim, sample_states
    from training.experiments.evaluation_plots import plot

    from controllers import ValueNetwork

    game = make_game(name)
    x0 = sample_states(game, "gt", 3, np.random.default_rng(0))
    n, m = x0.shape[1], control_dim(game)
    test_set = Dataset(t=np.zeros((3, 1)), x=x0[:, None], value=np.zeros((3, 1, 2)),
                       costate=np.zeros((3, 1, 2, n)), control=np.zeros((3, 1, 2, m)),
                       collision=np.zeros(3, bool), converged=np.ones(3, bool), x0=x0)
    policy = ValuePolicy(ValueNetwork(game, value_scale=10.0))
    figures = plot(policy, evaluate(policy, test_set), tmp_path)
    assert figures and all(path.stat().st_size > 10_000 for path in figures)


def test_supervised_fit_example_smoke(tmp_path, monkeypatch):
    """examples/supervised_fit.py: a 1-second fit on a tiny coasting set gives a loadable checkpoint."""
    import sys
    from pathlib import Path

    from hjgames_env.games import game_parameters

    from controllers import checkpoint

    monkeypatch.syspath_prepend(str(Path(__file__).resolve().parents[1] / "examples"))
    supervised_fit = __import__("supervised_fit")
    game = make_game("intersection")
    test_set = coasting_test_set(game, [HEAD_ON, APART], collision=[False, False], converged=[True, True])
    test_set = test_set.annotated(game=game_parameters(game))
    args = supervised_fit.Args(train="memory", out=str(tmp_path / "m.pt"), seconds=1.0, batch=8)
    network, metadata = supervised_fit.fit(test_set, args)
    assert metadata["steps"] > 0 and metadata["data"]["points"] == 8
    loaded, stored = checkpoint.load(checkpoint.save(tmp_path / "m.pt", network, metadata), game=game)
    assert stored["steps"] == metadata["steps"]
    sys.modules.pop("supervised_fit", None)


def test_evaluate_command(tmp_path, monkeypatch):
    """`hjgames evaluate` end to end: checkpoint + test set -> metrics.json, metrics.md, figure."""
    import torch

    from controllers import ValueNetwork, checkpoint
    from hjgames_env.games import game_parameters
    from training.cli import main

    game = make_game("intersection", types=("a", "na"))
    test_set = coasting_test_set(game, [HEAD_ON, APART], collision=[False, False], converged=[True, True])
    test_set = test_set.annotated(game=game_parameters(game))
    monkeypatch.setattr(Dataset, "load", staticmethod(lambda path: test_set if path == "memory-set" else None))
    torch.manual_seed(0)
    path = checkpoint.save(tmp_path / "m.pt", ValueNetwork(game, value_scale=10.0), {})
    out = tmp_path / "report"
    assert main(["evaluate", "--checkpoint", str(path), "--test-set", "memory-set", "--out", str(out)]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    for key in ("collision_rate", "raw_collision_fraction", "value_mae", "control_mae", "n_states", "wall_s"):
        assert key in metrics
    assert metrics["n_states"] == 2 and (out / "metrics.md").exists() and (out / "trajectories_d1_d2.png").exists()
    other = checkpoint.save(tmp_path / "other.pt", ValueNetwork(make_game("intersection")), {})
    with pytest.raises(ValueError, match="types"):
        main(["evaluate", "--checkpoint", str(other), "--test-set", "memory-set", "--out", str(out)])
