"""``hjgames belief``: the paper's incomplete-information experiment (Table 4) with belief-update agents.

    hjgames belief --methods hl,sl --out results/intersection \\
        --test-set a,a=data/intersection_a_a_test_gt --test-set na,na=data/intersection_na_na_test_gt

(those two test sets are also the defaults when present; without them the shipped reference sets of
``training/benchmark`` give the same X_GT test states and equilibrium collision flags, so no BVP solve is needed).

For each method, loads the four type pairs' checkpoints (``--checkpoints DIR`` with the shipped file names,
default ``controllers/pretrained``), runs the grid of :mod:`training.experiments.belief` and writes
``OUT/belief.md`` (the Table 4 analogue, the command, sources) and ``OUT/belief_<method>.png`` (beliefs over time).
``--draws`` uses ``--count`` seeded X_GT draws instead (every state counted).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import pathlib
import shlex
import sys
import tempfile

from training.commands.arguments import (non_negative_float, non_negative_int, positive_float, positive_int,
                                        probability)

DEFAULT_TEST_SETS = ("data/intersection_{0}_{0}_test_gt", "data/test_{0}_{0}_gt")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from training.experiments.belief import BeliefExperimentSettings

    defaults = BeliefExperimentSettings()
    parser.add_argument("--methods", default="hl,sl", help="comma-separated training methods (checkpoint names)")
    parser.add_argument("--checkpoints", default=None,
                        help="folder of <game>_<t1>_<t2>_<method>.pt files (default: the shipped checkpoints)")
    parser.add_argument("--test-set", action="append", default=[], metavar="TYPES=PATH",
                        help="BVP test set of a true type pair, a,a=PATH or na,na=PATH (repeatable); default: "
                             + ", ".join(DEFAULT_TEST_SETS).replace("{0}", "<t>") + " when present, else the "
                             "shipped reference set of the pair (its X_GT test states and equilibrium collisions)")
    parser.add_argument("--out", default="results/intersection", help="folder for belief.md and the figures")
    parser.add_argument("--dt", type=positive_float, default=defaults.dt, help="control/belief-update period (s)")
    parser.add_argument("--samples", type=positive_int, default=defaults.samples,
                        help="collision sample points per step")
    parser.add_argument("--confident", type=probability, default=defaults.confident,
                        help="prior Pr(a) of an initial belief 'a' (a belief 'na' is 1 - this)")
    parser.add_argument("--temperature", type=positive_float, default=defaults.temperature,
                        help="Boltzmann temperature")
    parser.add_argument("--smoothing", type=probability, default=defaults.smoothing, help="eps of the belief smoothing")
    parser.add_argument("--draws", action="store_true",
                        help="without --test-set: seeded X_GT draws (all counted) instead of the shipped reference "
                             "sets (training/benchmark/sets)")
    parser.add_argument("--count", type=positive_int, default=defaults.count, help="X_GT draws with --draws")
    parser.add_argument("--seed", type=non_negative_int, default=defaults.seed, help="seed of the X_GT draws")
    parser.add_argument("--partial", action="store_true",
                        help="use the finished shards of a test set still being generated (the report says so)")
    parser.add_argument("--plot-states", type=positive_int, default=4, help="states per panel in the belief plots")
    parser.add_argument("--rule", default=defaults.rule,
                        help="decision rule(s), comma-separated: map (the paper's: act on the most likely type), "
                             "expected (best response in expectation over the belief), cautious (map unless a "
                             "short prediction collides under a plausible type), priority (cautious, and the player "
                             "who passes first at constant speeds acts on the bolder type of the other), order "
                             "(map, with a pair other than (a, a) replaced by the mixed pair in which the player "
                             "who passes first at constant speeds is the non-aggressive one); "
                             "controllers/belief_rules.py")
    parser.add_argument("--caution", type=probability, default=defaults.caution,
                        help="cautious rule: least probability of a type of the other that the prediction checks")
    parser.add_argument("--lookahead", type=positive_float, default=defaults.lookahead,
                        help="cautious rule: seconds of the held-control prediction")
    parser.add_argument("--clearance", type=non_negative_float, default=defaults.clearance,
                        help="cautious rule: least predicted collision margin (m) that counts as safe")
    parser.add_argument("--timing-steps", type=non_negative_int, default=300,
                        help="batch-1 steps timed per rule (0: skip the timing)")


def _test_states(args, settings) -> dict:
    from training.experiments.belief import TestStates

    given = {}
    for item in args.test_set:
        types, separator, path = item.partition("=")
        if not separator or types not in ("a,a", "na,na"):
            raise ValueError(f"--test-set takes a,a=PATH or na,na=PATH, got {item!r}")
        given[types.split(",")[0]] = pathlib.Path(path)
    states = {}
    for kind in ("a", "na"):
        path = given.get(kind) or next((pathlib.Path(p.format(kind)) for p in DEFAULT_TEST_SETS
                                        if pathlib.Path(p.format(kind)).exists()), None)
        if path is None:
            states[kind] = (TestStates.drawn((kind, kind), settings.count, settings.seed) if args.draws
                            else TestStates.from_reference((kind, kind)))
            continue
        from training.groundtruth.dataset import Dataset

        try:
            dataset = Dataset.load(path, allow_partial=args.partial)
        except FileNotFoundError as error:
            raise FileNotFoundError(f"{error}; or pass --partial to use its finished shards") from None
        types = tuple(dataset.metadata["game"].get("types", ()))
        if types != (kind, kind):
            raise ValueError(f"test set {path} is for types {types}, not ({kind}, {kind})")
        total = dataset.metadata["count"]
        partial = f" of {total} (partial: run still going)" if len(dataset) < total else ""
        states[kind] = TestStates.from_dataset(dataset, f"BVP test set `{path}` ({len(dataset)} states{partial}, "
                                                        f"{int(dataset.converged.sum())} converged)")
    return states


def _describe(path: pathlib.Path, policy) -> str:
    """A checkpoint's path, content hash and training record."""
    import hashlib

    digest = hashlib.sha256(path.read_bytes()).hexdigest()[:12]
    record = policy.metadata
    shown = path.relative_to(pathlib.Path.cwd()) if path.is_relative_to(pathlib.Path.cwd()) else path
    return (f"`{shown}` (sha256 {digest}, {record.get('method', '?')}, iteration {record.get('iteration', '?')}, "
            f"{record.get('training_seconds', float('nan')):.0f} s training)")


def _value_sets(methods: list[str], folder: str | None) -> tuple[dict, dict]:
    """Each method's {pair: value policy} and {pair: source}; a missing mixed pair is its mirror, swapped."""
    from controllers import ValuePolicy
    from controllers.belief import TYPE_PAIRS, complete_pairs
    from controllers.pretrained import FOLDER, file_name

    root = pathlib.Path(folder) if folder else FOLDER
    value_sets, sources = {}, {}
    for method in methods:
        paths = {pair: root / file_name("intersection", pair, method) for pair in TYPE_PAIRS}
        loaded = {pair: ValuePolicy.load(p) for pair, p in paths.items() if p.is_file()}
        value_sets[method] = complete_pairs(loaded)
        missing = [paths[pair].name for pair in TYPE_PAIRS if pair not in value_sets[method]]
        if missing:
            raise FileNotFoundError(f"missing {method} checkpoints in {root}: {', '.join(missing)}")
        sources[method] = {pair: _describe(paths[pair], loaded[pair]) if pair in loaded else
                           f"`{paths[pair[::-1]].name}` with the roles swapped" for pair in TYPE_PAIRS}
    return value_sets, sources


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from controllers.belief_rules import RULES
    from controllers.native import cpu_model
    from training.experiments.belief import (ROWS, BeliefExperimentSettings, belief_table, complete_information,
                                            decision_time, markdown_table, plot_beliefs, reference_table,
                                            rule_table, run_experiment)

    rules = tuple(dict.fromkeys(r for r in args.rule.split(",") if r))
    unknown = [r for r in rules if r not in RULES]
    if not rules or unknown:
        raise ValueError(f"--rule takes comma-separated names of {sorted(RULES)}, got {args.rule!r}")
    settings = BeliefExperimentSettings(dt=args.dt, samples=args.samples, confident=args.confident,
                                        smoothing=args.smoothing, temperature=args.temperature, count=args.count,
                                        seed=args.seed, rule=rules[0], caution=args.caution, lookahead=args.lookahead,
                                        clearance=args.clearance)
    methods = [m for m in args.methods.split(",") if m]
    value_sets, files = _value_sets(methods, args.checkpoints)
    states = _test_states(args, settings)
    bar = tqdm(total=len(methods) * (len(rules) * len(ROWS) + 2), desc="belief grid")
    results = run_experiment(value_sets, states, settings, progress=lambda _: bar.update(), rules=rules)
    references = []
    for method in methods:
        for truth in ("a", "na"):
            references.append(complete_information(value_sets[method], states[truth], truth, method, settings))
            bar.update()
    bar.close()
    timings = {}
    if args.timing_steps:
        import torch

        threads = torch.get_num_threads()
        torch.set_num_threads(1)
        for rule in rules:
            timings[rule] = 1e3 * decision_time(value_sets[methods[0]], dataclasses.replace(
                settings, rule=rule).belief_settings(True), steps=args.timing_steps)
        torch.set_num_threads(threads)
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    first = [r for r in results if r.rule == rules[0]]
    figures = []
    for method in methods:
        figure = out / f"belief_{method}.png"
        plot_beliefs(first, method, figure, args.plot_states)
        figures.append(figure)
    table = markdown_table(first, methods)
    rule_sections = []
    for method in methods:
        rule_sections += [f"### {method.upper()}", "", rule_table(results, references, method), ""]
    if timings:
        rule_sections += ["Median CPU time of one belief update plus both players' decisions at one state (batch 1, "
                          f"one thread, {args.timing_steps} steps, {methods[0].upper()} networks, {cpu_model()}): "
                          + ", ".join(f"`{rule}` {ms:.3f} ms" for rule, ms in timings.items()) + ".", ""]
    command = "hjgames belief " + shlex.join(sys.argv[2:] if sys.argv[1:2] == ["belief"] else sys.argv[1:])
    lines = [
        "# Incomplete information at the intersection (paper Table 4 analogue)", "",
        f"Command: `{command}`", "",
        f"Settings: dt {settings.dt} s, {settings.samples} collision samples per step, prior Pr(a) "
        f"{settings.confident} for a belief 'a' and {1 - settings.confident:.2f} for 'na', smoothing eps "
        f"{settings.smoothing}, Boltzmann temperature {settings.temperature} over u in {{-5, ..., 10}}. Table 4 "
        f"analogue: decision rule `{rules[0]}`"
        + (" (players act greedily on their true type and the other's most likely type)" if rules[0] == "map" else "")
        + f"; cautious rule: caution {settings.caution}, lookahead {settings.lookahead} s, clearance "
        f"{settings.clearance} m.", "",
        "Test states: " + "; ".join(f"true ({k},{k}): {s.source}, {len(s.x0)} used, {int(s.counted.sum())} counted"
                                    for k, s in states.items()), "",
        "Checkpoints: " + "; ".join(f"{m}: " + ", ".join(f"{','.join(pair)}: {source}"
                                                          for pair, source in files[m].items()) for m in methods), "",
        "Col.% = collided rollouts among counted states (converged BVP states whose equilibrium is "
        "collision-free; all states for X_GT draws).", "", table, "",
        "## Complete-information reference", "",
        "The same closed loop with certain, true beliefs (both players on the true pair's value policy, same dt):",
        "", reference_table(references, methods), "",
        "## Decision rules", "",
        "Every rule on the same states. Col.% with its Wilson 95 % interval; cost vs complete: the mean realised "
        "total cost J_1 + J_2 over the counted states against the complete-information closed loop above (same "
        "states, same method); collisions carry the game's penalty, so a colliding rollout is expensive.", "",
        *rule_sections,
        f"## Beliefs (rule `{rules[0]}`)", "", belief_table(first, methods), "",
        "Figures: " + ", ".join(f"`{f.name}`" for f in figures), "",
        f"Wall time: {sum(r.wall_s for r in results + references):.1f} s for {len(results) + len(references)} "
        "closed-loop batches.", "",
    ]
    handle, temporary = tempfile.mkstemp(dir=out, prefix=".belief.md.", suffix=".tmp")
    with os.fdopen(handle, "w") as stream:
        stream.write("\n".join(lines))
    os.replace(temporary, out / "belief.md")
    print(table, end="")
    print(f"wrote {out / 'belief.md'}, " + ", ".join(str(f) for f in figures))
    return 0
