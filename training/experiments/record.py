"""Results tables: evaluate a checkpoint on test sets, store one JSON row, regenerate ``<results>/tables.md``.

    hjgames record --checkpoint runs/lane_change/hl_tanh.pt --label hl-tanh --results results/lane_change \\
        --command "hjgames train ..." --test gt=data/lane_change_test_gt [--figures]

A row (``<results>/rows/<label>[_<types>]_seed<seed>.json``) holds the metrics per test set, the training command,
seed, and the data and training minutes read from the checkpoint (a run started from another checkpoint with
``--init`` is charged that run's iterations and minutes too). ``tables.md`` has the paper-style grid (collision
rate on X_GT per method x activation, the paper's figure beside ours) and every row in full. EL checkpoints are
evaluated through :class:`controllers.epigraph.EpigraphValue`.
"""

from __future__ import annotations

import json
import pathlib

from training.runtime import atomic

#: Paper collision rates on X_GT (Tables 2, 5, 6, 7): game -> activation -> method -> percent.
PAPER_GRID: dict[str, dict[str, dict[str, float]]] = {
    "narrow_road": {"tanh": {"hl": 1.67, "vh": 95.2, "el": 48.3, "sl": 2.17, "pinn": 81.3},
                    "relu": {"hl": 65.2, "vh": 98.2, "el": 70.5, "sl": 67.7, "pinn": 83.8},
                    "sin": {"hl": 1.67, "vh": 98.5, "el": 69.7, "sl": 3.17, "pinn": 98.3}},
    "lane_change": {"tanh": {"hl": 0.00, "vh": 23.0, "el": 46.2, "sl": 0.33, "pinn": 30.2},
                    "relu": {"hl": 1.33, "vh": 40.3, "el": 61.0, "sl": 0.00, "pinn": 52.5},
                    "sin": {"hl": 0.50, "vh": 11.2, "el": 48.5, "sl": 1.00, "pinn": 17.3}},
    "two_drones": {"tanh": {"hl": 0.00, "sl": 0.17, "pinn": 75.8},
                   "relu": {"hl": 34.0, "sl": 0.67, "pinn": 76.2},
                   "sin": {"hl": 0.00, "sl": 0.17, "pinn": 75.7}},
}
#: Paper HL figures for the intersection type pairs (Table 2): collision GT / XP, value MAE on X_GT.
PAPER_INTERSECTION = {("a", "a"): "0.00% / 0.20%, MAE 0.46", ("a", "na"): "3.50% / 0.10%, MAE 9.43",
                      ("na", "na"): "1.33% / 0.00%, MAE 1.00"}
SELECTION_RULES = ("best", "median")
ACTIVATIONS = ("tanh", "relu", "sin", "gelu")
METRIC_KEYS = ("collision_rate", "value_mae", "control_mae", "n_states", "n_collision_free_equilibria",
               "n_closed_loop_collision", "raw_collision_fraction", "n_test_states", "value_mae_collision_free",
               "control_mae_collision_free", "initial_value_mae", "initial_value_mae_collision_free",
               "initial_value_error_median_collision_free", "initial_value_error_max_collision_free")


def add_arguments(parser) -> None:
    parser.add_argument("--checkpoint", nargs="+", default=None,
                        help="value-network or EL checkpoint(s); several: the seeds of one recipe, one row each")
    parser.add_argument("--label", help="row label, e.g. hl-tanh")
    parser.add_argument("--results", required=True, help="results folder (rows/ and tables.md go here)")
    parser.add_argument("--command", default="", help="the commands that made the data and trained the checkpoint")
    parser.add_argument("--test", action="append", default=[], help="NAME=PATH of a test set (gt, xp)")
    parser.add_argument("--validation", action="append", default=[],
                        help="NAME=PATH of a validation set (hjgames data --validation-set); with --ship it chooses "
                             "which checkpoint ships")
    parser.add_argument("--select", choices=SELECTION_RULES, default="best",
                        help="with --ship and several checkpoints: ship the best or the median seed on validation "
                             "(ordered by X_GT collision rate, then X_XP's, then X_GT value MAE)")
    parser.add_argument("--allow-partial", action="store_true", help="evaluate on the shards a test set has so far")
    parser.add_argument("--max-states", type=int, default=None, help="evaluate on the first N test states only")
    parser.add_argument("--skip-states", type=int, default=0,
                        help="drop the first N states (held-out evaluation on a training set's later trajectories)")
    parser.add_argument("--swap-players", action="store_true", help="evaluate on the players-swapped test set")
    parser.add_argument("--figures", action="store_true", help="also save the distance-against-time plot per test")
    parser.add_argument("--tables-only", action="store_true", help="only regenerate tables.md from the rows")
    parser.add_argument("--summary", action="store_true",
                        help="only regenerate the shipped checkpoints' summary in <results>/README.md (and in --readme) "
                             "from their metadata")
    parser.add_argument("--readme", default=None, help="with --summary: also rewrite this file's generated block")
    parser.add_argument("--ship", action="store_true",
                        help="also copy the checkpoint into controllers/pretrained with the row's metrics and command "
                             "in its metadata (ValuePolicy.pretrained loads it)")


def policy_for(path: str, game):
    """A ValuePolicy for a value-network or EL checkpoint."""
    from controllers import epigraph
    from controllers.policy import ValuePolicy

    if epigraph.is_epigraph(path):
        value_function = epigraph.load(path, game)
        policy = ValuePolicy(value_function)
        policy.metadata = value_function.metadata
        return policy
    return ValuePolicy.load(path, game=game)


def _parse_spec(spec: str, flag: str) -> tuple[str, str]:
    if "=" not in spec:
        raise SystemExit(f"{flag} takes NAME=PATH (e.g. gt=data/lane_change_test_gt), got {spec!r}")
    name, path = spec.split("=", 1)
    return name, path


def evaluate_sets(args, checkpoint: str, specs: list[str], flag: str, figures: bool = False) -> tuple[dict, object]:
    """Metrics of ``checkpoint`` on each NAME=PATH set of ``specs``; also the game's policy (for its metadata)."""
    from hjgames_env.games import game_from_parameters
    from training.experiments.evaluation import evaluate
    from training.groundtruth.dataset import Dataset

    metrics, policy = {}, None
    for spec in specs:
        name, path = _parse_spec(spec, flag)
        dataset = Dataset.load(path, allow_partial=args.allow_partial).take(slice(args.skip_states, None))
        if args.swap_players:
            dataset = dataset.swapped()
        if args.max_states:
            dataset = dataset.take(slice(0, args.max_states))
        game = game_from_parameters(dataset.metadata["game"])
        policy = policy_for(checkpoint, game)
        result = evaluate(policy, dataset)
        metrics[name] = {"path": path, "skip_states": args.skip_states, "swap_players": args.swap_players,
                         "seed": dataset.metadata.get("seed"), **{key: result.metrics[key] for key in METRIC_KEYS}}
        if figures:
            from training.experiments.evaluation_plots import separation_against_time

            figure = pathlib.Path(args.results) / f"distance_{args.label}_{name}.png"
            figure.parent.mkdir(parents=True, exist_ok=True)
            separation_against_time(policy, result, figure)
            metrics[name]["figure"] = figure.name
    return metrics, policy


def evaluate_row(args, checkpoint: str | None = None) -> dict:
    """Evaluate ``checkpoint`` on every ``args.test`` (and ``args.validation``) set; the row as a JSON-ready dict."""
    checkpoint = checkpoint or args.checkpoint[0]
    if not args.test:
        raise SystemExit("give at least one --test NAME=PATH")
    row = {"label": args.label, "command": args.command, "checkpoint": checkpoint}
    row["tests"], policy = evaluate_sets(args, checkpoint, args.test, "--test", figures=args.figures)
    if args.validation:
        row["validation"], _ = evaluate_sets(args, checkpoint, args.validation, "--validation")
    row["game"] = policy.game.name
    row["types"] = list(getattr(policy.game, "types", ()))
    meta = policy.metadata
    init = meta.get("init") or {}
    settings = meta.get("settings") or {}
    row.update({"method": meta.get("method"), "activation": settings.get("activation"), "seed": meta.get("seed"),
                "iteration": meta.get("iteration"),
                "training_minutes": round((meta.get("training_seconds", 0.0) + init.get("training_seconds", 0.0)) / 60, 2),
                "training_cpu_minutes": round((meta.get("training_cpu_seconds", 0.0)
                                               + init.get("training_cpu_seconds", 0.0)) / 60, 2),
                "iterations_including_init": (meta.get("iteration") or 0) + (init.get("iteration") or 0),
                "data_minutes": None if meta.get("data_seconds") is None else round(meta["data_seconds"] / 60, 2),
                "data_cpu_minutes": (None if meta.get("data_cpu_seconds") is None
                                     else round(meta["data_cpu_seconds"] / 60, 2)),
                "settings": settings})
    return row


def selection_key(row: dict) -> tuple[float, float, float]:
    """Validation order: X_GT collision rate, then X_XP's, then X_GT value MAE (missing figures last)."""
    validation = row.get("validation") or {}
    worst = float("inf")

    def figure(name: str, key: str) -> float:
        value = validation.get(name, {}).get(key)
        return worst if value is None else float(value)

    return figure("gt", "collision_rate"), figure("xp", "collision_rate"), figure("gt", "value_mae")


def select(rows: list[dict], rule: str = "best") -> dict:
    """The row to ship: the ``best`` or the ``median`` seed in validation order; refuses rows without validation."""
    if rule not in SELECTION_RULES:
        raise ValueError(f"unknown selection rule {rule!r}; choose one of {SELECTION_RULES}")
    missing = [row["checkpoint"] for row in rows if not row.get("validation")]
    if missing:
        raise SystemExit(f"choosing among checkpoints needs --validation sets; {missing} have none "
                         "(make them with hjgames data --validation-set)")
    ordered = sorted(rows, key=selection_key)
    return ordered[0] if rule == "best" else ordered[(len(ordered) - 1) // 2]


def _test_metrics(tests: dict) -> dict:
    return {name: {key: value for key, value in test.items() if key not in ("path", "figure")}
            | {"test_set": pathlib.Path(test["path"]).name} for name, test in tests.items()}


def ship(row: dict, seeds: list[dict] | None = None, rule: str | None = None) -> pathlib.Path:
    """Write the row's checkpoint as package data, its metadata extended by the row's metrics and command.

    With ``seeds`` (the rows of every seed of the recipe, ``row`` among them, chosen by ``rule`` on validation) the
    metadata also holds ``selection`` and each seed's test and validation metrics.
    """
    from controllers import branch, pretrained
    from controllers.checkpoint import read, write_atomically

    path = row["checkpoint"]  # value-network and branch checkpoints ship; EL and anything else is refused
    payload = branch.read(path) if branch.is_branch(path) else read(path)
    metadata = {**payload.get("metadata", {}), "metrics": _test_metrics(row["tests"]), "command": row["command"],
                "label": row["label"], "shipped": True}
    if row.get("validation"):
        validation_seeds = sorted({test.get("seed") for test in row["validation"].values()} - {None})
        metadata["selection"] = {"set": "validation", "seed": validation_seeds[0] if len(validation_seeds) == 1
                                 else validation_seeds, "rule": rule or "best", "chosen_seed": row["seed"],
                                 "metrics": _test_metrics(row["validation"])}
    if seeds:
        metadata["seeds"] = [{"seed": other["seed"], "test": _test_metrics(other["tests"]),
                              "validation": _test_metrics(other.get("validation") or {})} for other in seeds]
    payload["metadata"] = metadata
    types = tuple(row["types"]) if row.get("types") else None
    target = pretrained.FOLDER / pretrained.file_name(row["game"], types, row["method"])
    return write_atomically(payload, target)


def row_path(results: pathlib.Path, row: dict) -> pathlib.Path:
    types = f"_{'_'.join(row['types'])}" if row.get("types") else ""
    return results / "rows" / f"{row['label']}{types}_seed{row['seed']}.json"


def percent(value) -> str:
    return "n/a" if value is None else f"{100 * value:.2f}%"


def describe(test: dict) -> str:
    """Test-set size, marked when it is a held-out slice of a training set."""
    if not test:
        return "-"
    text = str(test.get("n_test_states", "-"))
    if test.get("skip_states"):
        text += f" held-out (after #{test['skip_states']} of `{pathlib.Path(test['path']).name}`)"
    return text + (" swapped" if test.get("swap_players") else "")


def _frequency(row: dict) -> float:
    return float((row.get("settings") or {}).get("input_frequency", 1.0))


def cell_row(rows: list[dict]) -> tuple[dict | None, bool]:
    """A table cell's row: the first in validation order where every row has validation figures; otherwise the
    lowest X_GT test collision rate, flagged (``True``) as chosen on the test set."""
    if not rows:
        return None, False
    if all(row.get("validation", {}).get("gt") for row in rows):
        return min(rows, key=selection_key), False
    return min(rows, key=lambda row: row["tests"]["gt"]["collision_rate"]), True


def grid_table(game: str, rows: list[dict]) -> list[str]:
    """The paper-style grid: X_GT collision rate per activation (and first-layer w0) x method, ours (paper's)."""
    paper = PAPER_GRID.get(game, {})
    from training.learning.methods import METHODS

    methods = [m for m in METHODS if any(r.get("method") == m for r in rows) or any(m in p for p in paper.values())]
    variants = sorted({(r.get("activation"), _frequency(r)) for r in rows if r.get("activation")}
                      | {(a, 1.0) for a in paper}, key=lambda v: (ACTIVATIONS.index(v[0]) if v[0] in ACTIVATIONS
                                                                    else len(ACTIVATIONS), v[1]))
    lines = ["| activation | " + " | ".join(m.upper() for m in methods) + " |", "|---|" + "---|" * len(methods)]
    for activation, frequency in variants:
        cells = []
        for method in methods:
            found = [r for r in rows if r.get("method") == method and r.get("activation") == activation
                     and _frequency(r) == frequency and r["tests"].get("gt", {}).get("collision_rate") is not None]
            chosen, on_test = cell_row(found)
            theirs = paper.get(activation, {}).get(method)
            cells.append(("-" if chosen is None else percent(chosen["tests"]["gt"]["collision_rate"]))
                         + ("*" if on_test else "") + ("" if theirs is None else f" ({theirs:.2f}%)"))
        name = activation if frequency == 1.0 else f"{activation}, first-layer w0 = {frequency:g}"
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return lines


def data_cell(row: dict) -> str:
    """A row's data minutes: the summed per-state solver wall time, its CPU time in brackets where recorded."""
    if row.get("data_minutes") is None:
        return "-"
    cpu = row.get("data_cpu_minutes")
    return f"{row['data_minutes']}" + ("" if cpu is None else f" ({cpu})")


def cost_table(rows: list[dict]) -> list[str]:
    """Paper Table 1 analogue: minutes of BVP data and of training for each method's best row on X_GT."""
    lines = ["| method | best row | data min, summed per-state BVP wall (CPU) | training min, wall (CPU) | "
             "total min | X_GT col. |",
             "|---|---|---|---|---|---|"]
    from training.learning.methods import METHODS

    for method in METHODS:
        found = [r for r in rows if r.get("method") == method and r["tests"].get("gt", {}).get("collision_rate")
                 is not None]
        if not found:
            continue
        best, _ = cell_row(found)
        data = best.get("data_minutes") or 0.0
        total = data + (best.get("training_minutes") or 0.0)
        lines.append(f"| {method.upper()} | {best['label']} | {data_cell(best)} | "
                     f"{best.get('training_minutes')} ({best.get('training_cpu_minutes')}) | {total:.1f} | "
                     f"{percent(best['tests']['gt']['collision_rate'])} |")
    return lines


def table_text(text: str) -> str:
    """``text`` fit for one markdown table cell: whitespace runs (newlines of a shell command) as one space, ``|``
    escaped."""
    return " ".join(str(text).split()).replace("|", "\\|")


def write_tables(results: pathlib.Path) -> pathlib.Path:
    """Regenerate ``results/tables.md`` from every stored row."""
    rows = [json.loads(path.read_text()) for path in sorted((results / "rows").glob("*.json"))]
    game = next((row.get("game") for row in rows if row.get("game")), results.name)
    lines = [f"# {game.replace('_', ' ').capitalize()} results (generated by `hjgames record` from rows/*.json)", "",
             "Collision rate: among test states whose BVP equilibrium is collision-free, the share of closed-loop "
             "rollouts (dt 0.02 s, 1 ms collision checks) that collide. MAEs along the BVP test trajectories. "
             "Minutes are wall-clock on a shared 2-core CPU (1 torch thread), CPU minutes (process time) in "
             "brackets; rows trained while other jobs shared the machine took longer than they would alone. "
             "Data minutes: the sum of per-state BVP seconds of the trajectories used, wall, with the solver's CPU "
             "time in brackets where the data recorded it. Runs started from "
             "another checkpoint (--init) include that run's iterations and minutes.", ""]
    if game in PAPER_GRID:
        lines += ["## Collision rate on X_GT, method x activation (paper's figure in brackets)", "",
                  "One row per cell, chosen on validation where its rows have validation figures; a star: chosen "
                  "by the test-set figure itself (rows without validation), so optimistic. A dash: not run. Rows with a first-layer frequency w0 are this project's "
                  "variant (`--input-frequency`); the bracket there is the paper's figure for the plain activation.",
                  "", *grid_table(game, rows), "",
                  "## Compute cost of each method's best row (paper Table 1 analogue)", "",
                  "Data minutes are the summed per-state BVP solver wall times (divide by the worker count for the "
                  "job's wall time); measured while other jobs shared the 2 cores they overstate the solver's CPU cost (see "
                  "`python benchmarks/bvp.py` for CPU seconds per state on its own).",
                  "", *cost_table(rows), ""]
    groups = sorted({tuple(row.get("types") or ()) for row in rows})
    for types in groups:
        if types:
            paper = PAPER_INTERSECTION.get(types, "n/a")
            lines += [f"## Types {types[0]},{types[1]} (paper HL: {paper})", ""]
        else:
            lines += ["## Every row", ""]
        lines += ["| label | method | activation | seed | iters | data min (CPU) | train min (CPU) | GT col. | "
                  "GT value MAE | GT MAE at tau = T | GT control MAE | XP col. | XP value MAE | XP MAE at tau = T | XP control MAE | "
                  "test states GT/XP | command |", "|" + "---|" * 17]
        for row in (r for r in rows if tuple(r.get("types") or ()) == types):
            gt, xp = row["tests"].get("gt", {}), row["tests"].get("xp", {})
            show = lambda d, k: "n/a" if d.get(k) is None else f"{d[k]:.3g}"  # noqa: E731
            activation = row.get("activation") or (row.get("settings") or {}).get("activation", "n/a")
            lines.append(f"| {row['label']} | {row['method']} | {activation} | {row['seed']} | "
                         f"{row.get('iterations_including_init', row['iteration'])} | {data_cell(row)} | "
                         f"{row['training_minutes']} ({row.get('training_cpu_minutes')}) | "
                         f"{percent(gt.get('collision_rate'))} | {show(gt, 'value_mae')} | "
                         f"{show(gt, 'initial_value_mae_collision_free')} | {show(gt, 'control_mae')} | "
                         f"{percent(xp.get('collision_rate'))} | {show(xp, 'value_mae')} | "
                         f"{show(xp, 'initial_value_mae_collision_free')} | {show(xp, 'control_mae')} | "
                         f"{describe(gt)}/{describe(xp)} | `{table_text(row['command'])}` |")
        lines.append("")
    figures = sorted({(row["label"], name, test["figure"]) for row in rows for name, test in row["tests"].items()
                      if test.get("figure")})
    if figures:
        lines += ["## Distance between the players against time (red: closed-loop collisions)", ""]
        lines += [f"![{label} on {name}]({figure})" for label, name, figure in figures] + [""]
    path = results / "tables.md"
    atomic.write_bytes(path, "\n".join(lines).encode())
    return path


def run(args) -> int:
    results = pathlib.Path(args.results)
    if args.summary:
        from training.experiments.summary import write_summary

        for path in write_summary(results, args.readme):
            print(f"wrote {path}")
        return 0
    if not args.tables_only:
        if not (args.checkpoint and args.label):
            raise SystemExit("give --checkpoint and --label (or --tables-only)")
        rows = []
        for checkpoint in args.checkpoint:
            row = evaluate_row(args, checkpoint)
            path = row_path(results, row)
            path.parent.mkdir(parents=True, exist_ok=True)
            atomic.write_json(path, row)
            print(json.dumps({key: row[key] for key in ("label", "types", "seed", "tests")}, indent=1))
            rows.append(row)
        recipes = {(row["game"], tuple(row["types"]), row["method"]) for row in rows}
        seeds = [row["seed"] for row in rows]
        if len(recipes) > 1 or len(set(seeds)) < len(seeds):
            raise SystemExit(f"several --checkpoint files must be seeds of one recipe (one game, types and method, "
                             f"distinct seeds); got {sorted(recipes)} with seeds {seeds}")
        if args.ship:
            if len(rows) > 1 or args.validation:
                chosen = select(rows, args.select)
                print(f"chosen on validation ({args.select}): seed {chosen['seed']} ({chosen['checkpoint']})")
                print(f"shipped {ship(chosen, rows, args.select)}")
            else:
                print(f"shipped {ship(rows[0])}")
    print(f"wrote {write_tables(results)}")
    return 0
