"""Figures of an RL baseline campaign over seeds: per run group and match, mean and [min, max] of every score.

A *group* is one algorithm, budget and variant of a case (``<case>/<group>/seed<k>/``); its runs differ by seed
only. Rates are pooled over the seeds for one Wilson interval (k and n summed) beside the per-seed spread.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

from training.experiments.intervals import wilson_interval


@dataclasses.dataclass(frozen=True)
class Spread:
    """Mean, min and max of one figure over the seeds of a group."""

    mean: float
    low: float
    high: float

    @classmethod
    def of(cls, values) -> Spread:
        values = np.asarray(values, dtype=np.float64)
        return cls(float(values.mean()), float(values.min()), float(values.max()))


@dataclasses.dataclass(frozen=True)
class MatchSummary:
    """One match of a group over its seeds: rates and each player's cost gap."""

    seeds: int
    avoidable_rate: Spread
    collisions: int  # avoidable collisions summed over seeds
    trials: int  # collision-free states summed over seeds
    raw_fraction: Spread
    cost_gap: tuple[Spread, Spread]

    @property
    def interval(self) -> tuple[float, float]:
        """Wilson 95 % interval of the pooled avoidable collision rate."""
        return wilson_interval(self.collisions, self.trials)

    @classmethod
    def of(cls, matches: list[dict]) -> MatchSummary:
        """Summary of the same match's benchmark outcomes in several runs."""
        free = [match["collision_free_states"] for match in matches]
        rates = [match["avoidable_collision_rate"] if states else np.nan for match, states in zip(matches, free)]
        gaps = np.array([match["cost_gap_mean"] if match["cost_gap_mean"] is not None else [np.nan, np.nan]
                         for match in matches])
        return cls(len(matches), Spread.of(rates), sum(match["avoidable_collisions"] for match in matches), sum(free),
                   Spread.of([match["raw_collision_fraction"] for match in matches]),
                   (Spread.of(gaps[:, 0]), Spread.of(gaps[:, 1])))


@dataclasses.dataclass(frozen=True)
class Group:
    """The runs of one algorithm, budget and variant on one case: records, scores and curve files, by seed."""

    case: str
    name: str
    records: tuple[dict, ...]
    scores: tuple[dict | None, ...]
    curves: tuple[Path, ...]

    @property
    def settings(self) -> dict:
        """The settings of the first seed (the others differ by seed only)."""
        return self.records[0]["settings"]

    @property
    def algo(self) -> str:
        return self.settings["algo"]

    @property
    def steps(self) -> int:
        return int(self.settings["steps"])

    @property
    def seeds(self) -> list[int]:
        return [record["settings"]["seed"] for record in self.records]

    def wall(self) -> Spread:
        """Training wall-clock seconds over the seeds."""
        return Spread.of([record["train_wall_s"] for record in self.records])

    def rate(self) -> Spread:
        """Training timesteps per wall-clock second over the seeds."""
        return Spread.of([record["timesteps"] / record["train_wall_s"] for record in self.records])

    def matches(self) -> dict[str, MatchSummary]:
        """Match name -> summary over the seeds that were scored."""
        scored = [score["matches"] for score in self.scores if score is not None]
        if not scored:
            return {}
        return {name: MatchSummary.of([matches[name] for matches in scored]) for name in scored[0]
                if all(name in matches for matches in scored)}


def read_json(path: Path) -> dict | None:
    """The JSON at ``path``, or None where there is no file."""
    return json.loads(path.read_text()) if path.is_file() else None


def load_groups(campaign: str | Path, scores: str = "scores.json") -> dict[str, list[Group]]:
    """Case label -> its groups (finished runs only), from a campaign folder."""
    campaign = Path(campaign)
    cases: dict[str, list[Group]] = {}
    for case_folder in sorted(path for path in campaign.iterdir() if path.is_dir()):
        groups = []
        for group_folder in sorted(path for path in case_folder.iterdir() if path.is_dir()):
            runs = sorted((path.parent for path in group_folder.glob("seed*/run.json")),
                          key=lambda folder: int(folder.name.removeprefix("seed")))
            if runs:
                groups.append(Group(case_folder.name, group_folder.name,
                                    tuple(read_json(run / "run.json") for run in runs),
                                    tuple(read_json(run / scores) for run in runs),
                                    tuple(run / "curve.csv" for run in runs)))
        if groups:
            cases[case_folder.name] = sorted(groups, key=lambda group: (group.algo, group.steps, group.name))
    return cases


def reference_matches(campaign: str | Path, case: str) -> dict[str, MatchSummary]:
    """The value policies' and idle self-play of a case (one evaluation each, so min = max = mean)."""
    scores = read_json(Path(campaign) / case / "reference_scores.json")
    if scores is None:
        return {}
    return {name: MatchSummary.of([match]) for name, match in scores["matches"].items()}


def reference_set(campaign: str | Path, case: str) -> dict | None:
    """The reference set description the case was scored on."""
    scores = read_json(Path(campaign) / case / "reference_scores.json")
    return None if scores is None else scores["reference_set"]


__all__ = ["Group", "MatchSummary", "Spread", "load_groups", "reference_matches", "reference_set"]
