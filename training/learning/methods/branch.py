"""Branch SL: one value head per interaction class, supervised on that class's BVP trajectories, plus feasibility.

Loss = sum_k [ |V_k - V^k| + C2 ||dV_k/dx - lambda^k|| (+ C_p ||p_k - lambda^k|| + C_u |u*(x, p_k) - u*(x, lambda^k)|
with ``control="costate"``, p_k class k's costate head, u* the game's closed-form optimal control: the controls the
closed loop takes from p_k against the equilibrium's) ] on points of class-k equilibria (``hjgames data
--branches``) + C_0 sum_k [the same, less the C_u term, on class k's initial states alone (tau = T); the costate
heads' part there weighted C_0p, default C_0 C_p] + C_f
BCE(feasibility logits, labels) + C_o mean max(0, T_s - T_o + margin) over initial states where the selected class s
and another class o both have equilibria (T = the heads' predicted totals V_k,1 + V_k,2) + C_a mean max(0, T*_s + margin
- T_k) over the points of the selected equilibrium's trajectories and the classes k with no equilibrium from their
initial state (T*_s the BVP's selected total there): an absent class's head stays above the selection, so it cannot
win the argmin where the feasibility network calls it feasible.

Minibatches of class k's trajectory points are uniform over them, or (``near_share`` s > 0) a share s uniform over the
``near_fraction`` of them nearest the collision set (lowest ``game.collision_margin``) and 1 - s uniform over all.

HL phase (``residual_weight > 0``, after ``pretrain_iterations``): + sum_k [ C_r mean_b w_k(b) mean_i |r_k,i(b)|
+ C1 phi(V_k(x, 0) - g(x)) ] on collocation points (tau in the growing window [0, tau_max], x in
``collocation_domain``), r_k the HJI residual of head k and w_k = p_k / mean_b p_k, p_k = sigmoid(feasibility logit
k) detached: the PDE is enforced where class k exists, at HL's weight scale (mean weight 1).

Feasibility labels: at an initial state (tau = T) every class is labelled by whether its equilibrium converged (and,
with ``collision_free_branches``, stays out of the collision set: a colliding class equilibrium counts as none);
along a class-k trajectory class k is feasible, and a class infeasible from the trajectory's initial state stays
infeasible along it; other (point, class) pairs carry no label.

With ``colliding_heads`` every sum over k runs over 2C heads: head k (k < C) on class k's collision-free equilibria,
head k + C on its colliding ones (each labelled, ordered and supervised as a class of its own).
"""

from __future__ import annotations

import numpy as np
import torch

from controllers.branch import BranchValueNetwork, classes_of
from hjgames_env.games import Game
from training.learning.losses import boundary_loss, hji_residual, supervised_losses
from training.groundtruth.dataset import Dataset
from training.learning.methods.common import sample_collocation, supervised_weights, window
from training.learning.settings import BranchSettings
from training.learning.trainer import Trainer

NEEDS_DATA = True
SETTINGS = BranchSettings
BRANCH_ARRAYS = ("branch_x", "branch_value", "branch_costate", "branch_converged", "interaction_class")


def networks(game: Game, settings: BranchSettings) -> dict:
    """One branch value network (a head per interaction class and the feasibility network)."""
    return {"value": BranchValueNetwork(game, settings.hidden, settings.activation, settings.structure or "joint",
                                        settings.feasibility_hidden, adaptive=settings.adaptive,
                                        control=settings.control,
                                        feasibility_threshold=settings.feasibility_threshold,
                                        colliding_heads=settings.colliding_heads,
                                        colliding_margin=settings.colliding_margin,
                                        clean_controls=settings.clean_controls, hysteresis=settings.hysteresis,
                                        terminal_form=settings.terminal_form,
                                        value_scale=settings.value_scale, input_frequency=settings.input_frequency)}


class BranchPoints:
    """Per-class trajectory points, feasibility labels and initial-state orders as float32 tensors."""

    def __init__(self, dataset: Dataset, game: Game, collision_free: bool = False,
                 colliding_heads: bool = False, near_share: float = 0.0, near_fraction: float = 0.2) -> None:
        """``collision_free``: a class whose equilibrium enters the collision set counts as having none there (off
        its head's points, labelled infeasible); ``colliding_heads``: it counts as head k + C's instead;
        ``near_share``: that share of each head's trajectory minibatch comes from its ``near_fraction`` of points of
        lowest ``game.collision_margin``."""
        missing = [name for name in BRANCH_ARRAYS if name not in dataset.extras]
        if missing:
            raise ValueError(f"the dataset has no branch arrays ({', '.join(missing)}): make it with "
                             "`hjgames data --branches`")
        classes = classes_of(game)
        x, value = dataset.extras["branch_x"], dataset.extras["branch_value"]
        costate, exists = dataset.extras["branch_costate"], dataset.extras["branch_converged"].astype(bool)
        selected = dataset.extras["interaction_class"]
        if x.shape[1] != classes:
            raise ValueError(f"the dataset has {x.shape[1]} classes per state; {game.name} declares {classes}")
        if collision_free or colliding_heads:
            if "branch_collision" not in dataset.extras:
                option = "collision_free_branches" if collision_free else "colliding_heads"
                raise ValueError(f"{option} needs the dataset's branch_collision array: make the data with "
                                 "`hjgames data --branches`")
            collides = dataset.extras["branch_collision"].astype(bool)
            if colliding_heads:  # head k + C: class k's colliding equilibria, as a class of its own
                x, value, costate = (np.concatenate([a, a], 1) for a in (x, value, costate))
                exists = np.concatenate([exists & ~collides, exists & collides], 1)
                rows = np.flatnonzero(selected >= 0)
                selected = selected.copy()
                selected[rows] += classes * collides[rows, selected[rows]]
                classes *= 2
            else:
                exists = exists & ~collides
        t = dataset.t[0]
        steps, n = x.shape[2], x.shape[3]
        tensor = lambda a: torch.as_tensor(np.ascontiguousarray(a), dtype=torch.float32)  # noqa: E731
        time_to_go = np.broadcast_to(game.horizon - t, (len(x), steps))
        self.heads, self.initial, self.near, self.near_share = [], [], [], near_share
        for k in range(classes):
            rows = exists[:, k]
            states = x[rows, k].reshape(-1, n)
            self.heads.append((tensor(time_to_go[rows].reshape(-1)), tensor(states),
                               tensor(value[rows, k].reshape(-1, 2)), tensor(costate[rows, k].reshape(-1, 2, n))))
            self.near.append(near_points(game, states, near_fraction) if near_share > 0 else None)
            self.initial.append((tensor(time_to_go[rows, 0]), tensor(x[rows, k, 0]), tensor(value[rows, k, 0]),
                                 tensor(costate[rows, k, 0])))
        if not any(len(head[0]) for head in self.heads):
            raise ValueError("the dataset has no converged branch trajectory to learn from")
        # feasibility: initial states, all classes labelled; trajectory points, own class 1, infeasible-from-start 0
        solved = exists.any(1)
        states = [dataset.x0[solved]]
        labels = [exists[solved].astype(np.float32)]
        known = [np.ones_like(labels[0])]
        times = [np.full(len(states[0]), game.horizon)]
        for k in range(classes):
            rows = np.flatnonzero(exists[:, k])
            count = len(rows) * (steps - 1)
            states.append(x[rows, k, 1:].reshape(-1, n))
            times.append(time_to_go[rows, 1:].reshape(-1))
            own = np.zeros((count, classes), np.float32)
            own[:, k] = 1.0
            label_known = np.repeat(~exists[rows], steps - 1, axis=0).astype(np.float32)
            label_known[:, k] = 1.0
            labels.append(own)
            known.append(label_known)
        self.feasibility = (tensor(np.concatenate(times)), tensor(np.concatenate(states)),
                            tensor(np.concatenate(labels)), tensor(np.concatenate(known)))
        # initial-state orders: the selected class beats every other class that has an equilibrium there
        pairs = [(row, selected[row], other) for row in np.flatnonzero(selected >= 0) for other in range(classes)
                 if other != selected[row] and exists[row, other] and exists[row, selected[row]]]
        self.order = None
        if pairs:
            rows, winners, losers = (np.array(column) for column in zip(*pairs))
            self.order = (tensor(np.full(len(rows), game.horizon)), tensor(x[rows, winners, 0]),
                          torch.as_tensor(winners), torch.as_tensor(losers))
        # absent classes: every point of the selected trajectory, against each class with no equilibrium from its start
        pairs = [(row, absent) for row in np.flatnonzero(selected >= 0) for absent in np.flatnonzero(~exists[row])]
        self.absent = None
        if pairs:
            rows, absent = (np.array(column) for column in zip(*pairs))
            winners = selected[rows]
            self.absent = (tensor(time_to_go[rows].reshape(-1)), tensor(x[rows, winners].reshape(-1, n)),
                           tensor(value[rows, winners].sum(-1).reshape(-1)),
                           torch.as_tensor(np.repeat(absent, steps)))

    def sample_head(self, k: int, count: int, generator: torch.Generator,
                    initial: bool = False) -> tuple[torch.Tensor, ...] | None:
        """A minibatch (tau, x, V, lambda) of class k's points (``initial``: of its initial states alone), None where
        the class has none."""
        points = (self.initial if initial else self.heads)[k]
        if not len(points[0]):
            return None
        near = round(self.near_share * count) if not initial and self.near_share > 0 else 0
        index = torch.randint(len(points[0]), (count - near,), generator=generator)
        if near:
            chosen = self.near[k][torch.randint(len(self.near[k]), (near,), generator=generator)]
            index = torch.cat([chosen, index])
        return tuple(part[index] for part in points)

    def sample_feasibility(self, count: int, generator: torch.Generator) -> tuple[torch.Tensor, ...]:
        """A minibatch (tau, x, labels (B, C), known (B, C))."""
        index = torch.randint(len(self.feasibility[0]), (count,), generator=generator)
        return tuple(part[index] for part in self.feasibility)

    def sample_absent(self, count: int, generator: torch.Generator) -> tuple[torch.Tensor, ...] | None:
        """A minibatch (tau, x, the BVP's selected total, absent class) of the selected trajectories' points, None
        where every class exists at every state."""
        if self.absent is None:
            return None
        index = torch.randint(len(self.absent[0]), (count,), generator=generator)
        return tuple(part[index] for part in self.absent)

    def sample_order(self, count: int, generator: torch.Generator) -> tuple[torch.Tensor, ...] | None:
        """A minibatch (tau, x, winner class, loser class) of initial-state orders, None where there are none."""
        if self.order is None:
            return None
        index = torch.randint(len(self.order[0]), (count,), generator=generator)
        return tuple(part[index] for part in self.order)


def near_points(game: Game, states: np.ndarray, fraction: float) -> torch.Tensor:
    """Indices (M,) of the ceil(fraction N) of ``states`` (N, n) of lowest ``game.collision_margin``."""
    margin = np.asarray(game.collision_margin(states), dtype=np.float64)
    count = min(len(states), max(1, int(np.ceil(fraction * len(states)))))
    return torch.as_tensor(np.argsort(margin, kind="stable")[:count])


def control_error(game: Game, state: torch.Tensor, costate: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """mean |u*(x, p) - u*(x, lambda)| over points, players and controls: the closed-form optimal controls of a
    predicted costate p against those of the BVP's lambda ``(B, n), (B, 2, n), (B, 2, n) -> ()``."""
    return (game.optimal_control(state, costate) - game.optimal_control(state, target)).abs().mean()


def feasibility_weights(network: BranchValueNetwork, time_to_go: torch.Tensor, state: torch.Tensor) -> torch.Tensor:
    """w_k = p_k / mean_b p_k, p_k = sigmoid(feasibility logit k), no gradient: ``(B,), (B, n) -> (B, C)``."""
    with torch.no_grad():
        probability = torch.sigmoid(network.feasibility_logits(time_to_go, state))
    return probability / probability.mean(0, keepdim=True).clamp(min=1e-12)


def weighted_residual(game: Game, head: torch.nn.Module, time_to_go: torch.Tensor, state: torch.Tensor,
                      weight: torch.Tensor) -> torch.Tensor:
    """mean_b w_b mean_i |r_i| of the head's HJI residual r (hji_residual): ``(B,), (B, n), (B,) -> ()``."""
    return (weight[:, None] * hji_residual(game, head, time_to_go, state).abs()).mean()


def residual_terms(game: Game, network: BranchValueNetwork, time_to_go: torch.Tensor, state: torch.Tensor,
                   boundary_norm: str = "l1") -> dict[str, torch.Tensor]:
    """``residual_k`` (head k's feasibility-weighted L1 HJI residual) and ``boundary_k`` (phi(V_k(x, 0) - g(x))) of
    every head on collocation points ``(B,), (B, n)``."""
    weights = feasibility_weights(network, time_to_go, state)
    terms = {}
    for k, head in enumerate(network.heads):
        terms[f"residual_{k}"] = weighted_residual(game, head, time_to_go, state, weights[:, k])
        terms[f"boundary_{k}"] = boundary_loss(game, head, state, boundary_norm)
    return terms


def train(game: Game, settings: BranchSettings, trainer: Trainer, dataset: Dataset) -> None:
    """Minibatch Adam on every head's supervised loss, the feasibility BCE, the order and absence hinges for
    ``pretrain_iterations + iterations`` steps; with ``residual_weight > 0`` the last ``iterations`` add
    :func:`residual_terms` (HL's loop: the tau-window grows over ``growth_fraction`` of them). Head terms weighted 0
    are neither computed nor logged (the same steps: a zero-weighted term adds exact zeros to the gradients)."""
    network: BranchValueNetwork = trainer.modules["value"]
    points = BranchPoints(dataset, game, settings.collision_free_branches, settings.colliding_heads,
                          settings.near_share, settings.near_fraction)
    supervised = supervised_weights(settings)
    heads = range(len(network.heads))
    weights = {f"{name}_{k}": weight for k in heads for name, weight in supervised.items()}
    weights.update({f"initial_{name}_{k}": settings.initial_weight * weight for k in heads
                    for name, weight in supervised.items()})
    initial_costate = settings.initial_costate_head_weight
    if initial_costate is None:
        initial_costate = settings.initial_weight * settings.costate_head_weight
    weights.update({f"costate_head_{k}": settings.costate_head_weight for k in heads})
    weights.update({f"initial_costate_head_{k}": initial_costate for k in heads})
    weights.update({f"control_head_{k}": settings.control_head_weight for k in heads})
    weights.update(feasibility=settings.feasibility_weight, order=settings.order_weight, absent=settings.absent_weight)
    weights.update({f"residual_{k}": settings.residual_weight for k in heads})
    weights.update({f"boundary_{k}": settings.boundary_weight for k in heads})
    start = settings.pretrain_iterations
    on_initial = settings.initial_weight > 0 or (network.costate_heads and initial_costate > 0)
    sources = (("", False),) + ((("initial_", True),) if on_initial else ())  # (prefix, initial)
    for iteration in trainer.iterations(start + settings.iterations):
        terms = {}
        for k, head in enumerate(network.heads):
            for prefix, initial in sources:
                size = (settings.initial_batch_size or settings.batch_size) if initial else settings.batch_size
                batch = points.sample_head(k, size, trainer.generator, initial=initial)
                if batch is None:  # the class has no trajectory, so no initial state either
                    break
                time_to_go, state, value, costate = batch
                if any(weights[f"{prefix}{name}_{k}"] > 0 for name in supervised):  # a term weighted 0 is skipped
                    for name, term in supervised_losses(head, time_to_go, state, value,
                                                        costate if settings.costate_loss else None).items():
                        terms[f"{prefix}{name}_{k}"] = term
                fitted = weights[f"{prefix}costate_head_{k}"] > 0
                matched = not initial and weights[f"control_head_{k}"] > 0  # no control term on initial states
                if network.costate_heads and (fitted or matched):
                    predicted = network.costate_heads[k](time_to_go, state)
                    if fitted:
                        error = torch.linalg.vector_norm(predicted - costate, dim=-1)
                        terms[f"{prefix}costate_head_{k}"] = error.mean()
                    if matched:
                        terms[f"control_head_{k}"] = control_error(game, state, predicted, costate)
        time_to_go, state, labels, known = points.sample_feasibility(settings.batch_size, trainer.generator)
        logits = network.feasibility_logits(time_to_go, state)
        bce = torch.nn.functional.binary_cross_entropy_with_logits(logits, labels, reduction="none")
        terms["feasibility"] = (bce * known).sum() / known.sum().clamp(min=1.0)
        order = points.sample_order(settings.batch_size, trainer.generator) if settings.order_weight > 0 else None
        if order is not None:
            time_to_go, state, winners, losers = order
            totals = network.head_values(time_to_go, state).sum(-1)
            rows = torch.arange(len(winners))
            margin = settings.order_margin
            terms["order"] = torch.relu(totals[rows, winners] - totals[rows, losers] + margin).mean()
        absent = points.sample_absent(settings.batch_size, trainer.generator) if settings.absent_weight > 0 else None
        if absent is not None:
            time_to_go, state, selected_total, classes = absent
            below = []  # each head on its own absent points alone
            for k, head in enumerate(network.heads):
                rows = classes == k
                if rows.any():
                    total = head(time_to_go[rows], state[rows]).sum(-1)
                    below.append(selected_total[rows] + settings.absent_margin - total)
            terms["absent"] = torch.relu(torch.cat(below)).mean()
        if settings.residual_weight > 0 and iteration >= start:
            tau_max = window(iteration, start, settings.iterations, settings.growth_fraction, game.horizon)
            time_to_go, state = sample_collocation(game, settings.collocation_size, tau_max, trainer.generator,
                                                   settings.collocation_domain)
            terms.update(residual_terms(game, network, time_to_go, state, settings.boundary_norm))
        trainer.step(terms, weights)
