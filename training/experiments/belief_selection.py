"""Choose the cautious rules' settings (and between decision rules) on validation draws, never on the test sets.

    python -m training.experiments.belief_selection --out results/intersection/belief_selection.md
    python -m training.experiments.belief_selection --rules cautious,priority --cautions 0.2 --lookaheads 0.75 \
        --clearances 0.5 --out results/intersection/belief_selection_rule.md
    python -m training.experiments.belief_selection --rules priority,order --cautions 0.2 --lookaheads 0.75 \
        --clearances 0.5 --out results/intersection/belief_selection_order.md

Validation states: ``--count`` uniform X_GT draws per true type from seed ``--seed`` (2000, disjoint from the test
seed 1000), with no BVP solve, so every state counts and the figure is the raw collision fraction. Each candidate
(rule, caution, lookahead, clearance) runs the whole Table 4 grid for every method; the chosen one has the lowest
mean collision fraction over the grid's cells, ties broken by the smaller worst cost change against the
complete-information loop. The report lists every candidate.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import pathlib

import numpy as np

from training.experiments.belief import (BeliefExperimentSettings, TestStates, complete_information, cost_change,
                                         run_experiment)
from training.runtime.atomic import write_bytes


@dataclasses.dataclass(frozen=True)
class Candidate:
    """One setting of a cautious rule and its validation figures."""

    caution: float
    lookahead: float
    clearance: float
    mean_collision: float  # mean over the grid's cells of the collision fraction (%)
    worst_collision: float  # the largest cell (%)
    worst_cost_change: float  # the largest mean-cost change against the complete-information loop (fraction)
    rule: str = "cautious"  # the decision rule (controllers.belief_rules.RULES)


def evaluate_candidates(value_sets: dict, states: dict, cautions, lookaheads, clearances=(0.0,),
                        settings: BeliefExperimentSettings = BeliefExperimentSettings(), progress=None,
                        rules=("cautious",)) -> list[Candidate]:
    """Every (rule, caution, lookahead, clearance) over the grid on the validation ``states`` (true type ->
    TestStates)."""
    references = {(method, truth): complete_information(values, states[truth], truth, method, settings)
                  for method, values in value_sets.items() for truth in states}
    candidates = []
    for rule, caution, lookahead, clearance in itertools.product(rules, cautions, lookaheads, clearances):
        ruled = dataclasses.replace(settings, rule=rule, caution=caution, lookahead=lookahead, clearance=clearance)
        results = run_experiment(value_sets, states, ruled)
        rates = [r.collision_rate for r in results]
        changes = [cost_change(r, references[(r.method, r.row[2])]) for r in results]
        candidates.append(Candidate(caution, lookahead, clearance, float(np.mean(rates)), float(np.max(rates)),
                                    float(np.max(changes)), rule))
        if progress is not None:
            progress(candidates[-1])
    return candidates


def choose(candidates: list[Candidate]) -> Candidate:
    """The lowest mean collision fraction, then the smaller worst cost change."""
    return min(candidates, key=lambda c: (round(c.mean_collision, 6), c.worst_cost_change))


def report(candidates: list[Candidate], chosen: Candidate, command: str, source: str) -> str:
    """The selection as markdown: every candidate, the chosen one marked."""
    lines = ["# Cautious rules: settings chosen on validation draws", "", f"Command: `{command}`", "",
             f"Validation states: {source}. Rows: the Table 4 grid (8 cells) for each method; collision fraction "
             "over all draws (no BVP, so no state is excluded).", "",
             "| rule | caution | lookahead (s) | clearance (m) | mean Col.% | worst cell Col.% | worst cost change "
             "vs complete |",
             "|---|---|---|---|---|---|---|"]
    for c in candidates:
        mark = " **(chosen)**" if c == chosen else ""
        lines.append(f"| `{c.rule}`{mark} | {c.caution:g} | {c.lookahead:g} | {c.clearance:g} | "
                     f"{c.mean_collision:.2f} | {c.worst_collision:.2f} | {100 * c.worst_cost_change:+.1f} % |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    import shlex
    import sys

    from tqdm import tqdm

    from controllers.belief_rules import RULES
    from training.commands.belief import _value_sets

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--methods", default="hl,sl")
    parser.add_argument("--count", type=int, default=400, help="validation draws per true type")
    parser.add_argument("--seed", type=int, default=2000, help="seed of the validation draws")
    parser.add_argument("--rules", default="cautious", help="comma-separated rules to compare (names of controllers.belief_rules.RULES)")
    parser.add_argument("--cautions", default="0.1,0.2,0.3")
    parser.add_argument("--lookaheads", default="0.75,1.0,1.5")
    parser.add_argument("--clearances", default="0")
    parser.add_argument("--out", required=True, help="markdown report")
    args = parser.parse_args(argv)
    methods = args.methods.split(",")
    value_sets, _ = _value_sets(methods, None)
    states = {kind: TestStates.drawn((kind, kind), args.count, args.seed) for kind in ("a", "na")}
    cautions = [float(v) for v in args.cautions.split(",")]
    lookaheads = [float(v) for v in args.lookaheads.split(",")]
    clearances = [float(v) for v in args.clearances.split(",")]
    rules = args.rules.split(",")
    unknown = [rule for rule in rules if rule not in RULES]
    if unknown:
        raise SystemExit(f"unknown rule {unknown[0]!r}; choose from {sorted(RULES)}")
    bar = tqdm(total=len(rules) * len(cautions) * len(lookaheads) * len(clearances), desc="cautious settings")
    candidates = evaluate_candidates(value_sets, states, cautions, lookaheads, clearances,
                                     progress=lambda _: bar.update(), rules=rules)
    bar.close()
    chosen = choose(candidates)
    command = "python -m training.experiments.belief_selection " + shlex.join(sys.argv[1:] if argv is None else argv)
    text = report(candidates, chosen, command, states["a"].source.replace("(a,a)", "") + " per true type")
    out = pathlib.Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_bytes(out, text.encode())
    print(text, end="")
    print(f"chosen: rule {chosen.rule}, caution {chosen.caution:g}, lookahead {chosen.lookahead:g} s, "
          f"clearance {chosen.clearance:g} m; "
          f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
