"""A markdown table of ``hjgames evaluate`` outputs, one row per run: results tables written by code, not by hand.

    python -m training.experiments.metrics_table "C2 = 0=runs/eval_a" "C2 = 0.3=runs/eval_b" --out table.md

Each argument is ``LABEL=FOLDER`` (a folder holding ``metrics.json``). Columns: the test set, avoidable
collisions (closed-loop collisions of the collision-free equilibria) over collision-free equilibria with the rate,
value MAE over collision-free equilibria and over all trajectories (the paper's measure), MAE at tau = T (mean and
median), the control MAE over collision-free equilibria and the closed loop's realised cost less the equilibrium's
(mean over the collision-free equilibria, player 1 / player 2; what selection settings such as the hysteresis change).
"""

from __future__ import annotations

import argparse
import json
import pathlib

from training.runtime import atomic

COLUMNS = ("run", "set", "avoidable col.", "value MAE", "value MAE, all trajectories", "MAE at tau = T (median)",
           "control MAE", "realised - equilibrium cost")


def row(label: str, metrics: dict) -> list[str]:
    """The table cells of one run's metrics (``metrics.json`` of ``hjgames evaluate``)."""
    free = metrics["n_collision_free_equilibria"]
    avoidable = round(metrics["collision_rate"] * free)
    return [label, pathlib.Path(str(metrics.get("test_set", "?"))).name,
            f"{avoidable} / {free} ({100 * metrics['collision_rate']:.2f} %)",
            f"{metrics['value_mae_collision_free']:.3g}", f"{metrics['value_mae']:.3g}",
            f"{metrics['initial_value_mae_collision_free']:.3g} "
            f"({metrics['initial_value_error_median_collision_free']:.3g})",
            f"{metrics['control_mae_collision_free']:.3g}", _gap(metrics.get("cost_gap_mean_collision_free"))]


def _gap(gap: list[float] | None) -> str:
    """The per-player cost gap cell: ``"g1 / g2"``, or ``"-"`` for metrics without one."""
    return "-" if gap is None else " / ".join(f"{value:.3g}" for value in gap)


def table(runs: list[tuple[str, dict]]) -> str:
    """The markdown table of (label, metrics) pairs, in order."""
    lines = ["| " + " | ".join(COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    lines += ["| " + " | ".join(row(label, metrics)) + " |" for label, metrics in runs]
    return "\n".join(lines) + "\n"


def parse(argument: str) -> tuple[str, dict]:
    """``LABEL=FOLDER`` -> (label, the folder's metrics); a clear error for a malformed one or a missing file."""
    label, separator, folder = argument.rpartition("=")
    if not separator or not label:
        raise SystemExit(f"metrics_table: {argument!r} is not LABEL=FOLDER")
    path = pathlib.Path(folder) / "metrics.json"
    if not path.is_file():
        raise SystemExit(f"metrics_table: no {path} (run `hjgames evaluate --out {folder}` first)")
    return label, json.loads(path.read_text())


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", help="LABEL=FOLDER of an `hjgames evaluate --out FOLDER`")
    parser.add_argument("--out", default=None, help="markdown file to write (default: print)")
    args = parser.parse_args(argv)
    text = table([parse(argument) for argument in args.runs])
    if args.out:
        atomic.write_bytes(args.out, text.encode())
    print(text, end="")


if __name__ == "__main__":
    main()
