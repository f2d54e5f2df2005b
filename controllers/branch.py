"""Branch value models: one smooth value per interaction class, selected as the BVP selects equilibria.

Where the selected equilibrium switches class (who passes first), each player's value jumps; within one class it
is smooth. A :class:`BranchValueNetwork` holds one :class:`~controllers.network.ValueNetwork` per class of
``game.interaction_classes`` (head k gives V_k = (V_k,1, V_k,2)) and a feasibility network giving a logit per
class (its sigmoid: the probability that class k has an equilibrium at (tau, x)). Class k counts as feasible where
that probability exceeds the model's ``feasibility_threshold`` (default 0.5: a positive logit; lower keeps a class
in the argmin unless it is confidently absent). The game's value is

    V = V_k*,  k* = argmin over feasible k of V_k,1 + V_k,2     (lowest total cost, the BVP's rule)

with every class feasible when none is. Both players evaluate the same k*, so they agree on the order by
construction; controls come from the costate p_k* of class k* through ``game.optimal_control``, where p_k is
dV_k/dx (``control="gradient"``) or a :class:`~controllers.costate_network.CostateNetwork` per class fitted to the
class's BVP costates (``control="costate"``: an open-loop costate is not the value's gradient).

With ``colliding_heads`` each class k has a second head, k + C, for its equilibria that enter the collision set: the
penalty grows steeply once a class's equilibrium collides, so one head per class averages the two sides, while a
head for each side stays smooth. A state has at most one equilibrium per class, on one side, so the feasibility
network's two logits of class k also classify the side: class k's candidate is head k or k + C, whichever logit is
larger, class k is feasible where that logit's probability exceeds the threshold, and the argmin runs over the
classes' candidates (:func:`candidate_heads`). A head is never asked for its value on its sibling's side, where it
only extrapolates; a colliding equilibrium is selected where it is its class's and the cheapest, as the BVP selects
it. ``colliding_margin`` M >= 0 (cost units, default 0: the BVP's rule) adds M to a colliding candidate's total in
the argmin, so a clean equilibrium is preferred unless the colliding one is cheaper by M: a colliding head's value
is steep in the state (the penalty), and one that comes out too low would otherwise select a collision. Like the
threshold it does not change training and is stored in the checkpoint. ``clean_controls`` (also a selection-time
setting, stored) takes a selected colliding head's controls from its class's collision-free costate (head k mod C):
the value stays the colliding equilibrium's, as the BVP's, and the players follow the class's clean strategy.
``selected`` gives the selected head's class (head mod C), ``selected_head`` the head.

In a closed loop the argmin is taken again at every decision, and where two classes' totals nearly tie, errors of
the heads can flip it from step to step: each flip turns both players towards the other class's passage, and the
rollout can slide along the tie into a collision. ``hysteresis`` H >= 0 (cost units, default 0: the BVP's rule at
every step; ``inf``: the class chosen at the episode's first decision is kept while it is feasible) lets a closed
loop keep its previous class while that class is feasible and its total is within H of the argmin's
(:class:`SelectionMemory`, held by :class:`~controllers.policy.ValuePolicy` for its controls; values and costates
asked for directly are always the argmin's). It is a selection-time setting, stored in the checkpoint.

A checkpoint is a ``torch.save`` of a plain dict (``weights_only`` loadable)::

    {"format": FORMAT, "game": game_parameters(game), "heads": [{architecture, normalisation, state_dict}, ...],
     "feasibility": {"hidden": [...], "state_dict": {...}, "threshold": p}, "metadata": {...},
     "colliding_heads": bool, "colliding_margin": M, "clean_controls": bool, "hysteresis": H,
     "costate_heads": [{architecture, state_dict}, ...]}      (the last with control="costate" only)
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Sequence

import numpy as np
import torch
from torch import nn

from hjgames_env.games import Game, canonical_parameters, game_from_parameters, game_parameters, state_dim

from .checkpoint import plain, write_atomically
from .costate_network import CostateNetwork
from .fast import FastMLP, FastValueFunction
from .folded import FoldedWeights, fold_mlp
from .network import MLP, ValueNetwork

FORMAT = "hjgames-branch-value/1"
CONTROLS = ("gradient", "costate")  # where a branch model's control costate comes from (module docstring)
DEFAULT_FEASIBILITY_THRESHOLD = 0.5  # a class is feasible where its feasibility probability exceeds this
DEFAULT_COLLIDING_MARGIN = 0.0  # cost added to a colliding head's total in the argmin (0: the BVP's rule)
DEFAULT_HYSTERESIS = 0.0  # cost within which a closed loop keeps its previous class (0: the argmin at every step)


def check_feasibility_threshold(threshold: float) -> float:
    """``threshold`` as a float strictly between 0 and 1; ValueError otherwise."""
    if isinstance(threshold, bool) or not isinstance(threshold, (int, float)) or not 0.0 < threshold < 1.0:
        raise ValueError(f"feasibility_threshold (--feasibility-threshold) must be a probability strictly between 0 "
                         f"and 1, got {threshold!r}")
    return float(threshold)


def check_colliding_margin(margin: float, colliding_heads: bool) -> float:
    """``margin`` as a finite float >= 0, and 0 unless the model has colliding heads; ValueError otherwise."""
    if isinstance(margin, bool) or not isinstance(margin, (int, float)) or not 0.0 <= margin < math.inf:
        raise ValueError(f"colliding_margin (--colliding-margin) must be a finite cost >= 0, got {margin!r}")
    _needs_colliding_heads("colliding_margin (--colliding-margin)", margin, colliding_heads)
    return float(margin)


def check_hysteresis(hysteresis: float) -> float:
    """``hysteresis`` as a float >= 0 (``inf`` allowed: keep the first class while it is feasible); ValueError
    otherwise."""
    if isinstance(hysteresis, bool) or not isinstance(hysteresis, (int, float)) or not hysteresis >= 0.0:
        raise ValueError(f"hysteresis (--hysteresis) must be a cost >= 0 (inf: keep the first decision's class), "
                         f"got {hysteresis!r}")
    return float(hysteresis)


class SelectionMemory:
    """A closed loop's last selected class and time to go per batch row, for ``hysteresis``: a row whose time to go
    rose (a new episode) or a batch of another size starts afresh, as after :meth:`reset`."""

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        """Forget every row (the next decision is the argmin's)."""
        self.time_to_go: np.ndarray | None = None
        self.classes: np.ndarray | None = None

    def previous(self, time_to_go: np.ndarray) -> np.ndarray:
        """Each row's last selected class ``(B,)`` int, -1 where it has none."""
        if self.classes is None or len(self.classes) != len(time_to_go):
            return np.full(len(time_to_go), -1)
        return np.where(time_to_go <= self.time_to_go, self.classes, -1)

    def remember(self, time_to_go: np.ndarray, classes: np.ndarray) -> None:
        """Store this decision's time to go (B,) and selected classes (B,)."""
        self.time_to_go, self.classes = np.array(time_to_go, dtype=np.float64), np.array(classes)


def keep_previous(choice: np.ndarray, totals: np.ndarray, feasible: np.ndarray, previous: np.ndarray,
                  hysteresis: float) -> np.ndarray:
    """The choice (B,) with each row's previous class (B,), -1 for none, kept where it is allowed (feasible, or no
    class is) and its total (B, C) is within ``hysteresis`` of the chosen one's."""
    rows = np.flatnonzero(previous >= 0)
    if not len(rows) or hysteresis <= 0.0:
        return choice
    kept = previous[rows]
    allowed = feasible | ~feasible.any(1, keepdims=True)
    keep = allowed[rows, kept] & (totals[rows, kept] <= totals[rows, choice[rows]] + hysteresis)
    choice = choice.copy()
    choice[rows[keep]] = kept[keep]
    return choice


def check_clean_controls(clean_controls: bool, colliding_heads: bool) -> bool:
    """``clean_controls`` as a bool, False unless the model has colliding heads; ValueError otherwise."""
    if not isinstance(clean_controls, (bool, np.bool_)):
        raise ValueError(f"clean_controls (--clean-controls) must be true or false, got {clean_controls!r}")
    _needs_colliding_heads("clean_controls (--clean-controls)", clean_controls, colliding_heads)
    return bool(clean_controls)


def _needs_colliding_heads(name: str, value, colliding_heads: bool) -> None:
    """ValueError where a colliding-heads selection setting ``name`` is set (nonzero) on a model without them."""
    if value and not colliding_heads:
        raise ValueError(f"{name} applies to models with colliding heads (--colliding-heads true)")


def logit(probability: float) -> float:
    """log(p / (1 - p)) of a probability strictly between 0 and 1."""
    return math.log(probability / (1.0 - probability))


def select_branch(totals: np.ndarray | torch.Tensor, feasible: np.ndarray | torch.Tensor):
    """k* = argmin_k totals[b, k] over the feasible k (all k where none is): ``(B, C), (B, C) bool -> (B,)``."""
    xp = np if isinstance(totals, np.ndarray) else torch
    any_feasible = feasible.any(-1, keepdims=True) if xp is np else feasible.any(-1, keepdim=True)
    allowed = feasible | ~any_feasible
    masked = xp.where(allowed, totals, xp.full_like(totals, float("inf")))
    return masked.argmin(-1)


def candidate_heads(logits: np.ndarray | torch.Tensor, classes: int):
    """Each class's candidate head and its logit: ``(B, H) -> (B, C) long, (B, C)``. H = C: head k itself;
    H = 2C (colliding heads): head k or k + C, whichever has the larger logit (ties: k)."""
    numpy = isinstance(logits, np.ndarray)
    index = np.arange(classes) if numpy else torch.arange(classes, device=logits.device)
    if logits.shape[-1] == classes:  # no colliding heads: every class's own head
        return (np.broadcast_to(index, logits.shape).copy() if numpy else index.expand(logits.shape).clone()), logits
    clean, colliding = logits[..., :classes], logits[..., classes:]
    side = colliding > clean
    return index + classes * side, (np if numpy else torch).where(side, colliding, clean)


def classes_of(game: Game) -> int:
    """Number of interaction classes ``game`` declares; a clear error where it declares none."""
    classes = getattr(game, "interaction_classes", None)
    if not classes:
        raise ValueError(f"{game.name} declares no interaction_classes: branch value models need them")
    return len(classes)


def head_count(game: Game, colliding_heads: bool = False) -> int:
    """Heads of a branch model: one per interaction class, two with ``colliding_heads`` (k and k + C)."""
    return classes_of(game) * (2 if colliding_heads else 1)


class BranchValueNetwork(nn.Module):
    """Per-head values ``(B,), (B, n) -> (B, H, 2)`` and feasibility logits ``(B, H)``, H = C heads (2C with
    ``colliding_heads``); V = V_k* ``(B, 2)``; with ``control="costate"`` also per-head costates ``(B, H, 2, n)``
    (``costate_heads``, same widths as the heads). ``feasibility_threshold``: the probability above which a head
    counts as feasible in the argmin; ``colliding_margin``: the cost added to a colliding head's total there;
    ``clean_controls``: a colliding head's controls from its class's clean costate; ``hysteresis``: the cost within
    which a closed loop keeps its previous class (module docstring)."""

    def __init__(self, game: Game, hidden: Sequence[int] = (64, 64, 64), activation: str = "tanh",
                 structure: str = "joint", feasibility_hidden: Sequence[int] = (32, 32), control: str = "gradient",
                 feasibility_threshold: float = DEFAULT_FEASIBILITY_THRESHOLD, colliding_heads: bool = False,
                 colliding_margin: float = DEFAULT_COLLIDING_MARGIN, clean_controls: bool = False,
                 hysteresis: float = DEFAULT_HYSTERESIS, **network_options) -> None:
        super().__init__()
        if control not in CONTROLS:
            raise ValueError(f"control must be one of {CONTROLS}, got {control!r}")
        self.game = game
        self.control = control
        self.feasibility_threshold = check_feasibility_threshold(feasibility_threshold)
        self.classes = classes_of(game)
        self.colliding_heads = bool(colliding_heads)
        self.colliding_margin = check_colliding_margin(colliding_margin, self.colliding_heads)
        self.clean_controls = check_clean_controls(clean_controls, self.colliding_heads)
        self.hysteresis = check_hysteresis(hysteresis)
        heads = head_count(game, self.colliding_heads)
        self.heads = nn.ModuleList(ValueNetwork(game, hidden, activation, structure=structure, **network_options)
                                   for _ in range(heads))
        self.feasibility_hidden = [int(width) for width in feasibility_hidden]
        self.feasibility = MLP(1 + state_dim(game), heads, self.feasibility_hidden, "tanh")
        self.costate_heads = nn.ModuleList()
        if control == "costate":
            options = {key: network_options[key] for key in ("adaptive", "input_frequency", "value_scale")
                       if key in network_options}
            self.costate_heads.extend(CostateNetwork(game, hidden, activation, **options) for _ in range(heads))

    @property
    def architecture(self) -> dict:
        """The heads' architecture (one for all) with the class count, the colliding heads, the feasibility widths
        and the control source (for --init)."""
        return {**dict(self.heads[0].architecture), "classes": self.classes, "colliding_heads": self.colliding_heads,
                "feasibility_hidden": list(self.feasibility_hidden), "control": self.control}

    def head_costates(self, time_to_go: torch.Tensor, state: torch.Tensor) -> torch.Tensor:
        """p_k (B, H, 2, n) of every head: the costate heads' outputs, or dV_k/dx (``control="gradient"``)."""
        if self.costate_heads:
            return torch.stack([head(time_to_go, state) for head in self.costate_heads], dim=1)
        return torch.stack([head.value_and_costate_torch(time_to_go, state)[1] for head in self.heads], dim=1)

    def head_values(self, time_to_go: torch.Tensor, state: torch.Tensor) -> torch.Tensor:
        """V_k (B, H, 2) of every head."""
        return torch.stack([head(time_to_go, state) for head in self.heads], dim=1)

    def feasibility_logits(self, time_to_go: torch.Tensor, state: torch.Tensor) -> torch.Tensor:
        """Logit that head k's class (and collision side) has an equilibrium at (tau, x): ``(B, H)`` (inputs
        normalised as the first head's)."""
        time_to_go, state = self.heads[0]._check(time_to_go, state)
        return self.feasibility(self._normalised(time_to_go, state))

    @property
    def feasibility_logit_threshold(self) -> float:
        """The logit above which a class counts as feasible: logit(feasibility_threshold)."""
        return logit(self.feasibility_threshold)

    def feasible(self, time_to_go: torch.Tensor, state: torch.Tensor) -> torch.Tensor:
        """Whether each head counts as feasible, probability > ``feasibility_threshold``: ``(B, H)`` bool."""
        return self.feasibility_logits(time_to_go, state) > self.feasibility_logit_threshold

    def feasibility_folded(self) -> FoldedWeights:
        """The feasibility network folded on physical [tau, x] (float64, detached): logits (B, H)."""
        with torch.no_grad():
            first = self.heads[0]
            return fold_mlp(self.feasibility, self.game.horizon, first.center_first, first.half_width_first,
                            torch.ones(len(self.heads))).numpy()

    def _normalised(self, time_to_go: torch.Tensor, state: torch.Tensor) -> torch.Tensor:
        """[tau_hat, x normalised by the hj box] ``(B, 1 + n)``: the first head's first-player input columns."""
        return self.heads[0]._mlp_inputs(time_to_go, state, 0)[:, :1 + state.shape[1]]

    def _select(self, values: torch.Tensor, time_to_go: torch.Tensor, state: torch.Tensor) -> torch.Tensor:
        """The selected head (B,) long from every head's values (B, H, 2): the argmin over the classes' candidate
        heads (:func:`candidate_heads`) that are feasible, a colliding one's total plus ``colliding_margin``."""
        heads, logits = candidate_heads(self.feasibility_logits(time_to_go, state), self.classes)
        totals = values.sum(-1).gather(1, heads) + self.colliding_margin * (heads >= self.classes)
        choice = select_branch(totals, logits > self.feasibility_logit_threshold)
        return heads.gather(1, choice[:, None])[:, 0]

    def selected_head(self, time_to_go: torch.Tensor, state: torch.Tensor) -> torch.Tensor:
        """k* (B,) long: the selected head."""
        return self._select(self.head_values(time_to_go, state), time_to_go, state)

    def selected(self, time_to_go: torch.Tensor, state: torch.Tensor) -> torch.Tensor:
        """The selected head's interaction class, k* mod C: (B,) long."""
        return self.selected_head(time_to_go, state) % self.classes

    def forward(self, time_to_go: torch.Tensor, state: torch.Tensor) -> torch.Tensor:
        """V = V_k*: ``(B,), (B, n) -> (B, 2)``."""
        values = self.head_values(time_to_go, state)
        return values[torch.arange(values.shape[0]), self._select(values, time_to_go, state)]


class BranchValueFunction:
    """A BranchValueNetwork behind the numpy value-function interface of ValuePolicy, on the fast paths: the value
    heads as :class:`~controllers.fast.FastValueFunction`, the feasibility and costate heads as
    :class:`~controllers.fast.FastMLP` on the backend the value heads chose (float32)."""

    def __init__(self, network: BranchValueNetwork, metadata: dict | None = None) -> None:
        self.network = network.eval()
        self.game = network.game
        self.heads = [FastValueFunction(head) for head in network.heads]
        native = self.heads[0].backend == "native"
        self.feasibility_function = FastMLP(network.feasibility_folded(), native)
        self.costate_functions = [FastMLP(head.folded(), native) for head in network.costate_heads]
        self.metadata = dict(metadata or {})

    def feasible(self, time_to_go: np.ndarray, state: np.ndarray) -> np.ndarray:
        """Whether each head counts as feasible (probability > the network's ``feasibility_threshold``):
        ``(B,), (B, n) -> (B, H)`` bool."""
        time_to_go, state = _inputs(time_to_go, state)
        return self.feasibility_function(time_to_go, state) > self.network.feasibility_logit_threshold

    def _costates(self, head: int, time_to_go: np.ndarray, state: np.ndarray) -> np.ndarray:
        """Head ``head``'s costate head: p (B, 2, n) float64."""
        return self.costate_functions[head](time_to_go, state).reshape(len(state), 2, -1)

    def branches(self, time_to_go: np.ndarray, state: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Every head's (V (B, H, 2), p (B, H, 2, n)) and feasibility (B, H) bool, float64; p is dV_k/dx or, with
        costate heads, their output."""
        time_to_go, state = _inputs(time_to_go, state)
        if self.costate_functions:
            values = np.stack([head.values(time_to_go, state) for head in self.heads], 1)
            costate = np.stack([self._costates(k, time_to_go, state) for k in range(len(self.heads))], 1)
        else:
            pairs = [head.value_and_costate(time_to_go, state) for head in self.heads]
            values, costate = np.stack([values for values, _ in pairs], 1), np.stack([p for _, p in pairs], 1)
        return values, costate, self.feasible(time_to_go, state)

    def _candidates(self, time_to_go: np.ndarray, state: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Each class's candidate head (B, C), their values (B, C, 2) (each row evaluates one head per class) and
        whether they are feasible (B, C) bool."""
        heads, logits = candidate_heads(self.feasibility_function(time_to_go, state), self.network.classes)
        if len(self.heads) == self.network.classes:  # one head per class: every head on every row
            values = np.stack([head.values(time_to_go, state) for head in self.heads], 1)
        else:
            values = np.empty((len(state), self.network.classes, 2))
            for k, head in enumerate(self.heads):
                rows = np.flatnonzero(heads[:, k % self.network.classes] == k)
                if len(rows):
                    values[rows, k % self.network.classes] = head.values(time_to_go[rows], state[rows])
        return heads, values, logits > self.network.feasibility_logit_threshold

    def _select(self, time_to_go: np.ndarray, state: np.ndarray,
                memory: SelectionMemory | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The selected head (B,) int and its values (B, 2) (a colliding candidate's total plus the margin); with a
        ``memory``, each row's previous class kept within the network's ``hysteresis`` (:func:`keep_previous`), and
        the choice remembered."""
        heads, values, feasible = self._candidates(time_to_go, state)
        totals = values.sum(-1) + self.network.colliding_margin * (heads >= self.network.classes)
        choice = select_branch(totals, feasible)
        if memory is not None:
            choice = keep_previous(choice, totals, feasible, memory.previous(time_to_go), self.network.hysteresis)
            memory.remember(time_to_go, choice)
        rows = np.arange(len(state))
        return heads[rows, choice], values[rows, choice]

    def selected_head(self, time_to_go: np.ndarray, state: np.ndarray) -> np.ndarray:
        """k* (B,) int: the selected head."""
        return self._select(*_inputs(time_to_go, state))[0]

    def selected(self, time_to_go: np.ndarray, state: np.ndarray) -> np.ndarray:
        """The selected head's interaction class, k* mod C: (B,) int."""
        return self.selected_head(time_to_go, state) % self.network.classes

    def value_and_costate(self, time_to_go: np.ndarray, state: np.ndarray,
                          memory: SelectionMemory | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(V_k* (B, 2), p_k* (B, 2, n)): dV_k*/dx, or head k*'s costate head (head k* mod C's with
        ``clean_controls``); each class's candidate head's values, the costate of each row's selected head alone.
        ``memory``: a closed loop's (:class:`SelectionMemory`), for the network's ``hysteresis``."""
        time_to_go, state = _inputs(time_to_go, state)
        choice, values = self._select(time_to_go, state, memory)
        if self.network.clean_controls:
            choice = choice % self.network.classes
        costate = np.empty((len(state), 2, state.shape[1]))
        for k, head in enumerate(self.heads):
            rows = np.flatnonzero(choice == k)
            if len(rows):
                costate[rows] = (self._costates(k, time_to_go[rows], state[rows]) if self.costate_functions
                                 else head.value_and_costate(time_to_go[rows], state[rows])[1])
        return values, costate


def _inputs(time_to_go: np.ndarray, state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(tau (B,), x (B, n)) as float64 numpy."""
    return np.asarray(time_to_go, dtype=np.float64).reshape(-1), np.asarray(state, dtype=np.float64)


def _state_dict(module: nn.Module) -> dict:
    return {key: value.detach().cpu().clone() for key, value in module.state_dict().items()}


def _head_payload(network: ValueNetwork) -> dict:
    return {"architecture": dict(network.architecture), "normalisation": network.normalisation,
            "state_dict": _state_dict(network)}


def save(path: str | os.PathLike, network: BranchValueNetwork, metadata: dict | None = None) -> Path:
    """Write every head, the feasibility network and ``metadata`` atomically to ``path``."""
    payload = {"format": FORMAT, "game": game_parameters(network.game),
               "heads": [_head_payload(head) for head in network.heads],
               "feasibility": {"hidden": network.feasibility_hidden, "state_dict": _state_dict(network.feasibility),
                               "threshold": network.feasibility_threshold},
               "metadata": plain(dict(metadata or {})), "colliding_heads": network.colliding_heads,
               "colliding_margin": network.colliding_margin, "clean_controls": network.clean_controls,
               "hysteresis": network.hysteresis}
    if network.costate_heads:
        payload["costate_heads"] = [{"architecture": dict(head.architecture), "state_dict": _state_dict(head)}
                                    for head in network.costate_heads]
    return write_atomically(payload, path)


def _read(path: str | os.PathLike) -> dict | None:
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception:  # noqa: BLE001 - not a readable torch file: not a branch checkpoint
        return None
    return payload if isinstance(payload, dict) and payload.get("format") == FORMAT else None


def read(path: str | os.PathLike) -> dict:
    """The raw checkpoint dict of a branch checkpoint; ValueError for anything else."""
    payload = _read(path)
    if payload is None:
        raise ValueError(f"{path} is not a branch value checkpoint (want format {FORMAT!r})")
    return payload


def is_branch(path: str | os.PathLike) -> bool:
    """Whether ``path`` is a branch value checkpoint."""
    return _read(path) is not None


def load(path: str | os.PathLike, game: Game | None = None, feasibility_threshold: float | None = None,
         colliding_margin: float | None = None, clean_controls: bool | None = None,
         hysteresis: float | None = None) -> BranchValueFunction:
    """The :class:`BranchValueFunction` of a checkpoint (``game``, if given, must match exactly), with its stored
    feasibility threshold (0.5 where it stores none), colliding margin (0), clean controls (False) and hysteresis (0),
    or ``feasibility_threshold``, ``colliding_margin``, ``clean_controls`` and ``hysteresis`` instead."""
    payload = read(path)
    if feasibility_threshold is None:
        feasibility_threshold = payload["feasibility"].get("threshold", DEFAULT_FEASIBILITY_THRESHOLD)
    if colliding_margin is None:
        colliding_margin = payload.get("colliding_margin", DEFAULT_COLLIDING_MARGIN)
    if clean_controls is None:
        clean_controls = payload.get("clean_controls", False)
    if hysteresis is None:
        hysteresis = payload.get("hysteresis", DEFAULT_HYSTERESIS)
    stored = canonical_parameters(payload["game"])
    if game is not None and game_parameters(game) != stored:
        raise ValueError(f"checkpoint {path} is for another game: {payload['game']} vs {game_parameters(game)}")
    stored_game = game_from_parameters(stored)
    first = payload["heads"][0]["architecture"]
    costate_heads = payload.get("costate_heads", [])
    options = {key: first[key] for key in ("adaptive", "terminal_form", "value_scale", "input_frequency")}
    colliding_heads = bool(payload.get("colliding_heads", False))
    network = BranchValueNetwork(stored_game, first["hidden"], first["activation"], first["structure"],
                                 payload["feasibility"]["hidden"], "costate" if costate_heads else "gradient",
                                 feasibility_threshold, colliding_heads, colliding_margin, clean_controls,
                                 hysteresis, **options)
    if len(payload["heads"]) != len(network.heads):
        raise ValueError(f"checkpoint {path} has {len(payload['heads'])} heads; {stored_game.name} declares "
                         f"{network.classes} interaction classes, so a branch model has {len(network.heads)} "
                         f"heads{' with colliding heads' if colliding_heads else ''}")
    for head, stored_head in zip(network.heads, payload["heads"]):
        if stored_head["architecture"] != head.architecture:
            raise ValueError(f"checkpoint {path}: heads of different architectures are not supported")
        head.load_state_dict(stored_head["state_dict"])
    network.feasibility.load_state_dict(payload["feasibility"]["state_dict"])
    if costate_heads and len(costate_heads) != len(network.heads):
        raise ValueError(f"checkpoint {path} has {len(costate_heads)} costate heads for {len(network.heads)} heads")
    for head, stored_head in zip(network.costate_heads, costate_heads):
        if stored_head["architecture"] != head.architecture:
            raise ValueError(f"checkpoint {path}: costate heads of another architecture than its value heads")
        head.load_state_dict(stored_head["state_dict"])
    return BranchValueFunction(network, payload["metadata"])
