"""Where a branch model's initial-state value error comes from: the class it selects, or the selected head.

    python -m training.experiments.branch_diagnostics DATASET CHECKPOINT [CHECKPOINT ...]

For the collision-free converged equilibria of a BVP set (validation or test): how many initial states select
another interaction class than the equilibrium's (``game.interaction_class`` of its trajectory), the value MAE at
tau = T over the states of the right class and of the wrong one, the share of the MAE the wrong ones carry, and the
value MAE along the trajectories against time.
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


def main() -> None:
    """The command line of the module docstring."""
    from controllers import ValuePolicy

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dataset", help="a BVP set (hjgames data), e.g. a validation set")
    parser.add_argument("checkpoints", nargs="+", help="branch checkpoints")
    parser.add_argument("--every", type=float, default=0.1, help="seconds between the printed MAE-by-time figures")
    args = parser.parse_args()
    dataset = Dataset.load(args.dataset)
    for checkpoint in args.checkpoints:
        report = selection_report(ValuePolicy.load(checkpoint).value_function, dataset)
        print(f"{checkpoint}: {report.states} states, {report.wrong} select another class "
              f"({100 * report.wrong / report.states:.1f} %); MAE at tau = T {report.initial_mae:.3g} (right class "
              f"{report.right_mae:.3g}, wrong {report.wrong_mae:.3g}; {100 * report.wrong_share:.0f} % of it from the "
              "wrong ones)")
        stride = max(1, int(round(args.every / float(report.times[1] - report.times[0]))))
        print("  MAE by time: " + ", ".join(f"t={t:.1f} s {mae:.3g}" for t, mae in
                                            zip(report.times[::stride], report.mae_by_time[::stride])))


if __name__ == "__main__":
    main()
