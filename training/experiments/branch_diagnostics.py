"""Where a branch model's initial-state value error comes from: the class it selects, or the selected head.

    python -m training.experiments.branch_diagnostics DATASET CHECKPOINT [CHECKPOINT ...]

For the collision-free converged equilibria of a BVP set (validation or test): how many initial states select
another interaction class than the equilibrium's (``game.interaction_class`` of its trajectory), the value MAE at
tau = T over the states of the right class and of the wrong one, the share of the MAE the wrong ones carry, and the
value MAE along the trajectories against time. With ``--branches DATA`` (a dataset made with ``hjgames data
--branches``, e.g. the training data), at its initial states and per class: each head's error of the class's
predicted total on the class's collision-free and colliding equilibria, and where the class has no equilibrium, how
often it counts as feasible and how often it would then undercut the BVP's selection (its candidate's total below
the selected equilibrium's): the two ways a wrong class wins the argmin. With ``--closed-loop``, the rollouts of
``hjgames evaluate`` (the checkpoint's own selection settings, hysteresis included): how often the argmin's class
changes along the rollouts that collide where the BVP's equilibrium does not, and along those that pass, and for
each colliding rollout the equilibrium's least collision margin (between its stored points too, as
:func:`least_margin` interpolates) against the rollout's: a grazing equilibrium (a margin of millimetres) is missed by
small control errors, a selection error by more.
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

from hjgames_env.games import game_from_parameters
from training.groundtruth.dataset import Dataset


@dataclasses.dataclass(frozen=True)
class SelectionReport:
    """Initial-state selection and value errors of one branch value function on one set."""

    states: int
    wrong: int  # initial states whose selected class is not the equilibrium's
    initial_mae: float  # mean over states and players of |V(T, x0) - V_BVP|
    right_mae: float  # the same over the states of the right class
    wrong_mae: float  # ... and of the wrong one (nan where there is none)
    wrong_share: float  # sum of the wrong states' errors over the sum of all
    mae_by_time: np.ndarray  # (K,): value MAE at each time of the BVP grid, over states and players
    times: np.ndarray  # (K,)


def selection_report(value_function, dataset: Dataset) -> SelectionReport:
    """The :class:`SelectionReport` of ``value_function`` (``selected`` and ``value_and_costate``) on ``dataset``."""
    game = game_from_parameters(dataset.metadata["game"])
    kept = dataset.converged.astype(bool) & ~dataset.collision.astype(bool)
    x, values = dataset.x[kept], dataset.value[kept]  # (B, K, n), (B, K, 2)
    times = np.asarray(dataset.t[0] if dataset.t.ndim > 1 else dataset.t)
    truth = game.interaction_class(times, x)
    start = np.full(len(x), game.horizon)
    wrong = value_function.selected(start, x[:, 0]) != truth
    predicted, _ = value_function.value_and_costate(np.repeat((game.horizon - times)[None], len(x), 0).ravel(),
                                                    x.reshape(-1, x.shape[-1]))
    errors = np.abs(predicted.reshape(values.shape) - values)  # (B, K, 2)
    initial = errors[:, 0].mean(-1)
    return SelectionReport(
        states=len(x), wrong=int(wrong.sum()), initial_mae=float(initial.mean()),
        right_mae=float(initial[~wrong].mean()) if (~wrong).any() else float("nan"),
        wrong_mae=float(initial[wrong].mean()) if wrong.any() else float("nan"),
        wrong_share=float(initial[wrong].sum() / max(initial.sum(), 1e-300)),
        mae_by_time=errors.mean((0, 2)), times=times)


@dataclasses.dataclass(frozen=True)
class BranchDataReport:
    """Per class (C,) at the initial states of a dataset with branches: head errors, absent classes' feasibility."""

    clean: np.ndarray  # states where the class's equilibrium is collision-free
    clean_bias: np.ndarray  # mean over them of (predicted - BVP) total cost (both players), the class's clean head
    clean_mae: np.ndarray  # mean |predicted - BVP| total there
    colliding: np.ndarray  # states where the class's equilibrium collides
    colliding_bias: np.ndarray  # the same with the head that holds it (head k + C with colliding heads, else k)
    colliding_mae: np.ndarray
    absent: np.ndarray  # states where the class has no converged equilibrium
    absent_feasible: np.ndarray  # ... of which the model counts it feasible
    undercuts: np.ndarray  # ... and its candidate's total (plus the colliding margin) is below the BVP's selection


def branch_data_report(values: np.ndarray, logits: np.ndarray, logit_threshold: float, colliding_margin: float,
                       dataset: Dataset) -> BranchDataReport:
    """The :class:`BranchDataReport` from every head's values ``(B, H, 2)`` and feasibility logits ``(B, H)`` at the
    dataset's initial states (H = C heads, or 2C with colliding heads: head k + C for class k's colliding side)."""
    from controllers.branch import candidate_heads

    extras = dataset.extras
    if "branch_converged" not in extras or "branch_collision" not in extras:
        raise ValueError("the dataset has no branch arrays: make it with `hjgames data --branches`")
    exists, collides = extras["branch_converged"].astype(bool), extras["branch_collision"].astype(bool)
    truth = extras["branch_value"][:, :, 0].sum(-1)  # (B, C) total cost of each class's equilibrium
    classes, totals = exists.shape[1], values.sum(-1)
    colliding_head = np.arange(classes) + (classes if values.shape[1] == 2 * classes else 0)
    errors = {side: totals[:, heads] - truth for side, heads in (("clean", np.arange(classes)),
                                                                  ("colliding", colliding_head))}
    heads, candidate_logits = candidate_heads(logits, classes)
    rows = np.arange(len(heads))[:, None]
    candidates = totals[rows, heads] + colliding_margin * (heads >= classes)
    feasible = candidate_logits > logit_threshold
    selected = np.where(exists, truth, np.inf).min(1)  # the BVP's: the cheapest converged class equilibrium
    absent = ~exists

    def mean(values, mask):
        return np.array([values[mask[:, k], k].mean() if mask[:, k].any() else np.nan for k in range(classes)])

    clean, colliding = exists & ~collides, exists & collides
    return BranchDataReport(
        clean=clean.sum(0), clean_bias=mean(errors["clean"], clean), clean_mae=mean(np.abs(errors["clean"]), clean),
        colliding=colliding.sum(0), colliding_bias=mean(errors["colliding"], colliding),
        colliding_mae=mean(np.abs(errors["colliding"]), colliding), absent=absent.sum(0),
        absent_feasible=(absent & feasible).sum(0),
        undercuts=(absent & feasible & (candidates < selected[:, None])).sum(0))


@dataclasses.dataclass(frozen=True)
class SwitchReport:
    """How often the argmin's class changes along closed-loop rollouts, split by whether they collide (over the
    states whose BVP equilibrium is collision-free)."""

    colliding: int  # rollouts that collide
    passing: int  # rollouts that do not
    colliding_switches: float  # mean number of steps at which the argmin's class changes, colliding rollouts
    passing_switches: float
    colliding_switching: float  # share of the colliding rollouts whose argmin changes at least once
    passing_switching: float
    colliding_states: np.ndarray  # (c,) int: the colliding rollouts' indices in the set
    equilibrium_margins: np.ndarray  # (c,): their equilibria's least collision margins (least_margin)
    rollout_margins: np.ndarray  # (c,): the rollouts' own (negative: they entered the collision set)
    state_switches: np.ndarray  # (c,) int: the argmin's class changes along each
    free_margins: np.ndarray  # (F,): the least margins of every collision-free equilibrium of the set


def least_margin(game, states: np.ndarray, samples: int = 20) -> np.ndarray:
    """min over t of game.collision_margin along trajectories ``(M, K, n) -> (M,)``, each of the K - 1 intervals
    sampled at ``samples`` points of the straight line between its ends (the rollouts' collision check samples a
    step as finely)."""
    weights = (np.arange(samples) / samples)[:, None]
    inner = states[:, :-1, None, :] * (1.0 - weights) + states[:, 1:, None, :] * weights  # (M, K - 1, S, n)
    points = np.concatenate([inner.reshape(len(states), -1, states.shape[-1]), states[:, -1:]], axis=1)
    return np.asarray(game.collision_margin(points)).min(-1)


def switch_report(policy, dataset: Dataset) -> SwitchReport:
    """The :class:`SwitchReport` of a branch ``policy`` (a ValuePolicy) rolled out from ``dataset``'s states."""
    from training.experiments.evaluation import evaluate

    evaluation = evaluate(policy, dataset)
    states = evaluation.rollout.states  # (M, K + 1, n)
    count, steps, n = states.shape
    time_to_go = np.broadcast_to(policy.game.horizon - evaluation.rollout.times, (count, steps)).reshape(-1)
    classes = policy.value_function.selected(time_to_go, states.reshape(-1, n)).reshape(count, steps)
    switches = (np.diff(classes, axis=1) != 0).sum(1)
    free = ~evaluation.bvp_collision
    colliding, passing = free & evaluation.rollout.collision, free & ~evaluation.rollout.collision
    mean = lambda values: float(values.mean()) if values.size else float("nan")  # noqa: E731
    margins = least_margin(policy.game, np.asarray(dataset.x)[evaluation.used])
    indices = np.flatnonzero(colliding)
    return SwitchReport(int(colliding.sum()), int(passing.sum()), mean(switches[colliding]), mean(switches[passing]),
                        mean(switches[colliding] > 0), mean(switches[passing] > 0),
                        np.flatnonzero(evaluation.used)[indices], margins[indices],
                        np.asarray(evaluation.rollout.margin)[indices], switches[indices], margins[free])


def value_function_branch_report(value_function, dataset: Dataset) -> BranchDataReport:
    """:func:`branch_data_report` of a branch value function (``controllers.branch.BranchValueFunction``)."""
    x0 = dataset.x0
    time_to_go = np.full(len(x0), value_function.game.horizon)
    values, _, _ = value_function.branches(time_to_go, x0)
    network = value_function.network
    return branch_data_report(values, value_function.feasibility_function(time_to_go, x0),
                              network.feasibility_logit_threshold, network.colliding_margin, dataset)


def main() -> None:
    """The command line of the module docstring."""
    from controllers import ValuePolicy

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dataset", help="a BVP set (hjgames data), e.g. a validation set")
    parser.add_argument("checkpoints", nargs="+", help="branch checkpoints")
    parser.add_argument("--every", type=float, default=0.1, help="seconds between the printed MAE-by-time figures")
    parser.add_argument("--branches", default=None,
                        help="a dataset with branches (e.g. the training data): each class's head errors and "
                             "absent classes there")
    parser.add_argument("--closed-loop", action="store_true",
                        help="roll the checkpoints out from the set's states and count the argmin's class changes "
                             "along the colliding and the passing rollouts")
    args = parser.parse_args()
    dataset = Dataset.load(args.dataset)
    branches = Dataset.load(args.branches) if args.branches else None
    for checkpoint in args.checkpoints:
        policy = ValuePolicy.load(checkpoint)
        value_function = policy.value_function
        report = selection_report(value_function, dataset)
        print(f"{checkpoint}: {report.states} states, {report.wrong} select another class "
              f"({100 * report.wrong / report.states:.1f} %); MAE at tau = T {report.initial_mae:.3g} (right class "
              f"{report.right_mae:.3g}, wrong {report.wrong_mae:.3g}; {100 * report.wrong_share:.0f} % of it from the "
              "wrong ones)")
        stride = max(1, int(round(args.every / float(report.times[1] - report.times[0]))))
        print("  MAE by time: " + ", ".join(f"t={t:.1f} s {mae:.3g}" for t, mae in
                                            zip(report.times[::stride], report.mae_by_time[::stride])))
        if branches is not None:
            data = value_function_branch_report(value_function, branches)
            for k in range(len(data.clean)):
                print(f"  {args.branches}, class {k} at tau = T: clean {data.clean[k]} (total error mean "
                      f"{data.clean_bias[k]:.3g}, MAE {data.clean_mae[k]:.3g}), colliding {data.colliding[k]} (mean "
                      f"{data.colliding_bias[k]:.3g}, MAE {data.colliding_mae[k]:.3g}), absent {data.absent[k]}: "
                      f"{data.absent_feasible[k]} called feasible, {data.undercuts[k]} of them undercut the BVP's "
                      "selection")
        if args.closed_loop:
            loop = switch_report(policy, dataset)
            print(f"  closed loop: {loop.colliding} rollouts collide (argmin class changes: mean "
                  f"{loop.colliding_switches:.3g}, {100 * loop.colliding_switching:.0f} % change at all), "
                  f"{loop.passing} pass (mean {loop.passing_switches:.3g}, {100 * loop.passing_switching:.0f} %)")
            print(f"    collision-free equilibria whose least collision margin is below 0.005 / 0.01 / 0.05: "
                  + " / ".join(str(int((loop.free_margins < bound).sum())) for bound in (0.005, 0.01, 0.05))
                  + f" of {len(loop.free_margins)}")
            for state, equilibrium, closed, changes in zip(loop.colliding_states, loop.equilibrium_margins,
                                                           loop.rollout_margins, loop.state_switches):
                print(f"    state {state}: the equilibrium's least collision margin {equilibrium:.4g}, the "
                      f"rollout's {closed:.4g}, {changes} class changes")


if __name__ == "__main__":
    main()
