"""Belief-update agents: Bayes update by hand, smoothing floor, empathetic vs non-empathetic, seeding, batching."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from belief_values import TARGETS, quadratic_values

from controllers.belief import (TYPE_PAIRS, BeliefAgents, BeliefSettings, SwappedValueFunction,
                                action_log_likelihoods, complete_pairs, map_pairs, update_beliefs)
from hjgames_env.simulator import rollout

STATE = np.array([[17.0, 20.0, 16.0, 19.0]])
GRID = range(-5, 11)


def hand_likelihood(speed: float, target: float, action: float) -> float:
    """Boltzmann q(u) = exp(-(u^2 + p u)) / sum_U exp(-(u'^2 + p u')), p = dV/dv = 2 (v - s), T = 1."""
    p = 2.0 * (speed - target)
    return math.exp(-(action**2 + p * action)) / sum(math.exp(-(u * u + p * u)) for u in GRID)


def test_bayes_update_matches_hand_computation():
    agents = BeliefAgents(quadratic_values())
    agents.reset(("a", "na"), prior=(0.8, 0.3))
    actions = (1.0, -2.5)  # player 2's action is off the grid: scored by the same formula
    agents.observe(3.0, STATE, np.array(actions).reshape(1, 2, 1))
    speeds = (20.0, 19.0)
    expected = []
    for player, other, prior in ((0, 1, 0.8), (1, 0, 0.3)):
        other_aggressive = (0.8, 0.3)[other]  # empathetic: the common belief about the other player
        marginal = {own: other_aggressive * hand_likelihood(speeds[player], TARGETS[(own, "a")], actions[player])
                    + (1 - other_aggressive) * hand_likelihood(speeds[player], TARGETS[(own, "na")], actions[player])
                    for own in ("a", "na")}
        posterior = marginal["a"] * prior / (marginal["a"] * prior + marginal["na"] * (1 - prior))
        expected.append(0.95 * posterior + 0.05 * prior)
    np.testing.assert_allclose(agents.beliefs[0], expected, rtol=1e-12)
    assert abs(agents.beliefs[0, 0] - 0.8) > 0.05 and abs(agents.beliefs[0, 1] - 0.3) > 0.05  # it moved


def test_non_empathetic_update_conditions_on_the_observers_true_type():
    agents = BeliefAgents(quadratic_values(), BeliefSettings(empathetic=False))
    agents.reset(("a", "na"), prior=(0.8, 0.3))
    actions = (1.0, -2.5)
    agents.observe(3.0, STATE, np.array(actions).reshape(1, 2, 1))
    truth = ("a", "na")
    for player, speed, prior in ((0, 20.0, 0.8), (1, 19.0, 0.3)):
        q = {own: hand_likelihood(speed, TARGETS[(own, truth[1 - player])], actions[player]) for own in ("a", "na")}
        posterior = q["a"] * prior / (q["a"] * prior + q["na"] * (1 - prior))
        assert agents.beliefs[0, player] == pytest.approx(0.95 * posterior + 0.05 * prior, rel=1e-12)


def test_boltzmann_probabilities_over_the_grid_sum_to_one():
    agents = BeliefAgents(quadratic_values())
    costates = agents.costates(np.array([2.0]), STATE)
    total = np.zeros((1, 4, 2))
    for action in GRID:
        controls = np.full((1, 2, 1), float(action))
        total += np.exp(action_log_likelihoods(agents.games, STATE, costates, controls, agents.actions, 1.0))
    np.testing.assert_allclose(total, 1.0, rtol=1e-12)


@pytest.mark.parametrize("empathetic", [True, False])
def test_smoothing_keeps_every_belief_above_eps_times_the_prior(empathetic):
    settings = BeliefSettings(empathetic=empathetic)
    agents = BeliefAgents(quadratic_values(), settings)
    rng = np.random.default_rng(0)
    prior = rng.uniform(0.05, 0.95, (64, 2))
    agents.reset(rng.integers(0, 2, (64, 2)), prior)
    for _ in range(40):  # extreme actions drive the Bayes posterior towards 0 or 1
        state = np.column_stack([rng.uniform(15, 40, 64), rng.uniform(15, 30, 64)] * 2)[:, [0, 1, 2, 3]]
        agents.observe(rng.uniform(0, 3, 64), state, rng.choice([-5.0, 10.0], (64, 2, 1)))
        assert np.all(agents.beliefs >= settings.smoothing * prior - 1e-15)
        assert np.all(1 - agents.beliefs >= settings.smoothing * (1 - prior) - 1e-15)
    assert np.min(agents.beliefs / prior) < 0.1 or np.min((1 - agents.beliefs) / (1 - prior)) < 0.1


def run_one_update(empathetic: bool, prior, values=None, types=("a", "a")) -> np.ndarray:
    agents = BeliefAgents(values or quadratic_values(), BeliefSettings(empathetic=empathetic))
    agents.reset(types, prior)
    agents.observe(3.0, STATE, np.array([1.0, -1.0]).reshape(1, 2, 1))
    return agents.beliefs[0]


def test_empathetic_and_non_empathetic_differ_when_the_other_is_uncertain():
    difference = run_one_update(True, (0.6, 0.4)) - run_one_update(False, (0.6, 0.4))
    assert np.all(np.abs(difference) > 1e-3)


def test_settings_agree_when_the_belief_about_the_other_is_certain_and_true():
    # the belief about player 1 uses the belief about player 2 as weights: certain (Pr a = 1) and true (a)
    empathetic, non_empathetic = run_one_update(True, (0.6, 1.0)), run_one_update(False, (0.6, 1.0))
    assert empathetic[0] == pytest.approx(non_empathetic[0], rel=1e-12)
    assert empathetic[1] == non_empathetic[1] == 1.0  # a certain prior stays certain


def test_settings_agree_when_values_ignore_the_others_type():
    targets = {("a", "a"): 21.0, ("a", "na"): 21.0, ("na", "a"): 18.0, ("na", "na"): 18.0}
    values = quadratic_values(targets)
    np.testing.assert_allclose(run_one_update(True, (0.6, 0.4), values), run_one_update(False, (0.6, 0.4), values),
                               rtol=1e-12)


def test_each_player_acts_on_its_true_type_and_the_others_most_likely_type():
    values = quadratic_values()
    agents = BeliefAgents(values)
    agents.reset(("na", "a"), prior=(0.9, 0.2))  # player 2 believed na, player 1 wrongly believed a
    controls = agents.decide(3.0, STATE)
    assert map_pairs(agents.beliefs, np.array([[1, 0]])).tolist() == [[TYPE_PAIRS.index(("na", "na")),
                                                                          TYPE_PAIRS.index(("a", "a"))]]
    first = values[("na", "na")].game.optimal_control(STATE, values[("na", "na")].value_and_costate(None, STATE)[1])
    second = values[("a", "a")].game.optimal_control(STATE, values[("a", "a")].value_and_costate(None, STATE)[1])
    assert controls[0, 0, 0] == first[0, 0, 0] == TARGETS[("na", "na")] - 20.0
    assert controls[0, 1, 0] == second[0, 1, 0] == TARGETS[("a", "a")] - 19.0


@pytest.mark.parametrize("empathetic", [True, False])
def test_beliefs_learn_the_true_types_in_closed_loop_from_wrong_priors(empathetic):
    """Empathetic players learn every pair; non-empathetic ones the symmetric pairs (mixed ones: next test)."""
    agents = BeliefAgents(quadratic_values(), BeliefSettings(empathetic=empathetic))
    x0 = np.array([[17.0, 20.0, 16.0, 19.0], [15.5, 21.0, 19.0, 18.5]])
    for truth in TYPE_PAIRS if empathetic else [("a", "a"), ("na", "na")]:
        agents.reset(truth, prior=(0.2 if truth[0] == "a" else 0.8, 0.2 if truth[1] == "a" else 0.8), count=2)
        rollout(agents.game(truth), agents, x0, dt=0.05, horizon=1.0)
        history = np.array(agents.belief_history)
        assert history.shape == (21, 2, 2)
        assert np.all((history[-1] >= 0.5) == (np.array(truth) == "a")), (truth, history[-1])


def test_non_empathetic_observer_is_misled_where_the_empathetic_one_is_not():
    """True (a, na), wrong priors: player 1 acts on (a, a) (target 20); player 2, assuming player 1 knows it is
    na, compares with (a, na) (22) and (na, na) (19) and concludes na; knowing player 1's belief, an empathetic
    observer compares with (a, a) (20) and (na, a) (17) and concludes a."""
    x0 = np.array([[17.0, 20.0, 16.0, 19.0]])
    final = {}
    for empathetic in (True, False):
        agents = BeliefAgents(quadratic_values(), BeliefSettings(empathetic=empathetic))
        agents.reset(("a", "na"), prior=(0.2, 0.8))
        rollout(agents.game(("a", "na")), agents, x0, dt=0.05, horizon=1.0)
        final[empathetic] = agents.beliefs[0, 0]
    assert final[True] > 0.9 and final[False] < 0.1


def test_batched_beliefs_equal_one_state_at_a_time():
    rng = np.random.default_rng(3)
    x0 = np.column_stack([rng.uniform(15, 20, 5), rng.uniform(18, 25, 5), rng.uniform(15, 20, 5),
                          rng.uniform(18, 25, 5)])
    agents = BeliefAgents(quadratic_values())
    agents.reset(("na", "a"), prior=(0.8, 0.8), count=5)
    batched = rollout(agents.game(("na", "a")), agents, x0, dt=0.05, horizon=0.5)
    batched_history = np.array(agents.belief_history)
    for index in range(5):
        agents.reset(("na", "a"), prior=(0.8, 0.8))
        single = rollout(agents.game(("na", "a")), agents, x0[index:index + 1], dt=0.05, horizon=0.5)
        np.testing.assert_allclose(np.array(agents.belief_history)[:, 0], batched_history[:, index], rtol=1e-12)
        np.testing.assert_allclose(single.states[0], batched.states[index], rtol=1e-12)


def test_seeded_boltzmann_runs_are_identical_and_seeds_matter():
    agents = BeliefAgents(quadratic_values(), BeliefSettings(action="boltzmann"))
    x0 = np.repeat(STATE, 8, axis=0)

    def run(seed: int) -> tuple[np.ndarray, np.ndarray]:
        agents.reset(("a", "na"), prior=(0.5, 0.5), count=8, seed=seed)
        result = rollout(agents.game(("a", "na")), agents, x0, dt=0.05, horizon=1.0)
        return result.controls, np.array(agents.belief_history)

    first, again, other = run(7), run(7), run(8)
    np.testing.assert_array_equal(first[0], again[0])
    np.testing.assert_array_equal(first[1], again[1])
    assert np.isin(first[0], np.arange(-5, 11)).all()
    assert not np.array_equal(first[0], other[0])


def test_update_beliefs_is_pure():
    beliefs, prior = np.array([[0.7, 0.4]]), np.array([[0.8, 0.2]])
    likelihood = np.log(np.random.default_rng(0).uniform(0.1, 1, (1, 4, 2)))
    kept = beliefs.copy()
    first = update_beliefs(beliefs, likelihood, np.array([[0, 1]]), prior, BeliefSettings())
    np.testing.assert_array_equal(beliefs, kept)
    np.testing.assert_array_equal(first, update_beliefs(beliefs, likelihood, np.array([[0, 1]]), prior,
                                                        BeliefSettings()))


def test_bad_inputs_are_reported():
    values = quadratic_values()
    with pytest.raises(ValueError, match="type pairs"):
        BeliefAgents({pair: values[pair] for pair in TYPE_PAIRS[:3]})
    with pytest.raises(ValueError, match="is for"):
        BeliefAgents({**values, ("a", "na"): values[("na", "a")]})
    agents = BeliefAgents(values)
    with pytest.raises(ValueError, match="prior"):
        agents.reset(("a", "a"), prior=(1.2, 0.5))
    with pytest.raises(ValueError, match="types"):
        agents.reset(("a", "b"))
    with pytest.raises(ValueError, match="shape"):
        agents.decide(3.0, np.zeros((2, 4)))
    with pytest.raises(ValueError, match="temperature"):
        BeliefSettings(temperature=0.0)


def test_experiment_grid_counts_collisions_among_collision_free_equilibria():
    from training.experiments.belief import ROWS, TestStates, markdown_table, run_experiment

    x0 = np.array([[17.0, 20.0, 16.0, 19.0], [15.0, 18.0, 20.0, 25.0], [16.0, 19.0, 16.0, 19.0]])
    states = {kind: TestStates(x0, np.array([True, True, False]), "hand-made") for kind in ("a", "na")}
    results = run_experiment({"quadratic": quadratic_values()}, states)
    assert [r.row for r in results] == list(ROWS)
    for result in results:
        assert result.beliefs.shape == (61, 3, 2) and result.times[-1] == pytest.approx(3.0)
        assert result.collision_rate == pytest.approx(100 * result.collided[:2].mean())
    # the quadratic values ignore each other: the symmetric start (16, 19, 16, 19) crashes in every setting
    assert all(r.collided[2] for r in results)
    table = markdown_table(results, ["quadratic"])
    assert table.count("\n") == 2 + len(ROWS) and "(ne,ne) | (na,na) | (a,a)" in table


def small_checkpoints(folder, method: str = "hl") -> None:
    """Untrained small networks saved under the shipped file names (for smoke runs)."""
    import torch

    from controllers import ValueNetwork, checkpoint
    from controllers.pretrained import file_name
    from hjgames_env.games import make_game

    torch.manual_seed(0)
    for pair in TYPE_PAIRS:
        network = ValueNetwork(make_game("intersection", types=pair), hidden=(8, 8), terminal_form=True)
        checkpoint.save(folder / file_name("intersection", pair, method), network, {"note": "test"})


def test_belief_command_writes_the_table_and_plots(tmp_path, monkeypatch):
    from training.cli import main

    monkeypatch.chdir(tmp_path)  # no default test sets under ./data: X_GT draws
    small_checkpoints(tmp_path)
    out = tmp_path / "results"
    assert main(["belief", "--methods", "hl", "--checkpoints", str(tmp_path), "--draws", "--count", "3",
                 "--out", str(out), "--seed", "1", "--rule", "map,expected,cautious,priority,order", "--timing-steps",
                 "5"]) == 0
    report = (out / "belief.md").read_text()
    # the Table 4 analogue, the rules' table and the beliefs table: four (e,e) rows each
    assert "3 X_GT draws, seed 1" in report and report.count("| (e,e) |") == 3 * 4
    rules = report[report.index("## Decision rules"):report.index("## Beliefs")]
    assert all(f"`{rule}` Col.%" in rules and f"`{rule}` cost vs complete" in rules
               for rule in ("map", "expected", "cautious", "priority", "order"))
    assert "`map` +0.0 %" not in rules and "| +0.0 % |" in rules  # map with correct priors: the complete loop
    assert re.search(r"`cautious` [\d.]+ ms", rules)
    with pytest.raises(ValueError, match="--rule takes"):
        main(["belief", "--checkpoints", str(tmp_path), "--draws", "--count", "3", "--out", str(out), "--rule",
              "greedy", "--debug"])
    assert (out / "belief_hl.png").stat().st_size > 10000


def test_belief_states_default_to_the_shipped_reference_sets(tmp_path, monkeypatch):
    import argparse

    from training.commands.belief import _test_states
    from training.experiments.belief import BeliefExperimentSettings, TestStates

    monkeypatch.chdir(tmp_path)  # no data folder
    args = argparse.Namespace(test_set=[], draws=False, partial=False)
    states = _test_states(args, BeliefExperimentSettings())
    for kind, counted in (("a", 583), ("na", 580)):  # the X_GT test sets' collision-free equilibria
        assert "shipped reference set" in states[kind].source and len(states[kind].x0) == 600
        assert int(states[kind].counted.sum()) == counted
    assert np.array_equal(states["na"].x0, TestStates.from_reference(("na", "na")).x0)


def test_benchmark_prints_its_machine_readable_last_line():
    import re
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    done = subprocess.run([sys.executable, str(root / "benchmarks" / "belief.py"), "--steps", "40", "--batch", "8"],
                          capture_output=True, text=True, check=True, cwd=root, timeout=300)
    assert re.fullmatch(r"belief_update_and_decisions_ms=[\d.]+ expected_ms=[\d.]+ expected_vs_map=[\d.]+ "
                        r"cautious_ms=[\d.]+ cautious_vs_map=[\d.]+ priority_ms=[\d.]+ priority_vs_map=[\d.]+ "
                        r"order_ms=[\d.]+ order_vs_map=[\d.]+",
                        done.stdout.strip().splitlines()[-1])


def test_example_runs(tmp_path, capsys, monkeypatch):
    import runpy
    from pathlib import Path

    small_checkpoints(tmp_path)
    script = Path(__file__).resolve().parents[1] / "examples" / "belief_agents.py"
    monkeypatch.setattr("sys.argv", [str(script), "--checkpoints", str(tmp_path)])
    runpy.run_path(str(script), run_name="__main__")
    printed = capsys.readouterr().out
    assert "true types (na, na); final beliefs" in printed and "non-empathetic:" in printed


def test_swapped_value_function_is_the_mirror_pair():
    values = quadratic_values()
    mirrored = complete_pairs({pair: values[pair] for pair in TYPE_PAIRS if pair != ("na", "a")})[("na", "a")]
    assert isinstance(mirrored, SwappedValueFunction) and mirrored.game.types == ("na", "a")
    state = np.random.default_rng(0).uniform(15, 25, (6, 4))
    expected = values[("na", "a")].value_and_costate(None, state)
    for got, want in zip(mirrored.value_and_costate(None, state), expected):
        np.testing.assert_allclose(got, want, rtol=1e-12)


def test_swapped_network_costates_are_value_gradients_and_batch_one_agrees():
    import torch

    from controllers import FastValueFunction, ValueNetwork
    from hjgames_env.games import make_game

    torch.manual_seed(0)
    network = ValueNetwork(make_game("intersection", types=("a", "na")), value_scale=50.0).double()
    mirrored = SwappedValueFunction(FastValueFunction(network))
    rng = np.random.default_rng(1)
    state, tau = rng.uniform(15, 30, (4, 4)), rng.uniform(0, 3, 4)
    values, costate = mirrored.value_and_costate(tau, state)
    original, _ = FastValueFunction(network).value_and_costate(tau, state[:, [2, 3, 0, 1]])
    np.testing.assert_allclose(values, original[:, ::-1], rtol=1e-12)
    step = 1e-5
    for k in range(4):
        shift = np.zeros(4)
        shift[k] = step
        upper = mirrored.value_and_costate(tau, state + shift)[0]
        lower = mirrored.value_and_costate(tau, state - shift)[0]
        np.testing.assert_allclose(costate[:, :, k], (upper - lower) / (2 * step), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(mirrored.costate_single(tau[0], state[0]), costate[0], rtol=1e-9, atol=1e-10)
