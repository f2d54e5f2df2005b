"""``hjgames benchmark --game G [--types a,na] --agent SPEC [--set gt|xp] [--out results.json]``: score agents.

Plays SPEC against itself (or ``--agent-0 SPEC --agent-1 SPEC``) from the states of the shipped reference set of the
game, types and set (:mod:`training.benchmark.score`: dt 0.02 s, zero-order hold, collisions every 1 ms); no BVP
is solved. SPEC: pretrained:<method> (pretrained:hl, pretrained:sl), idle, module:factory (factory(game) returns
a controller, a PettingZoo-style agent or a per-agent callable; the working directory is importable), or
PATH.zip (a Stable-Baselines3 model in learner units). Prints the avoidable collision rate with its Wilson 95 %
interval, the raw collision fraction and each player's mean cost gap to the equilibrium, and writes them as JSON
with the reference set's version and sha256, the agents and the settings. ``--table FOLDER`` only writes
FOLDER/README.md from the JSON files in FOLDER.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from training.commands.arguments import game_with_types, positive_float, positive_int
from training.experiments.evaluation import EvaluationSettings


def add_arguments(parser: argparse.ArgumentParser) -> None:
    defaults = EvaluationSettings()
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.description = __doc__
    parser.add_argument("--game", help="intersection, narrow_road, lane_change, two_drones")
    parser.add_argument("--types", default=None, help="player types, e.g. a,na (default: the game's)")
    parser.add_argument("--agent", metavar="SPEC", help="SPEC of both players")
    parser.add_argument("--agent-0", metavar="SPEC", default=None, help="SPEC of player_0 (with --agent-1)")
    parser.add_argument("--agent-1", metavar="SPEC", default=None, help="SPEC of player_1 (with --agent-0)")
    parser.add_argument("--set", default="gt", help="reference set: gt (X_GT) or xp (X_XP, the intersection)")
    parser.add_argument("--first", type=positive_int, default=None, help="score the first N states of the set only")
    parser.add_argument("--out", type=Path, default=None, help="write the results JSON here")
    parser.add_argument("--dt", type=positive_float, default=defaults.dt, help="control period in seconds")
    parser.add_argument("--samples", type=positive_int, default=defaults.samples,
                        help="collision/cost sample points per step")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.add_argument("--table", type=Path, default=None,
                        help="only write FOLDER/README.md from the benchmark JSON files in FOLDER")


def players(args: argparse.Namespace) -> tuple[str, str | None]:
    """(player_0's spec, player_1's spec or None for the same agent) from --agent or --agent-0/--agent-1."""
    from training.benchmark.agents import SPEC_FORMS

    pair = (args.agent_0, args.agent_1)
    if args.agent is not None and pair == (None, None):
        return args.agent, None
    if args.agent is None and None not in pair:
        return pair
    raise ValueError(f"give --agent SPEC, or both --agent-0 SPEC and --agent-1 SPEC; SPEC is {SPEC_FORMS}")


def summary(result: dict) -> str:
    """The result in a few lines."""
    rate, interval = result["avoidable_collision_rate"], result["avoidable_collision_interval"]
    percent = (lambda value: f"{100 * value:.2f} %")  # noqa: E731
    gaps = result["cost_gap_mean"]
    reference = result["reference_set"]
    return "\n".join([
        f"{reference['name']} (reference sets v{reference['version']}, sha256 {reference['sha256'][:12]}), "
        f"{result['agents']['player_0']['spec']} vs {result['agents']['player_1']['spec']}:",
        f"  avoidable collision rate {percent(rate) if rate is not None else 'n/a'} "
        f"({result['avoidable_collisions']}/{result['collision_free_states']})"
        + (f", Wilson 95 % [{percent(interval[0])}, {percent(interval[1])}]" if interval else ""),
        f"  raw collision fraction {percent(result['raw_collision_fraction'])} "
        f"({result['closed_loop_collisions']}/{result['states']})",
        "  mean cost gap to the equilibrium (player_0, player_1): "
        + (", ".join(f"{gap:.4g}" for gap in gaps) if gaps is not None else "n/a"),
    ])


def run(args: argparse.Namespace) -> int:
    from training.runtime.atomic import write_json

    if args.table is not None:
        from training.benchmark.table import write_table

        print(f"wrote {write_table(args.table)}")
        return 0
    if args.game is None:
        raise ValueError("--game is required (or --table FOLDER)")
    from training.benchmark.score import score

    if os.getcwd() not in sys.path:  # module:factory specs may name modules of the working directory
        sys.path.insert(0, os.getcwd())
    game = game_with_types(args.game, args.types)
    agent, other = players(args)
    result = score(game, agent, other, domain=args.set, settings=EvaluationSettings(dt=args.dt, samples=args.samples),
                   first=args.first, progress=not args.quiet)
    print(summary(result))
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        write_json(args.out, result)
        print(f"wrote {args.out}")
    return 0
