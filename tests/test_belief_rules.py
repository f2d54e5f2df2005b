"""Decision rules of the belief agents: brute force against closed form, predictions against kinematics by hand."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from belief_values import quadratic_values

from controllers.belief import TYPE_PAIRS, BeliefAgents, BeliefSettings
from controllers.belief_rules import (RULES, Decision, _cautious_margins, cautious_rule, map_rule, order_rule,
                                     predicted_margins, priority_rule, right_of_way)
from hjgames_env.games import hamiltonian, held_margin, make_game, step
from hjgames_env.simulator import rollout

GAME = make_game("intersection")


def decision_at(values: dict, state: np.ndarray, beliefs: np.ndarray, true_types: np.ndarray) -> Decision:
    """What the agents hand a rule at ``state``, built here from the value functions directly."""
    games = [values[pair].game for pair in TYPE_PAIRS]
    costates = np.stack([values[pair].value_and_costate(None, state)[1] for pair in TYPE_PAIRS], axis=1)
    controls = np.stack([g.optimal_control(state, costates[:, k]) for k, g in enumerate(games)], axis=1)
    return Decision(state, costates, controls, beliefs, true_types, games)


def random_decision(rng, count: int, near_box: bool = False) -> Decision:
    low, high = ((28.0, 14.0), (36.0, 22.0)) if near_box else ((15.0, 18.0), (20.0, 25.0))
    state = np.column_stack([rng.uniform(low[0], high[0], count), rng.uniform(low[1], high[1], count),
                             rng.uniform(low[0], high[0], count), rng.uniform(low[1], high[1], count)])
    return decision_at(quadratic_values(), state, rng.uniform(0.02, 0.98, (count, 2)), rng.integers(0, 2, (count, 2)))


def test_expected_rule_minimises_the_belief_weighted_hamiltonian_by_brute_force():
    rng = np.random.default_rng(0)
    decision = random_decision(rng, 6)
    controls = RULES["expected"](decision, BeliefSettings(rule="expected"))
    grid = np.linspace(-5.0, 10.0, 15001)
    for b in range(6):
        for player in (0, 1):
            total = np.zeros_like(grid)
            for hypothesis in (0, 1):
                types = decision.true_types[b].copy()
                types[1 - player] = hypothesis
                pair = 2 * types[0] + types[1]
                weight = decision.beliefs[b, 1 - player] if hypothesis == 0 else 1 - decision.beliefs[b, 1 - player]
                u = np.zeros((len(grid), 2, 1))
                u[:, player, 0] = grid
                energy = hamiltonian(decision.games[pair], np.broadcast_to(decision.state[b], (len(grid), 4)),
                                     np.broadcast_to(decision.costates[b, pair], (len(grid), 2, 4)), u)
                total += weight * energy[:, player]
            assert controls[b, player, 0] == pytest.approx(grid[total.argmin()], abs=1.5e-3)


def test_every_rule_is_the_true_pairs_policy_when_beliefs_are_certain_and_true():
    rng = np.random.default_rng(1)
    decision = random_decision(rng, 8)
    certain = np.where(decision.true_types == 0, 1.0, 0.0)
    decision = Decision(decision.state, decision.costates, decision.controls, certain, decision.true_types,
                        decision.games)
    truth = 2 * decision.true_types[:, 0] + decision.true_types[:, 1]
    expected = decision.controls[np.arange(8), truth]
    for rule in ("map", "expected"):
        np.testing.assert_array_equal(RULES[rule](decision, BeliefSettings(rule=rule)), expected)


def test_held_margin_is_the_steps_margin():
    rng = np.random.default_rng(2)
    x = np.column_stack([rng.uniform(25, 40, 20), rng.uniform(10, 25, 20), rng.uniform(25, 40, 20),
                         rng.uniform(10, 25, 20)])
    u = rng.uniform(-5, 10, (20, 2, 1))
    np.testing.assert_array_equal(held_margin(GAME, x, u, 0.7, 12), step(GAME, x, u, 0.7, 12).margin)


def kinematic_margin(state: np.ndarray, controls: np.ndarray, lookahead: float) -> float:
    """Least collision margin of d_i(t) = d_i + v_i t + u_i t^2 / 2 on 2001 times in [0, lookahead] (by hand)."""
    t = np.linspace(0.0, lookahead, 2001)[:, None]
    d = state[[0, 2]] + state[[1, 3]] * t + 0.5 * controls[:, 0] * t**2
    v = state[[1, 3]] + controls[:, 0] * t
    return float(GAME.collision_margin(np.column_stack([d[:, 0], v[:, 0], d[:, 1], v[:, 1]])).min())


def test_predicted_margins_follow_the_kinematics_by_hand():
    rng = np.random.default_rng(3)
    decision = random_decision(rng, 5, near_box=True)
    own = rng.uniform(-5, 10, (5, 2, 3, 1))
    other = rng.uniform(-5, 10, (5, 2, 2, 1))
    margins = predicted_margins(GAME, decision.state, own, other, 1.0, 2000)
    for b, player, c, h in np.ndindex(5, 2, 3, 2):
        controls = np.empty((2, 1))
        controls[player], controls[1 - player] = own[b, player, c], other[b, player, h]
        assert margins[b, player, c, h] == pytest.approx(kinematic_margin(decision.state[b], controls, 1.0), abs=0.02)


def test_cautious_rule_keeps_safe_map_controls_and_otherwise_takes_the_safest_candidate():
    rng = np.random.default_rng(4)
    settings = BeliefSettings(rule="cautious", caution=0.1, lookahead=1.0, clearance=0.5, lookahead_samples=1000)
    clear = settings.clearance
    decision = random_decision(rng, 400, near_box=True)
    chosen, mapped = cautious_rule(decision, settings), map_rule(decision, settings)
    likely = (decision.beliefs < 0.5).astype(int)
    kept = fallbacks = 0
    for b in range(0, 400, 3):
        for player in (0, 1):
            other = 1 - player
            plausible = [h for h in (0, 1) if (decision.beliefs[b, other] if h == 0 else 1 - decision.beliefs[b, other])
                         >= settings.caution or h == likely[b, other]]

            def worst(control):
                margins = []
                for h in plausible:
                    types = [likely[b, 0], likely[b, 1]]
                    types[other] = h  # the other acts on its hypothesised type and its most likely type of player
                    controls = np.empty((2, 1))
                    controls[player] = control
                    controls[other] = decision.controls[b, 2 * types[0] + types[1], other]
                    margins.append(kinematic_margin(decision.state[b], controls, settings.lookahead))
                return min(margins)

            # the rule samples every 1 ms, so margins agree with the hand kinematics to about 0.05
            if worst(mapped[b, player]) > clear + 0.05:
                kept += 1
                assert chosen[b, player] == mapped[b, player]
            elif worst(mapped[b, player]) < clear - 0.05:
                fallbacks += 1
                assert worst(chosen[b, player]) >= min(worst(mapped[b, player]), clear) - 0.05
                candidates = [mapped[b, player], GAME.control_low, GAME.control_high]
                if max(worst(np.asarray(c)) for c in candidates) > clear + 0.05:
                    assert worst(chosen[b, player]) >= clear - 0.05
    assert kept > 10 and fallbacks > 10  # both branches were exercised


def test_right_of_way_is_the_earlier_exit_at_constant_speed():
    exit_edge = GAME.box_edges(1.0)[1]
    # player 1 exits at (exit - 20) / 20, player 2 at (exit - 25) / 15: who is first depends on both
    state = np.array([[20.0, 20.0, 25.0, 15.0], [30.0, 20.0, 20.0, 15.0], [exit_edge + 1, 5.0, 30.0, 25.0]])
    first = [int((exit_edge - 25.0) / 15.0 < (exit_edge - 20.0) / 20.0), 0, 0]
    np.testing.assert_array_equal(right_of_way(GAME, state), np.eye(2, dtype=bool)[first])


def test_priority_rule_is_cautious_for_the_second_player_and_bolder_for_the_first():
    rng = np.random.default_rng(6)
    settings = BeliefSettings(rule="priority")
    decision = random_decision(rng, 400, near_box=True)
    chosen, cautious, mapped = (rule(decision, settings) for rule in (priority_rule, cautious_rule, map_rule))
    candidates, _, safe = _cautious_margins(decision, settings)
    first = right_of_way(GAME, decision.state)
    np.testing.assert_array_equal(chosen[~first], cautious[~first])
    # the first player: its bolder hypothesis control where that is predicted safe, else map's, else full throttle
    bolder = np.where(candidates[:, :, 0, 0] >= candidates[:, :, 1, 0], 0, 1)
    bold_safe = np.take_along_axis(safe, bolder[..., None], -1)[..., 0]
    expected = np.where(bold_safe[..., None], np.take_along_axis(candidates, bolder[..., None, None], 2)[:, :, 0],
                        np.where(safe[:, :, :1], mapped, np.asarray(GAME.control_high)))
    np.testing.assert_array_equal(chosen[first], expected[first])
    assert np.any(first & bold_safe & (bolder == 1)) and np.any(first & ~safe[:, :, 0])  # both cases exercised


def test_order_rule_keeps_the_aggressive_pair_and_otherwise_lets_the_first_passer_be_non_aggressive():
    rng = np.random.default_rng(8)
    decision = random_decision(rng, 400, near_box=True)
    chosen, mapped = order_rule(decision, None), map_rule(decision, None)
    first = right_of_way(GAME, decision.state)
    likely = (decision.beliefs < 0.5).astype(int)
    for b in range(400):
        leader = int(first[b, 1])
        for player in (0, 1):
            types = [likely[b, 0], likely[b, 1]]
            types[player] = decision.true_types[b, player]  # the map pair: own true type, the other's likely one
            if types == [0, 0]:
                assert chosen[b, player] == mapped[b, player]
            else:  # the mixed pair in which the first passer is non-aggressive and the other aggressive
                pair = 2 * (leader == 0) + (leader == 1)
                assert chosen[b, player] == decision.controls[b, pair, player]
    # two aggressive players who both believe the other non-aggressive act on one pair: one equilibrium
    wrong = dataclasses.replace(decision, true_types=np.zeros((400, 2), int), beliefs=np.full((400, 2), 0.2))
    pair = np.where(first[:, 0], 2, 1)
    np.testing.assert_array_equal(order_rule(wrong, None), decision.controls[np.arange(400), pair])


@pytest.mark.parametrize("rule", ["expected", "cautious", "priority", "order"])
def test_batched_rules_equal_one_state_at_a_time(rule):
    rng = np.random.default_rng(5)
    x0 = np.column_stack([rng.uniform(15, 20, 4), rng.uniform(18, 25, 4), rng.uniform(15, 20, 4),
                          rng.uniform(18, 25, 4)])
    agents = BeliefAgents(quadratic_values(), BeliefSettings(rule=rule))
    agents.reset(("na", "na"), prior=(0.8, 0.8), count=4)
    batched = rollout(agents.game(("na", "na")), agents, x0, dt=0.05, horizon=1.0)
    for index in range(4):
        agents.reset(("na", "na"), prior=(0.8, 0.8))
        single = rollout(agents.game(("na", "na")), agents, x0[index:index + 1], dt=0.05, horizon=1.0)
        np.testing.assert_allclose(single.states[0], batched.states[index], rtol=1e-12)


def test_bad_rule_settings_are_reported():
    with pytest.raises(ValueError, match="rule must be one of"):
        BeliefSettings(rule="greedy")
    with pytest.raises(ValueError, match="boltzmann"):
        BeliefSettings(rule="cautious", action="boltzmann")
    with pytest.raises(ValueError, match="caution"):
        BeliefSettings(caution=0.0)
    with pytest.raises(ValueError, match="clearance"):
        BeliefSettings(clearance=-1.0)
    with pytest.raises(ValueError, match="lookahead must"):
        BeliefSettings(lookahead=0.0)
    with pytest.raises(ValueError, match="even"):
        BeliefSettings(lookahead_samples=7)


def test_selection_chooses_on_the_validation_figures():
    from training.experiments.belief import BeliefExperimentSettings, TestStates
    from training.experiments.belief_selection import Candidate, choose, evaluate_candidates, report

    candidates = [Candidate(0.1, 1.0, 0.0, 2.0, 5.0, 0.2), Candidate(0.2, 1.0, 0.0, 1.5, 6.0, 0.3),
                  Candidate(0.3, 1.0, 0.5, 1.5, 4.0, 0.1)]
    assert choose(candidates) == candidates[2]
    assert "| `cautious` **(chosen)** | 0.3 | 1 | 0.5 |" in report(candidates, candidates[2], "cmd", "draws")
    x0 = np.array([[17.0, 20.0, 16.0, 19.0], [16.0, 19.0, 16.0, 19.0]])
    states = {kind: TestStates(x0, np.ones(2, bool), "hand-made") for kind in ("a", "na")}
    coarse = BeliefExperimentSettings(dt=0.25, samples=10)
    found = evaluate_candidates({"quadratic": quadratic_values()}, states, [0.1, 0.5], [0.5], [0.0], coarse,
                                rules=("cautious", "priority"))
    assert [(c.rule, c.caution, c.lookahead, c.clearance) for c in found] == [
        ("cautious", 0.1, 0.5, 0.0), ("cautious", 0.5, 0.5, 0.0), ("priority", 0.1, 0.5, 0.0),
        ("priority", 0.5, 0.5, 0.0)]
    assert all(0.0 <= c.mean_collision <= c.worst_collision <= 100.0 for c in found)
