"""Bayesian belief-update agents for the intersection with unknown types (paper §IV-A, Table 4; docs/games.md).

Each car is aggressive ``a`` or non-aggressive ``na``. The agents compose four value functions, one per type
pair (theta_1, theta_2), and keep ``beliefs (B, 2)``: ``beliefs[:, i] = Pr(theta_i = a)`` as held by the
*other* player j about player i. Per step, at the shared (tau, x):

1. Decisions, by the rule of ``BeliefSettings.rule`` (:mod:`controllers.belief_rules`). The paper's ``map``: player
   i acts on its true type theta_i* and the most likely type of the other, theta_j_hat = a iff beliefs[:, j] >=
   0.5: u_i = argmin_u H_i(x, dV_i^{pair}/dx, u) (closed form) or, with ``action="boltzmann"``, a draw from the
   Boltzmann model below. ``expected`` best-responds to the belief in expectation; ``cautious`` falls back to a
   control that a short prediction finds safe under every plausible type of the other; ``priority`` is
   ``cautious`` with a right of way: the player who passes first at constant speeds acts on the bolder hypothesis;
   ``order`` is ``map`` with that passing order shared: a pair other than (a, a) gives way to the mixed pair in which
   the first passer is the non-aggressive player, so both act on one equilibrium.
2. Boltzmann action model (paper eq. decision, in costs): over the grid U = {-5, -4, ..., 10},
   q_i^{pair}(u) = exp(-H_i(x, p_i^{pair}, u) / T) / sum_{u' in U} exp(-H_i(x, p_i^{pair}, u') / T), H_i of
   ``hjgames_env.games.hamiltonian`` with the hypothesised pair's game and the other player's observed control
   (its terms and the penalty, which depends on x alone, cancel in the ratio, so only
   ``hjgames_env.games.control_hamiltonian`` is evaluated). The paper writes e^{h}, h = p.f - l, i.e. temperature
   T = 1 cost unit: since H_i = (u - u_i*)^2 + const, that is a Gaussian-shaped choice model of standard deviation
   1/sqrt(2) m/s^2.
   An observed action off the grid (the greedy controls are continuous) is scored by the same formula
   (numerator at the observed u, denominator over U); on the grid this is exactly the discrete Boltzmann law.
3. Bayes update of the belief about each player i from its observed action u_i (paper eqs. 9-10):
   q_i(theta_i) = sum_{theta_j} w_i(theta_j) q_i^{(theta_i, theta_j)}(u_i), p_i <- q_i(a) p_i / (q_i(a) p_i +
   q_i(na) (1 - p_i)), with w_i(theta_j) = the common belief about j (empathetic: everyone knows what the other
   believes about them) or the indicator of j's true type (non-empathetic: player j assumes i knows j's type,
   paper eq. beliefupdate_ne). Then the smoothing p <- (1 - eps) p + eps p(0), eps = 0.05, so that a belief
   never reaches 0 or 1 unless the prior did.

>>> agents = BeliefAgents({pair: ValuePolicy.load(pretrained.path("intersection", pair, "hl")) for pair in TYPE_PAIRS})
>>> agents.reset(true_types=("na", "na"), prior=(0.8, 0.8), count=len(x0))
>>> result = rollout(agents.game(("na", "na")), agents, x0, dt=0.05)    # agents.belief_history: (K + 1, B, 2)
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence

import numpy as np
from scipy.special import expit

from hjgames_env.games import TYPE_FACTORS, TYPE_PAIRS, Game, Intersection, control_hamiltonian, state_dim

from .belief_rules import RULES, Decision, map_pairs
from .branch import BranchValueFunction, BranchValueNetwork, SelectionMemory
from .fast import FastValueFunction
from .network import ValueNetwork
from .policy import ValueFunction, ValuePolicy

TYPES = tuple(TYPE_FACTORS)  # index 0 = aggressive, 1 = non-aggressive


@dataclasses.dataclass(frozen=True)
class BeliefSettings:
    """How beliefs are updated and actions chosen."""

    empathetic: bool = True  # common beliefs (True) or each assumes its own type is known to the other (False)
    smoothing: float = 0.05  # eps of p <- (1 - eps) p + eps p(0) after every Bayes update
    temperature: float = 1.0  # T of the Boltzmann model exp(-H_i / T), cost units (paper: 1)
    actions: tuple[float, ...] = tuple(float(a) for a in range(-5, 11))  # the discretised control set U
    action: str = "greedy"  # "greedy": closed-form argmin H_i; "boltzmann": a draw from q_i over U
    rule: str = "map"  # decision rule, a key of controllers.belief_rules.RULES
    # cautious: least probability of a type of the other that its prediction must survive, the seconds the
    # candidate and the other's control are held, and the least predicted collision margin (m) that counts as
    # safe; chosen on validation draws (training.experiments.belief_selection: caution and lookahead in
    # results/intersection/belief_selection.md, then the clearance in belief_selection_clearance.md)
    caution: float = 0.2
    lookahead: float = 0.75
    clearance: float = 0.5
    lookahead_samples: int = 20  # cautious: collision sample points of the prediction (even)

    def __post_init__(self) -> None:
        if self.rule not in RULES:
            raise ValueError(f"rule must be one of {sorted(RULES)}, got {self.rule!r}")
        if self.action == "boltzmann" and self.rule != "map":
            raise ValueError(f"action='boltzmann' draws around the map pair's control; rule {self.rule!r} is greedy")
        if not 0.0 < self.caution <= 1.0:
            raise ValueError(f"caution must lie in (0, 1], got {self.caution}")
        if not self.clearance >= 0:
            raise ValueError(f"clearance must be a non-negative distance, got {self.clearance}")
        if not self.lookahead > 0:
            raise ValueError(f"lookahead must be positive seconds, got {self.lookahead}")
        if self.lookahead_samples < 2 or self.lookahead_samples % 2:
            raise ValueError(f"lookahead_samples must be even and >= 2, got {self.lookahead_samples}")
        if not 0.0 <= self.smoothing <= 1.0:
            raise ValueError(f"smoothing must lie in [0, 1], got {self.smoothing}")
        if not self.temperature > 0:
            raise ValueError(f"temperature must be positive, got {self.temperature}")
        if len(self.actions) < 2:
            raise ValueError("actions needs at least two controls")
        if self.action not in ("greedy", "boltzmann"):
            raise ValueError(f"action must be 'greedy' or 'boltzmann', got {self.action!r}")


def logsumexp(values: np.ndarray, axis: int = -1, keepdims: bool = False) -> np.ndarray:
    """log sum exp over ``axis``, shifted by the maximum (-inf entries allowed, not all of them)."""
    peak = values.max(axis=axis, keepdims=True)
    total = np.log(np.exp(values - peak).sum(axis=axis, keepdims=True)) + peak
    return total if keepdims else total.squeeze(axis)


def type_indices(types) -> np.ndarray:
    """Types as indices (0 = a, 1 = na): ``("a", "na") -> [0, 1]``, ``(B, 2)`` strings or ints pass through."""
    array = np.asarray(types)
    if array.dtype.kind in "US":
        if not np.isin(array, TYPES).all():
            raise ValueError(f"types must be 'a' or 'na', got {types!r}")
        array = (array == "na").astype(np.int64)
    if array.shape[-1:] != (2,) or not np.isin(array, (0, 1)).all():
        raise ValueError(f"need a type for each of the two players, got {types!r}")
    return array.astype(np.int64)


def action_log_likelihoods(games: Sequence[Game], state: np.ndarray, costates: np.ndarray, controls: np.ndarray,
                           actions: np.ndarray, temperature: float) -> np.ndarray:
    """log q_i^{pair}(u_i) for each pair and player: ``(B, n), (B, P, 2, n), (B, 2, 1) -> (B, P, 2)``.

    The pairs' games differ only in the penalty (the types set its boxes), which cancels in q, so one
    :func:`control_hamiltonian` call scores every pair."""
    batch, n = state.shape
    count = len(actions)
    # candidates[b, i, k]: player i plays action k (k = count: its observed action), the other its observed one
    candidates = np.broadcast_to(controls[:, None, None, :, :], (batch, 2, count + 1, 2, 1)).copy()
    for player in range(2):
        candidates[:, player, :count, player, 0] = actions
    points = np.broadcast_to(state[:, None, None, None, :], (batch, 1, 2, count + 1, n))
    costate = costates[:, :, None, None]  # (B, P, 1, 1, 2, n): broadcast over hypotheses and candidates
    energy = control_hamiltonian(games[0], points, costate, candidates[:, None])  # (B, P, 2 hypotheses, K + 1, 2)
    players = np.arange(2)
    logits = energy[:, :, players, :, players] / -temperature  # (2 players, B, P, K + 1): own hypothesis
    return np.moveaxis(logits[..., count] - logsumexp(logits[..., :count], axis=-1), 0, -1)


def update_beliefs(beliefs: np.ndarray, log_likelihoods: np.ndarray, true_types: np.ndarray, prior: np.ndarray,
                   settings: BeliefSettings) -> np.ndarray:
    """One Bayes update and smoothing of ``beliefs (B, 2)`` from ``log q (B, 4, 2)``; ``true_types (B, 2)``."""
    table = log_likelihoods.reshape(-1, 2, 2, 2)  # [b, theta_1, theta_2, player]
    # own[b, i, theta_i, theta_j] = log q_i^{(theta_i, theta_j) in player order}
    own = np.stack([table[..., 0], np.swapaxes(table[..., 1], 1, 2)], axis=1)
    other = beliefs[:, ::-1]  # Pr(theta_j = a), j the other player of i
    if settings.empathetic:
        weights = np.stack([other, 1.0 - other], axis=-1)  # (B, 2, 2 theta_j)
    else:
        weights = np.eye(2)[true_types[:, ::-1]]  # indicator of theta_j*
    with np.errstate(divide="ignore"):
        marginal = logsumexp(own + np.log(weights)[:, :, None, :], axis=-1)  # (B, 2, 2 theta_i)
        logit = np.log(beliefs) - np.log1p(-beliefs)
    posterior = expit(logit + marginal[..., 0] - marginal[..., 1])
    return (1.0 - settings.smoothing) * posterior + settings.smoothing * prior


class SwappedValueFunction:
    """The same value function with the players' roles exchanged: V'_i(x) = V_{1-i}(swap_players(x)).

    So a (na, a) value function is the (a, na) one seen from the other side (its game is ``game.swapped()``).
    """

    def __init__(self, value_function) -> None:
        self.inner = _as_value_function(value_function)
        self.game = self.inner.game.swapped()
        n = state_dim(self.game)
        self.permutation = np.r_[n // 2:n, 0:n // 2]  # an involution: x[permutation] = swap_players(x)

    def value_and_costate(self, time_to_go: np.ndarray, state: np.ndarray,
                          memory: SelectionMemory | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(V' (B, 2), p' (B, 2, n)) with p'_i = (dV_{1-i}/dz)[permutation] at z = swap_players(x); ``memory``
        (a branch model inside): the closed loop's selected classes, as :meth:`BranchValueFunction.value_and_costate`
        keeps them."""
        swapped = np.asarray(state)[:, self.permutation]
        values, costate = (self.inner.value_and_costate(time_to_go, swapped) if memory is None
                           else self.inner.value_and_costate(time_to_go, swapped, memory))
        return values[:, ::-1].copy(), costate[:, ::-1][:, :, self.permutation]

    def costate_single(self, time_to_go: float, state: np.ndarray) -> np.ndarray:
        """p' (2, n) at one state (batch-1 path of a FastValueFunction inside)."""
        return self.inner.costate_single(time_to_go, state[self.permutation])[::-1][:, self.permutation]


def complete_pairs(value_functions: Mapping) -> dict:
    """{pair: value function}, a missing mixed pair filled by its mirror's :class:`SwappedValueFunction`."""
    pairs = {tuple(k.split(",")) if isinstance(k, str) else tuple(k): v for k, v in value_functions.items()}
    for pair in (("a", "na"), ("na", "a")):
        mirror = pair[::-1]
        if pair not in pairs and mirror in pairs:
            pairs[pair] = SwappedValueFunction(pairs[mirror])
    return pairs


def _single_path(value_function) -> bool:
    if isinstance(value_function, SwappedValueFunction):
        return _single_path(value_function.inner)
    return isinstance(value_function, FastValueFunction)


def _selects(value_function) -> bool:
    """Whether ``value_function`` is a branch model (its closed loop keeps a :class:`SelectionMemory`)."""
    if isinstance(value_function, SwappedValueFunction):
        return _selects(value_function.inner)
    return isinstance(value_function, BranchValueFunction)


def _as_value_function(value_function) -> ValueFunction:
    if isinstance(value_function, ValuePolicy):
        return value_function.value_function
    if isinstance(value_function, (ValueNetwork, BranchValueNetwork)):
        return ValuePolicy(value_function).value_function  # its fast path, as a policy wraps a network
    if not callable(getattr(value_function, "value_and_costate", None)):
        raise ValueError(f"{type(value_function).__name__} is not a value function (no value_and_costate)")
    return value_function


class BeliefAgents:
    """Both players of the intersection with unknown types, over value functions for all four type pairs.

    Call it as a simulator policy ``(time_to_go (B,), state (B, n)) -> controls (B, 2, 1)``: it decides on the
    current beliefs, then updates them on the actions just taken. :attr:`belief_history` holds every step's
    beliefs ``(steps + 1, B, 2)``, :attr:`pair_history` the pairs acted on ``(steps, B, 2)``. A branch model's
    costates keep each game's selected class for the model's ``hysteresis``, as :class:`ValuePolicy`'s controls do
    (one :class:`~controllers.branch.SelectionMemory` per type pair, forgotten by :meth:`reset`).
    """

    def __init__(self, value_functions: Mapping, settings: BeliefSettings = BeliefSettings()) -> None:
        keys = {tuple(k.split(",")) if isinstance(k, str) else tuple(k): v for k, v in value_functions.items()}
        if set(keys) != set(TYPE_PAIRS):
            raise ValueError(f"need value functions for the type pairs {TYPE_PAIRS}, got {sorted(keys)} "
                             "(complete_pairs fills a mixed pair from its mirror)")
        self.value_functions = [_as_value_function(keys[pair]) for pair in TYPE_PAIRS]
        self.games = [vf.game for vf in self.value_functions]
        self.memories = [SelectionMemory() if _selects(vf) else None for vf in self.value_functions]
        for pair, game in zip(TYPE_PAIRS, self.games):
            if not isinstance(game, Intersection) or tuple(game.types) != pair:
                raise ValueError(f"the value function for {pair} is for {game}")
        self.settings = settings
        self.actions = np.asarray(settings.actions, dtype=np.float64)
        self.reset(("a", "a"))

    def game(self, types) -> Game:
        """The game of a type pair (its costs are what the players pay)."""
        return self.games[TYPE_PAIRS.index(tuple(types))]

    def reset(self, true_types, prior=(0.5, 0.5), count: int = 1, seed: int | None = None) -> None:
        """Start ``count`` games: true types (2,) or (B, 2), priors Pr(theta_i = a) (2,) or (B, 2)."""
        types = type_indices(true_types)
        prior = np.asarray(prior, dtype=np.float64)
        if types.ndim == 2 or prior.ndim == 2:
            count = max(types.shape[0] if types.ndim == 2 else 1, prior.shape[0] if prior.ndim == 2 else 1)
        if not (np.all(prior >= 0) and np.all(prior <= 1)) or prior.shape[-1:] != (2,):
            raise ValueError(f"prior must give Pr(aggressive) in [0, 1] for both players, got {prior}")
        self.true_types = np.broadcast_to(types, (count, 2)).copy()
        self.prior = np.broadcast_to(prior, (count, 2)).copy()
        self.beliefs = self.prior.copy()
        self.belief_history = [self.beliefs.copy()]
        self.pair_history: list[np.ndarray] = []
        self.rng = np.random.default_rng(seed)
        self._cache: tuple | None = None
        for memory in self.memories:
            if memory is not None:
                memory.reset()

    def costates(self, time_to_go: np.ndarray, state: np.ndarray) -> np.ndarray:
        """Every pair's costates at (tau, x): ``(B,), (B, n) -> (B, 4, 2, n)`` (batch-1 fast path when possible)."""
        if len(state) == 1 and all(_single_path(vf) for vf in self.value_functions):
            return np.stack([vf.costate_single(float(time_to_go[0]), state[0]) for vf in self.value_functions])[None]
        return np.stack([(vf.value_and_costate(time_to_go, state) if memory is None
                          else vf.value_and_costate(time_to_go, state, memory))[1]
                         for vf, memory in zip(self.value_functions, self.memories)], axis=1)

    def _costates_at(self, time_to_go: np.ndarray, state: np.ndarray) -> np.ndarray:
        if self._cache is not None and np.array_equal(self._cache[0], time_to_go) and np.array_equal(
                self._cache[1], state):
            return self._cache[2]
        costates = self.costates(time_to_go, state)
        self._cache = (time_to_go.copy(), state.copy(), costates)
        return costates

    def _check(self, time_to_go, state) -> tuple[np.ndarray, np.ndarray]:
        state = np.asarray(state, dtype=np.float64)
        shape = (len(self.beliefs), state_dim(self.games[0]))
        if state.shape != shape:
            raise ValueError(f"state must have shape {shape} (count of the last reset), got {state.shape}")
        time_to_go = np.broadcast_to(np.asarray(time_to_go, dtype=np.float64), state.shape[:1])
        return time_to_go, state

    def decide(self, time_to_go, state) -> np.ndarray:
        """Both players' controls ``(B, 2, m)`` by the settings' decision rule on the current beliefs."""
        time_to_go, state = self._check(time_to_go, state)
        costates = self._costates_at(time_to_go, state)
        pairs = map_pairs(self.beliefs, self.true_types)
        self.pair_history.append(pairs)
        if self.settings.action == "boltzmann":
            rows = np.arange(len(state))
            controls = np.empty((len(state), 2, 1))
            for player in range(2):
                controls[:, player, 0] = self._sample(state, costates[rows, pairs[:, player]], pairs[:, player],
                                                      player)
            return controls
        # the closed-form argmin does not depend on the types (only the penalty does, and not on u)
        every = self.games[0].optimal_control(np.broadcast_to(state[:, None], costates.shape[:2] + state.shape[1:]),
                                              costates)  # (B, 4, 2, m)
        decision = Decision(state, costates, every, self.beliefs, self.true_types, self.games)
        return RULES[self.settings.rule](decision, self.settings)

    def _sample(self, state: np.ndarray, costate: np.ndarray, pairs: np.ndarray, player: int) -> np.ndarray:
        """A draw from q_player^{pair} over the action grid for each state."""
        count = len(self.actions)
        candidates = np.zeros((len(state), count, 2, 1))
        candidates[:, :, player, 0] = self.actions
        points = np.broadcast_to(state[:, None], (len(state), count, state.shape[1]))
        energy = np.empty((len(state), count))
        for index in np.unique(pairs):
            rows = pairs == index
            energy[rows] = control_hamiltonian(self.games[index], points[rows], costate[rows, None],
                                               candidates[rows])[..., player]
        logits = -energy / self.settings.temperature
        probabilities = np.exp(logits - logsumexp(logits, axis=1, keepdims=True))
        draws = (probabilities.cumsum(1) < self.rng.random((len(state), 1))).sum(1)
        return self.actions[np.minimum(draws, count - 1)]

    def observe(self, time_to_go, state, controls) -> np.ndarray:
        """Bayes update + smoothing of the beliefs on both players' actions ``(B, 2, 1)`` taken at (tau, x)."""
        time_to_go, state = self._check(time_to_go, state)
        controls = np.asarray(controls, dtype=np.float64).reshape(len(state), 2, 1)
        likelihood = action_log_likelihoods(self.games, state, self._costates_at(time_to_go, state), controls,
                                            self.actions, self.settings.temperature)
        self.beliefs = update_beliefs(self.beliefs, likelihood, self.true_types, self.prior, self.settings)
        self.belief_history.append(self.beliefs.copy())
        return self.beliefs

    def __call__(self, time_to_go, state) -> np.ndarray:
        """Decide, then update the beliefs on those actions: a :func:`hjgames_env.simulator.rollout` policy."""
        controls = self.decide(time_to_go, state)
        self.observe(time_to_go, state, controls)
        return controls

    @property
    def joint_belief(self) -> np.ndarray:
        """Beliefs over type pairs ``(B, 2, 2)``: [theta_1, theta_2] = Pr(theta_1) Pr(theta_2) (index 0 = a)."""
        first = np.stack([self.beliefs[:, 0], 1 - self.beliefs[:, 0]], -1)
        second = np.stack([self.beliefs[:, 1], 1 - self.beliefs[:, 1]], -1)
        return first[:, :, None] * second[:, None, :]
