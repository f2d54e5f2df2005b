"""Is the BVP's costate the gradient of the equilibrium value? Central differences of V_i(0, x0) over x0.

    python -m training.experiments.costate_gradient --types a,a --count 20 --out results/intersection/costate_gradient.md

For seeded X_GT states: the lowest-cost equilibrium from x0 (its class k), then the class-k equilibrium from
x0 +- h e_j for every state coordinate j, and the gap || dV_i/dx0 - lambda_i(0) || / || dV_i/dx0 || per player, with
dV_i/dx0 by central differences. The supervised losses (SL, HL, branch) ask a value network's gradient to match
lambda. In an open-loop Nash equilibrium lambda_i(0) is the derivative of player i's cost with the other player's
control held as a function of time (Pontryagin: player i's own problem); the equilibrium value also moves with
the other player's equilibrium control, dV_i/dx0 = lambda_i(0) + (dJ_i/du_j)(du_j/dx0), so the two differ wherever
the other player's response changes player i's cost. A gap near 0 would make the costate term consistent with the
value term; a large one means the two terms pull a value network two ways.
"""

from __future__ import annotations

import argparse
import dataclasses
import pathlib
import shlex
import sys

import numpy as np

from hjgames_env.games import make_game, sample_states
from training.runtime.atomic import write_bytes


@dataclasses.dataclass(frozen=True)
class GradientGap:
    """One state: its class, dV/dx0 and lambda(0) (each ``(2, n)``) and the relative gap per player ``(2,)``."""

    x0: np.ndarray
    interaction_class: int
    gradient: np.ndarray
    costate: np.ndarray

    @property
    def gap(self) -> np.ndarray:
        """|| dV_i/dx0 - lambda_i(0) || / || dV_i/dx0 || for each player."""
        return (np.linalg.norm(self.gradient - self.costate, axis=1)
                / np.maximum(np.linalg.norm(self.gradient, axis=1), 1e-12))


def value_gradient(game, x0: np.ndarray, step: float = 1e-2, **settings) -> GradientGap | None:
    """dV/dx0 of the lowest-cost equilibrium's class by central differences and its lambda(0); None where the
    equilibrium or a class-k neighbour fails to converge."""
    from training.groundtruth.bvp import solve_equilibrium

    start = np.zeros(1)
    base = solve_equilibrium(game, x0, branches=True, **settings)
    if not base.converged:
        return None
    k = base.interaction_class
    gradient = np.zeros((2, len(x0)))
    for j in range(len(x0)):
        values = []
        for sign in (1.0, -1.0):
            shifted = solve_equilibrium(game, x0 + sign * step * np.eye(len(x0))[j], branches=True, **settings)
            branch = shifted.branches.get(k)
            if branch is None or not branch.converged:
                return None
            values.append(branch.sample(start)["value"][0])
        gradient[:, j] = (values[0] - values[1]) / (2.0 * step)
    return GradientGap(np.asarray(x0), int(k), gradient, base.sample(start)["costate"][0])


def _quartiles(values: np.ndarray) -> str:
    """'median [25 %, 75 %] (max)' of ``values``."""
    low, middle, high = np.percentile(values, [25, 50, 75])
    return f"{middle:.3f} [{low:.3f}, {high:.3f}] ({values.max():.3f})"


def report(gaps: list[GradientGap], game, command: str, source: str) -> str:
    """Markdown: the per-player gap (median, quartiles, max) over the states, by class and per state."""
    classes = game.interaction_classes
    lines = [f"# Costate against the gradient of the equilibrium value ({game.name} {tuple(game.types)})", "",
             f"Command: `{command}`", "", f"States: {source}; {len(gaps)} with every neighbour converged in the same "
             "class. Gap: || dV_i/dx0 - lambda_i(0) || / || dV_i/dx0 ||, dV/dx0 by central differences of the "
             "class's equilibrium value; the player who passes first leads, the other yields.", "",
             "| class | states | leader's gap: median [25 %, 75 %] (max) | yielder's gap: median [25 %, 75 %] (max) |",
             "|---|---|---|---|"]
    for k, name in enumerate(classes):
        members = [g for g in gaps if g.interaction_class == k]
        if not members:
            continue
        gap = np.array([g.gap for g in members])  # (S, 2): player order
        leader, yielder = gap[:, k], gap[:, 1 - k]  # class k: player k passes first
        lines.append(f"| {name} | {len(members)} | {_quartiles(leader)} | {_quartiles(yielder)} |")
    lines += ["", "| x0 | class | dV_1/dx0 | lambda_1(0) | dV_2/dx0 | lambda_2(0) | gaps |", "|---|---|---|---|---|---|---|"]
    fmt = lambda a: "(" + ", ".join(f"{v:.2f}" for v in a) + ")"  # noqa: E731
    for g in gaps:
        lines.append(f"| {fmt(g.x0)} | {g.interaction_class} | {fmt(g.gradient[0])} | {fmt(g.costate[0])} | "
                     f"{fmt(g.gradient[1])} | {fmt(g.costate[1])} | {fmt(g.gap)} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    """The command line of the module docstring."""
    from tqdm import tqdm

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--types", default="a,a")
    parser.add_argument("--count", type=int, default=20, help="X_GT states")
    parser.add_argument("--seed", type=int, default=5)
    parser.add_argument("--step", type=float, default=1e-2, help="central-difference step h (state units)")
    parser.add_argument("--out", required=True, help="markdown report")
    args = parser.parse_args(argv)
    if args.count < 1 or not args.step > 0:
        raise SystemExit("--count must be >= 1 and --step > 0")
    game = make_game("intersection", types=tuple(args.types.split(",")))
    states = sample_states(game, "gt", args.count, np.random.default_rng(args.seed))
    gaps = [gap for x0 in tqdm(states, desc="states") if (gap := value_gradient(game, x0, args.step)) is not None]
    command = "python -m training.experiments.costate_gradient " + shlex.join(sys.argv[1:] if argv is None else argv)
    text = report(gaps, game, command, f"{args.count} X_GT draws, seed {args.seed}")
    out = pathlib.Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_bytes(out, text.encode())
    print(text, end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
