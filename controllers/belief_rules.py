"""Decision rules of the belief agents: how a player turns its belief about the other's type into a control.

Every rule sees the same :class:`Decision` (the state, every type pair's costates, the beliefs, the true types)
and returns both players' controls ``(B, 2, m)``; the belief update (empathetic or not) is separate and shared.
Player i knows its own type theta_i*; ``beliefs[:, j] = Pr(theta_j = a)`` is the belief about player j (the
common belief, also what i believes about j). Pair indices follow ``TYPE_PAIRS``: 2 theta_1 + theta_2, a = 0.

- ``map`` (the paper's): act on the pair (theta_i*, theta_j_hat), theta_j_hat the other's most likely type.
- ``expected``: the Bayesian best response, argmin_u E_{theta_j}[H_i^{(theta_i*, theta_j)}(x, p_i, u)]. Only the
  collision penalty depends on the pair and it does not depend on u, so this is the closed-form control of the
  belief-weighted costate E[p_i].
- ``cautious``: act as ``map`` unless that control, held for ``lookahead`` seconds while the other plays its own
  decision under a type of probability >= ``caution``, comes closer than ``clearance`` to the collision set; then
  take the first candidate that is safe under every such type (the other type's pair control, full braking, full
  acceleration), or the one with the largest worst-case collision margin.
- ``priority``: ``cautious`` with a right of way: the player who passes first when both hold their speed acts on
  the bolder of its two hypotheses where the prediction allows it (else on ``map``'s, else full acceleration); the
  other player acts as under ``cautious``.
- ``order``: ``map`` with the passing order of a convention both players share (the player who passes first when
  both hold their speed passes first): a map pair other than (a, a) gives way to the mixed pair in which that player
  is the non-aggressive one, so both act on one equilibrium with the convention's order.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence

import numpy as np

from hjgames_env.games import Game, held_margin

#: hypotheses of a type (index 0 = aggressive, 1 = non-aggressive)
HYPOTHESES = np.arange(2)


@dataclasses.dataclass(frozen=True)
class Decision:
    """What a decision rule sees at one step of B games."""

    state: np.ndarray  # (B, n)
    costates: np.ndarray  # (B, 4, 2, n): every type pair's costates at (tau, x)
    controls: np.ndarray  # (B, 4, 2, m): every pair's closed-form controls of those costates
    beliefs: np.ndarray  # (B, 2): Pr(theta_i = a)
    true_types: np.ndarray  # (B, 2): 0 = a, 1 = na
    games: Sequence[Game]  # the four pairs' games (same dynamics and collision set, different penalties)


def pair_index(first: np.ndarray, second: np.ndarray) -> np.ndarray:
    """Index of the type pair (theta_1, theta_2) in ``TYPE_PAIRS``: 2 theta_1 + theta_2."""
    return 2 * first + second


def likely_types(beliefs: np.ndarray) -> np.ndarray:
    """Most likely type of each player ``(B, 2)`` (ties: aggressive)."""
    return (beliefs < 0.5).astype(np.int64)


def own_pairs(types: np.ndarray) -> np.ndarray:
    """Pairs each player can be in, one per hypothesis of the other's type, with each player's own type from
    ``types (B, 2)``: ``-> (B, 2 players, 2 hypotheses)``; [b, 0, h] = (theta_1, h), [b, 1, h] = (h, theta_2)."""
    return np.stack([pair_index(types[:, 0, None], HYPOTHESES), pair_index(HYPOTHESES, types[:, 1, None])], axis=1)


def hypothesis_probabilities(beliefs: np.ndarray) -> np.ndarray:
    """What each player believes of the other's type: ``(B, 2) -> (B, 2 players, 2 hypotheses)`` [Pr(a), Pr(na)]."""
    other = beliefs[:, ::-1]
    return np.stack([other, 1.0 - other], axis=-1)


def map_pairs(beliefs: np.ndarray, true_types: np.ndarray) -> np.ndarray:
    """Pair each player acts on ``(B, 2)``: (theta_1*, theta_2_hat) for player 1, (theta_1_hat, theta_2*)."""
    likely = likely_types(beliefs)
    return np.stack([pair_index(true_types[:, 0], likely[:, 1]), pair_index(likely[:, 0], true_types[:, 1])], axis=1)


def _player_controls(controls: np.ndarray, pairs: np.ndarray, players) -> np.ndarray:
    """controls[b, pairs[b, i, h], players[i]]: ``(B, 4, 2, m), (B, 2, H) -> (B, 2, H, m)``."""
    rows = np.arange(len(controls))[:, None, None]
    return controls[rows, pairs, np.asarray(players)[None, :, None]]


def map_rule(decision: Decision, settings) -> np.ndarray:
    """u_i = argmin_u H_i at the pair (theta_i*, theta_j_hat): ``-> (B, 2, m)``."""
    pairs = map_pairs(decision.beliefs, decision.true_types)
    return _player_controls(decision.controls, pairs[:, :, None], (0, 1))[:, :, 0]


def expected_rule(decision: Decision, settings) -> np.ndarray:
    """u_i = argmin_u H_i(x, E_{theta_j}[p_i^{(theta_i*, theta_j)}], u) over the belief about theta_j."""
    rows = np.arange(len(decision.state))[:, None, None]
    candidates = decision.costates[rows, own_pairs(decision.true_types), np.array([0, 1])[None, :, None]]
    weights = hypothesis_probabilities(decision.beliefs)  # (B, 2 players, 2 hypotheses)
    costate = (weights[..., None] * candidates).sum(2)  # (B, 2, n)
    return decision.games[0].optimal_control(decision.state, costate)


def predicted_margins(game: Game, state: np.ndarray, own: np.ndarray, other: np.ndarray, lookahead: float,
                      samples: int) -> np.ndarray:
    """Least collision margin over ``lookahead`` s with controls held, for each player's every candidate against
    the other's control under every hypothesis: ``(B, n), own (B, 2, C, m), other (B, 2, H, m) -> (B, 2, C, H)``;
    player i holds ``own[:, i]`` while the other player holds ``other[:, i]``."""
    batch, _, count, m = own.shape
    hypotheses = other.shape[2]
    controls = np.empty((batch, 2, count, hypotheses, 2, m))
    for player in (0, 1):
        controls[:, player, :, :, player] = own[:, player, :, None]
        controls[:, player, :, :, 1 - player] = other[:, player, None, :]
    points = np.broadcast_to(state[:, None, None, None], (batch, 2, count, hypotheses, state.shape[-1]))
    return held_margin(game, points, controls, lookahead, samples)


def _cautious_margins(decision: Decision, settings) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each player's candidates ``(B, 2, C, m)`` (its control under the other's most likely type, under the other
    type, full braking, full acceleration), their worst predicted margin over the plausible types of the other
    ``(B, 2, C)`` and whether that clears ``settings.clearance`` ``(B, 2, C)``."""
    state, controls, game = decision.state, decision.controls, decision.games[0]
    batch = len(state)
    likely = likely_types(decision.beliefs)
    # each player's control under each hypothesis, the map hypothesis (the other's most likely type) first
    guess = likely[:, ::-1, None]  # (B, 2, 1)
    ordered = np.concatenate([guess, 1 - guess], axis=-1)  # (B, 2, 2 hypotheses in preference order)
    mine = _player_controls(controls, np.take_along_axis(own_pairs(decision.true_types), ordered, -1), (0, 1))
    constant = np.stack([np.asarray(game.control_low, float), np.asarray(game.control_high, float)])  # (2, m)
    candidates = np.concatenate([mine, np.broadcast_to(constant, (batch, 2) + constant.shape)], axis=2)
    # the other acts on its hypothesised type and its most likely type of this player
    theirs = _player_controls(controls, own_pairs(likely), (1, 0))  # (B, 2, 2 hypotheses, m)
    margins = predicted_margins(game, state, candidates, theirs, settings.lookahead, settings.lookahead_samples)
    plausible = hypothesis_probabilities(decision.beliefs) >= settings.caution  # (B, 2, 2)
    np.put_along_axis(plausible, guess, True, axis=-1)  # the most likely type always counts
    worst = np.where(plausible[:, :, None, :], margins, np.inf).min(-1)  # (B, 2, C)
    return candidates, worst, worst >= settings.clearance


def _chosen(candidates: np.ndarray, pick: np.ndarray) -> np.ndarray:
    """candidates[b, i, pick[b, i]]: ``(B, 2, C, m), (B, 2) -> (B, 2, m)``."""
    return np.take_along_axis(candidates, pick[..., None, None], axis=2)[:, :, 0]


def _fallback(worst: np.ndarray, safe: np.ndarray) -> np.ndarray:
    """The first candidate safe under every plausible type, else the one of largest worst-case margin: ``(B, 2)``."""
    return np.where(safe.any(-1), safe.argmax(-1), worst.argmax(-1))


def cautious_rule(decision: Decision, settings) -> np.ndarray:
    """``map`` unless its control comes within ``settings.clearance`` of the collision set within the lookahead
    under a type of the other of probability >= ``settings.caution``; then the first candidate safe under all such
    types, else the least unsafe one."""
    candidates, worst, safe = _cautious_margins(decision, settings)
    return _chosen(candidates, _fallback(worst, safe))


def right_of_way(game: Game, state: np.ndarray) -> np.ndarray:
    """Which player passes first if both hold their speed, ``(B, n) -> (B, 2)`` bool: the game's interaction class
    of the one-point trajectory at ``state``, whose exit times are extrapolated at constant speed."""
    first = game.interaction_class(np.zeros(1), state[:, None, :])
    return first[:, None] == np.arange(2)[None, :]


def priority_rule(decision: Decision, settings) -> np.ndarray:
    """``cautious`` with a right of way by the passing order at constant speeds (which depends on the state alone, so
    both players see it alike): the player who passes first acts on the bolder of its two hypotheses of the other's
    type (the larger acceleration, the control's first component) where that passes the prediction, else on
    ``map``'s; if neither passes it accelerates fully. The other player acts as under ``cautious``."""
    candidates, worst, safe = _cautious_margins(decision, settings)
    first = right_of_way(decision.games[0], decision.state)
    bolder = candidates[:, :, :2, 0].argmax(-1)  # (B, 2): which hypothesis control accelerates more
    preferred = np.where(first, bolder, 0)
    kept = np.take_along_axis(safe, preferred[..., None], axis=-1)[..., 0]
    accelerate = candidates.shape[2] - 1
    fallback = np.where(safe[:, :, 0], 0, np.where(first, accelerate, _fallback(worst, safe)))
    return _chosen(candidates, np.where(kept, preferred, fallback))


#: the mixed pair in which player i is the non-aggressive player: (na, a) for player 1, (a, na) for player 2
NON_AGGRESSIVE_FIRST = np.array([pair_index(1, 0), pair_index(0, 1)])


def order_rule(decision: Decision, settings) -> np.ndarray:
    """``map`` with a shared passing order: the player who passes first if both hold their speed
    (:func:`right_of_way`, from the state alone) passes first. A player whose map pair is (a, a) acts on it; any
    other map pair (a mixed one, whose equilibrium lets the non-aggressive player pass first whoever that is, or
    (na, na)) is replaced by the mixed pair in which the first passer is the non-aggressive player, so both players
    act on that pair's equilibrium, whose order is the convention's: ``-> (B, 2, m)``."""
    pairs = map_pairs(decision.beliefs, decision.true_types)  # (B, 2)
    first = right_of_way(decision.games[0], decision.state)[:, 1]  # (B,): index of the first passer
    convention = NON_AGGRESSIVE_FIRST[first.astype(np.int64)][:, None]
    pairs = np.where(pairs == pair_index(0, 0), pairs, convention)
    return _player_controls(decision.controls, pairs[:, :, None], (0, 1))[:, :, 0]


#: decision rules by name (``BeliefSettings.rule``)
RULES: dict[str, Callable[[Decision, object], np.ndarray]] = {
    "map": map_rule,
    "expected": expected_rule,
    "cautious": cautious_rule,
    "priority": priority_rule,
    "order": order_rule,
}
