"""A grid of RL baseline runs (games x algorithm x budget x seeds), trained one after another, resumable.

A run owns ``<out>/<case>/<algo>_<variant>/seed<seed>/``, the folder :func:`training.experiments.baselines.train`
writes (``model.zip``, ``curve.csv``, ``run.json`` last). A rerun skips every run whose ``run.json`` records the same
settings and resumes the others from their checkpoints. A case is a game with its parameters (``intersection:a,a``
for types (a, a)); a variant is a name for settings changed from :class:`BaselineSettings`' defaults.

    python -m training.experiments.baseline_campaign --out runs/baselines/refresh --algo ppo --steps 1000000 \\
        --seeds 0 1 2 --cases intersection:a,a intersection:na,na narrow_road lane_change two_drones
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
import typing
from pathlib import Path

from training.experiments.baselines import BaselineSettings, train


@dataclasses.dataclass(frozen=True)
class Case:
    """A game and its parameters as the campaign names them: ``game`` or ``game:type,type``."""

    game: str
    types: tuple[str, str] | None = None

    @classmethod
    def parse(cls, text: str) -> Case:
        """``"intersection:a,na"`` -> Case("intersection", ("a", "na")); ``"narrow_road"`` -> no types."""
        game, _, types = text.partition(":")
        return cls(game, tuple(types.split(",")) if types else None)

    @property
    def label(self) -> str:
        """Folder name: the game name, then the types (``intersection_a_a``)."""
        return "_".join([self.game, *(self.types or ())])


@dataclasses.dataclass(frozen=True)
class CampaignRun:
    """One run of the grid: its case, variant name, settings and folder."""

    case: Case
    variant: str
    settings: BaselineSettings
    folder: Path

    def finished(self) -> bool:
        """Whether the folder's ``run.json`` records these settings."""
        record = self.folder / "run.json"
        return record.is_file() and json.loads(record.read_text())["settings"] == self.settings.record()


def budget_label(steps: int) -> str:
    """``1000000`` -> ``"1M"``, ``200000`` -> ``"200k"``, others as digits."""
    for unit, size in (("M", 10**6), ("k", 10**3)):
        if steps % size == 0:
            return f"{steps // size}{unit}"
    return str(steps)


def parse_change(text: str) -> tuple[str, typing.Any]:
    """``"field=value"`` -> (field, value typed as :class:`BaselineSettings` declares it); ValueError otherwise."""
    name, separator, value = text.partition("=")
    hints = typing.get_type_hints(BaselineSettings)
    if not separator or name not in hints or name in ("algo", "game", "types", "steps", "seed"):
        raise ValueError(f"expected FIELD=VALUE with FIELD a BaselineSettings hyperparameter, got {text!r}")
    kind = hints[name]
    if value == "None":
        return name, None
    if kind in (int, float, str):
        return name, kind(value)
    if typing.get_origin(kind) is tuple:
        return name, tuple(int(part) for part in value.split(","))
    return name, int(value)  # int | None


def campaign_runs(out: Path, cases: list[Case], algo: str, steps: int, seeds: list[int], variant: str = "default",
                  changes: dict | None = None) -> list[CampaignRun]:
    """The grid's runs in training order (case by case, seed by seed)."""
    runs = []
    for case in cases:
        for seed in seeds:
            settings = BaselineSettings(algo=algo, game=case.game, types=case.types, steps=steps, seed=seed,
                                        **(changes or {}))
            name = f"{algo}_{budget_label(steps)}" + ("" if variant == "default" else f"_{variant}")
            runs.append(CampaignRun(case, variant, settings, out / case.label / name / f"seed{seed}"))
    return runs


def run_campaign(runs: list[CampaignRun], checkpoint_every: int = 1_000_000) -> list[dict]:
    """Train every unfinished run in order; the run records of all of them."""
    records = []
    for run in runs:
        if run.finished():
            records.append(json.loads((run.folder / "run.json").read_text()))
            continue
        start = time.perf_counter()
        print(f"training {run.folder} ...", flush=True)
        _, record = train(run.settings, run.folder, checkpoint_every=checkpoint_every)
        print(f"  {record['timesteps']} steps in {time.perf_counter() - start:.0f} s", flush=True)
        records.append(record)
    return records


def main(argv: list[str] | None = None) -> int:
    """Command line: the grid from flags, trained in order."""
    import torch

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True, help="campaign folder")
    parser.add_argument("--algo", choices=("ppo", "sac"), default="ppo")
    parser.add_argument("--steps", type=int, required=True, help="timesteps (agent transitions) per run")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--cases", nargs="+", required=True, help="game or game:type,type")
    parser.add_argument("--variant", default="default", help="name of the settings changes (folder suffix)")
    parser.add_argument("--set", dest="changes", action="append", default=[], metavar="FIELD=VALUE",
                        help="a BaselineSettings hyperparameter (repeatable)")
    parser.add_argument("--checkpoint-every", type=int, default=1_000_000)
    parser.add_argument("--threads", type=int, default=1, help="torch threads")
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    changes = dict(parse_change(text) for text in args.changes)
    if changes and args.variant == "default":
        parser.error("settings changes need a --variant name")
    runs = campaign_runs(args.out, [Case.parse(text) for text in args.cases], args.algo, args.steps, args.seeds,
                         args.variant, changes)
    run_campaign(runs, args.checkpoint_every)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
