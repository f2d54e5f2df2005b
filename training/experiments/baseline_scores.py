"""Benchmark scores of RL baseline runs: self-play and mixed matches against the shipped value policies.

Every match is played by :mod:`training.benchmark.score` (dt 0.02 s, zero-order hold, collisions every 1 ms) on the
game's shipped reference set, or, for a game without one, on the reference set of a BVP test set
(:meth:`~training.benchmark.reference.ReferenceSet.from_dataset`, finished shards of a set still being solved
included and counted). A run folder gets ``scores.json`` (matches ``rl vs rl``, ``rl vs <partner>``,
``<partner> vs rl``); a case folder gets ``reference_scores.json`` (each value policy and ``idle`` against itself).
Each match holds the benchmark's keys: ``avoidable_collision_rate``, ``avoidable_collision_interval``,
``avoidable_collisions``, ``collision_free_states``, ``raw_collision_fraction``, ``cost_gap_mean``, ...

    python -m training.experiments.baseline_scores --campaign runs/baselines/refresh \\
        --test-set narrow_road=data/narrow_road_test_gt lane_change=data/lane_change_test_gt
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path
from typing import Any

from hjgames_env.games import Game, make_game
from training.benchmark import catalogue
from training.benchmark.agents import resolve
from training.benchmark.reference import ReferenceSet
from training.benchmark.score import outcomes
from training.experiments.baseline_evaluation import Match
from training.groundtruth.dataset import Dataset
from training.runtime.atomic import write_json

#: The value policy an RL agent meets in mixed matches, and those scored against themselves, by benchmark spec.
PARTNERS = ("pretrained:hl",)
VALUE_POLICIES = ("pretrained:hl", "pretrained:sl")
SCORES, REFERENCE_SCORES = "scores.json", "reference_scores.json"


@dataclasses.dataclass(frozen=True, eq=False)
class Reference:
    """States to play from: a reference set and a JSON-ready description of where it came from."""

    states: ReferenceSet
    description: dict

    @classmethod
    def shipped(cls, game: Game, domain: str = "gt") -> Reference:
        """The game's shipped reference set of ``domain`` (sha256 checked)."""
        states, entry = catalogue.load(game, domain)
        return cls(states, {"name": entry["name"], "version": entry["version"], "sha256": entry["sha256"],
                            "states": len(states), "source": entry["source"]["path"], "shipped": True})

    @classmethod
    def from_test_set(cls, game: Game, path: str, domain: str = "gt") -> Reference:
        """The reference set of the BVP test set at ``path`` (its finished shards; their count recorded)."""
        dataset = Dataset.load(path, allow_partial=True)
        solved, count = len(dataset), dataset.metadata.get("count", len(dataset))
        return cls(ReferenceSet.from_dataset(dataset, game, domain),
                   {"name": catalogue.set_name(game, domain), "source": str(path), "states": solved,
                    "planned_states": count, "shipped": False})

    @classmethod
    def for_game(cls, game: Game, test_sets: dict[str, str], label: str) -> Reference:
        """``test_sets[label]`` where given, else the game's shipped reference set."""
        if label in test_sets:
            return cls.from_test_set(game, test_sets[label])
        return cls.shipped(game)


def play(reference: Reference, first: Any, second: Any) -> dict:
    """The benchmark outcome of ``first`` (player_0) against ``second`` (player_1), agent specs or objects."""
    game = reference.states.game
    players = resolve(first, game), resolve(second, game)
    result = outcomes(reference.states, Match(game, players[0].controller, players[1].controller))
    return {"agents": {"player_0": players[0].description, "player_1": players[1].description}, **result}


def short(spec: str) -> str:
    """``"pretrained:hl"`` -> ``"hl"``: a partner's name in match labels."""
    return spec.split(":", 1)[-1]


def score_run(folder: Path, reference: Reference, partners: tuple[str, ...] = PARTNERS) -> dict:
    """Write ``folder/scores.json``: the run's model against itself and both ways against each partner."""
    model = str(folder / "model.zip")
    matches = {"rl vs rl": play(reference, model, model)}
    for partner in partners:
        matches[f"rl vs {short(partner)}"] = play(reference, model, partner)
        matches[f"{short(partner)} vs rl"] = play(reference, partner, model)
    result = {"reference_set": reference.description, "run": json.loads((folder / "run.json").read_text()),
              "matches": matches}
    write_json(folder / SCORES, result)
    return result


def score_references(folder: Path, reference: Reference, policies: tuple[str, ...] = VALUE_POLICIES) -> dict:
    """Write ``folder/reference_scores.json``: each value policy and ``idle`` against itself."""
    matches = {f"{short(spec)} vs {short(spec)}": play(reference, spec, spec) for spec in (*policies, "idle")}
    result = {"reference_set": reference.description, "matches": matches}
    write_json(folder / REFERENCE_SCORES, result)
    return result


def case_game(case_folder: Path) -> Game:
    """The game of a campaign case folder, read off the first run record in it."""
    from hjgames_env.games import game_from_parameters

    record = next(iter(sorted(case_folder.glob("*/seed*/run.json"))), None)
    if record is None:
        raise ValueError(f"{case_folder} holds no finished run")
    return game_from_parameters(json.loads(record.read_text())["game"])


def score_campaign(campaign: Path, test_sets: dict[str, str], rescore: bool = False,
                   partners: tuple[str, ...] = PARTNERS, cases: list[str] | None = None) -> list[Path]:
    """Score every finished run of ``campaign`` (of ``cases`` only, if given) lacking ``scores.json`` (all with
    ``rescore``); the files written. All runs of a case are scored on one load of its states."""
    written = []
    for case_folder in sorted(path for path in campaign.iterdir() if path.is_dir()):
        if cases is not None and case_folder.name not in cases:
            continue
        runs = [path.parent for path in sorted(case_folder.glob("*/seed*/run.json"))]
        if not runs:
            continue
        reference = Reference.for_game(case_game(case_folder), test_sets, case_folder.name)
        if rescore or not (case_folder / REFERENCE_SCORES).is_file():
            score_references(case_folder, reference)
            written.append(case_folder / REFERENCE_SCORES)
        for run in runs:
            if rescore or not (run / SCORES).is_file():
                print(f"scoring {run} ...", flush=True)
                score_run(run, reference, partners)
                written.append(run / SCORES)
    return written


def parse_test_sets(items: list[str]) -> dict[str, str]:
    """``["narrow_road=data/x", ...]`` -> {case label: path}."""
    pairs = [item.partition("=") for item in items]
    if any(not separator for _, separator, _ in pairs):
        raise ValueError(f"expected CASE=PATH, got {items}")
    return {label: path for label, _, path in pairs}


def main(argv: list[str] | None = None) -> int:
    """Command line: score a campaign folder."""
    import torch

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--campaign", type=Path, required=True, help="folder of training.experiments.baseline_campaign")
    parser.add_argument("--test-set", nargs="*", default=[], metavar="CASE=PATH",
                        help="a BVP test set for a case without a shipped reference set")
    parser.add_argument("--rescore", action="store_true", help="score runs that already have scores.json")
    parser.add_argument("--partners", nargs="*", default=list(PARTNERS), metavar="SPEC",
                        help="value policies for mixed matches (none: self-play only)")
    parser.add_argument("--cases", nargs="*", default=None, help="case folders to score (default: all)")
    parser.add_argument("--threads", type=int, default=1, help="torch threads")
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    score_campaign(args.campaign, parse_test_sets(args.test_set), args.rescore, tuple(args.partners),
                   args.cases)
    return 0


__all__ = ["PARTNERS", "VALUE_POLICIES", "Reference", "play", "score_campaign", "score_references", "score_run"]

if __name__ == "__main__":
    raise SystemExit(main())
