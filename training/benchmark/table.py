"""The benchmark results of a folder as one markdown table, written by code from its ``*.json`` files.

Beside each shipped checkpoint's score it shows the figure its own evaluation row recorded on the same domain (the
checkpoint's metadata from ``hjgames record --ship``, copied into the result's agent description).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from training.runtime.atomic import write_bytes

HEADER = ("| reference set | player_0 | player_1 | avoidable col. | Wilson 95 % | raw col. | cost gap (mean) "
          "| evaluation row |", "|---|---|---|---|---|---|---|---|")


def _percent(value: float | None) -> str:
    return "n/a" if value is None else f"{100 * value:.2f} %"


def evaluation_row(result: dict) -> str:
    """The shipped checkpoint's own recorded collision rate on the same domain, where both players are one."""
    agents = result["agents"]
    first = agents["player_0"]
    if first.get("kind") != "pretrained" or agents["player_1"] != first:
        return "-"
    test = first.get("evaluation_rows", {}).get(result["reference_set"]["domain"])
    if test is None or test.get("collision_rate") is None:
        return "-"
    free = test["n_collision_free_equilibria"]
    swapped = ", players swapped" if test.get("swap_players") else ""
    return f"{_percent(test['collision_rate'])} ({round(test['collision_rate'] * free)}/{free}), raw " \
           f"{test['n_closed_loop_collision']}/{test['n_states']} ({test['test_set']}{swapped})"


def row(result: dict) -> str:
    """One markdown row of a benchmark result."""
    interval = result["avoidable_collision_interval"]
    gaps = result["cost_gap_mean"]
    cells = [
        result["reference_set"]["name"], result["agents"]["player_0"]["spec"], result["agents"]["player_1"]["spec"],
        f"{_percent(result['avoidable_collision_rate'])} ({result['avoidable_collisions']}/"
        f"{result['collision_free_states']})",
        "n/a" if interval is None else f"[{_percent(interval[0])}, {_percent(interval[1])}]",
        f"{_percent(result['raw_collision_fraction'])} ({result['closed_loop_collisions']}/{result['states']})",
        "n/a" if gaps is None else ", ".join(f"{gap:.3g}" for gap in gaps),
        evaluation_row(result),
    ]
    return "| " + " | ".join(cells) + " |"


def markdown(results: list[dict]) -> str:
    """The table of ``results``, ordered by reference set and agents, with the reference sets' versions."""
    results = sorted(results, key=lambda item: (item["reference_set"]["name"], item["agents"]["player_0"]["spec"],
                                                item["agents"]["player_1"]["spec"]))
    versions = sorted({result["reference_set"]["version"] for result in results})
    lines = ["# Benchmark", "",
             "Written by `hjgames benchmark --table` from the JSON files here (each from `hjgames benchmark ... "
             "--out`); do not edit by hand. Avoidable col.: closed-loop collisions among the states whose "
             "equilibrium converged and is collision-free; raw col.: among all converged states; cost gap: each "
             "player's mean J_i - V_i over the converged states; evaluation row: the shipped checkpoint's recorded "
             "avoidable and raw collisions on its test set (`hjgames record`), for comparison. "
             f"Reference sets version {', '.join(versions) or '-'}.", "",
             *HEADER, *(row(result) for result in results)]
    return "\n".join(lines) + "\n"


def write_table(folder: str | os.PathLike) -> Path:
    """Write ``folder/README.md`` from the benchmark results ``folder/*.json``; returns its path."""
    folder = Path(folder)
    results = [json.loads(path.read_text()) for path in sorted(folder.glob("*.json"))]
    path = folder / "README.md"
    write_bytes(path, markdown(results).encode())
    return path
