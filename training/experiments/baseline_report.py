"""``results/baselines.md`` written by code from an RL baseline campaign's JSON, with learning-curve figures.

Per case: one row per run group and match (mean [min, max] over the seeds, the pooled avoidable collision count and
its Wilson interval), the value policies' and idle self-play on the same states, and a sentence made from those
figures. A recipe section shows the probe runs the hyperparameters were chosen from, scored on a validation set.

    python -m training.experiments.baseline_report --campaign runs/baselines/refresh \\
        --probe runs/baselines/probe --out results/baselines.md
"""

from __future__ import annotations

import argparse
from pathlib import Path

from training.experiments.baseline_summary import (Group, MatchSummary, Spread, load_groups, reference_matches,
                                                   reference_set)
from training.runtime.atomic import write_bytes

#: Per algorithm, the settings that tell its probe runs apart.
RECIPE_FIELDS = {"ppo": ("copies", "learning_rate", "ppo_minibatches", "ppo_epochs"),
                 "sac": ("copies", "learning_rate", "batch_size", "sac_gradient_steps", "sac_buffer")}
#: A value policy is reached when the RL and value Wilson intervals overlap and no RL player's cost gap exceeds the
#: value policy's larger gap by more than this factor.
COST_TOLERANCE = 1.1


def percent(value: float) -> str:
    """A fraction as ``12.3 %`` (``n/a`` for NaN)."""
    return "n/a" if value != value else f"{100 * value:.1f} %"


def spread_cell(spread: Spread, show=percent) -> str:
    """``mean [min, max]``, or the single value where min = max."""
    if spread.low == spread.high:
        return show(spread.mean)
    return f"{show(spread.mean)} [{show(spread.low)}, {show(spread.high)}]"


def number(value: float) -> str:
    """Three significant digits (``n/a`` for NaN)."""
    return "n/a" if value != value else f"{value:.3g}"


def budget(steps: int) -> str:
    """Timesteps as ``1M`` or ``200k``."""
    return f"{steps / 1e6:g}M" if steps >= 10**6 else f"{steps / 1e3:g}k"


def group_title(group: Group) -> str:
    """The algorithm and budget, e.g. ``PPO 1M``."""
    return f"{group.algo.upper()} {budget(group.steps)}"


def match_row(label: str, training: str, summary: MatchSummary) -> str:
    """One table row: match, seeds, avoidable rate, pooled count and interval, raw fraction, cost gaps."""
    low, high = summary.interval
    pooled = f"{summary.collisions}/{summary.trials}" + (
        "" if summary.trials == 0 else f" [{percent(low)}, {percent(high)}]")
    cells = [label, str(summary.seeds), training, spread_cell(summary.avoidable_rate), pooled,
             spread_cell(summary.raw_fraction), spread_cell(summary.cost_gap[0], number),
             spread_cell(summary.cost_gap[1], number)]
    return "| " + " | ".join(cells) + " |"


HEADER = ("| match (player_0 vs player_1) | seeds | training (steps, wall min, CPU min, steps/s) "
          "| avoidable collision rate "
          "| pooled count [Wilson 95 %] | raw collision fraction | cost gap player_0 | cost gap player_1 |",
          "|---|---|---|---|---|---|---|---|")


def training_cell(group: Group) -> str:
    """``budget, wall min mean [min, max], CPU min, steps per wall second``."""
    wall = group.wall()
    minutes = Spread(wall.mean / 60, wall.low / 60, wall.high / 60)
    return (f"{budget(group.steps)}, {spread_cell(minutes, lambda value: f'{value:.1f}')}, "
            f"{cpu_minutes(group):.1f}, {group.rate().mean:,.0f}")


def case_table(groups: list[Group], references: dict[str, MatchSummary]) -> list[str]:
    """The rows of one case: every RL group's matches, then the reference self-play."""
    lines = list(HEADER)
    for group in groups:
        for name, summary in group.matches().items():
            lines.append(match_row(f"{group_title(group)}: {name}", training_cell(group), summary))
    for name, summary in references.items():
        lines.append(match_row(name, "-", summary))
    return lines


def reaches(rl: MatchSummary, value: MatchSummary) -> tuple[bool, bool]:
    """(collision rate reached: the Wilson intervals of the pooled RL rate and of the value policy's rate overlap;
    cost reached: no RL player's mean gap exceeds COST_TOLERANCE times the value policy's larger gap)."""
    rate_reached = rl.trials > 0 and rl.interval[0] <= value.interval[1]
    worst_value_gap = max(gap.mean for gap in value.cost_gap)
    cost_reached = max(gap.mean for gap in rl.cost_gap) <= COST_TOLERANCE * max(worst_value_gap, 0.0)
    return rate_reached, cost_reached


def case_sentence(case: str, groups: list[Group], references: dict[str, MatchSummary]) -> str:
    """Whether RL self-play reaches each value policy, at what training cost, from the figures."""
    values = {name.split(" vs ")[0]: summary for name, summary in references.items()
              if name != "idle vs idle" and summary.trials > 0}
    if not values:
        return f"No value policy was scored on {case}."
    clauses = []
    for group in groups:
        rl = group.matches().get("rl vs rl")
        if rl is None:
            continue
        verdicts = []
        for value_name, value in values.items():
            rate_reached, cost_reached = reaches(rl, value)
            verdict = ("reaches" if rate_reached and cost_reached else "reaches the collision rate but not the cost of"
                       if rate_reached else "does not reach")
            verdicts.append(f"{verdict} {value_name.upper()} ({percent(value.avoidable_rate.mean)}, cost gaps "
                            f"{', '.join(number(gap.mean) for gap in value.cost_gap)})")
        wall = group.wall()
        clauses.append(
            f"{group_title(group)} self-play ({len(group.records)} seed{'s' * (len(group.records) > 1)}, "
            f"{wall.mean / 60:.1f} min of training per seed at {group.rate().mean:,.0f} steps/s) collides in "
            f"{percent(rl.avoidable_rate.mean)} of the avoidable states (pooled Wilson "
            f"[{percent(rl.interval[0])}, {percent(rl.interval[1])}]) with cost gaps "
            f"{', '.join(number(gap.mean) for gap in rl.cost_gap)}: it {' and '.join(verdicts)}")
    return "; ".join(clauses) + "." if clauses else f"No RL run on {case} was scored."


def recipe(group: Group) -> dict:
    """The settings that tell a group's recipe apart (:data:`RECIPE_FIELDS`)."""
    return {name: group.settings[name] for name in RECIPE_FIELDS[group.algo]}


def recipe_text(group: Group) -> str:
    """The recipe as ``name=value, ...`` with PPO's minibatch size."""
    batch = group.records[0].get("ppo_batch")
    extra = f" (minibatch {batch})" if group.algo == "ppo" and batch else ""
    return ", ".join(f"{name}={value:g}" if isinstance(value, float) else f"{name}={value}"
                     for name, value in recipe(group).items()) + extra


def cpu_minutes(group: Group) -> float:
    """Mean training CPU minutes over the seeds."""
    return sum(record["train_cpu_s"] for record in group.records) / len(group.records) / 60


def selection_section(probe: Path, chosen: list[Group]) -> list[str]:
    """The probe groups (one seed each), their final training episodes and validation self-play score, and which
    one the campaign's ``chosen`` groups share their recipe with."""
    cases = load_groups(probe)
    lines = ["## How the PPO recipe was chosen", "",
             "Probe runs, one seed each on the case named, 1M steps, scored on a validation set, never on the test "
             "sets. Final training cost and collision fraction: the mean over the episodes of the last rollout "
             "(stochastic policy, both players); validation: deterministic self-play, the benchmark protocol.", "",
             "| case | group | settings | final training cost | final training collisions "
             "| validation avoidable collision rate | validation cost gaps | wall min | CPU min |",
             "|---|---|---|---|---|---|---|---|---|"]
    for case, groups in cases.items():
        described = reference_set(probe, case)
        for group in groups:
            final = final_episodes(group)
            rl = group.matches().get("rl vs rl")
            validation = "n/a" if rl is None else f"{percent(rl.avoidable_rate.mean)} ({rl.collisions}/{rl.trials})"
            gaps = "n/a" if rl is None else ", ".join(number(gap.mean) for gap in rl.cost_gap)
            lines.append(f"| {case} | {group.name} | {recipe_text(group)} | {number(final[0])} | "
                         f"{percent(final[1])} | {validation} | {gaps} | {group.wall().mean / 60:.1f} | "
                         f"{cpu_minutes(group):.1f} |")
        if described is not None:
            lines += ["", f"Validation states: `{described['source']}` ({described['states']} states)."]
        lines += ["", choice_sentence(groups, chosen)]
    return lines + [""]


def choice_sentence(probes: list[Group], chosen: list[Group]) -> str:
    """Which probe recipe the campaign uses, set beside the probe with the lowest validation rate."""
    scored = [group for group in probes if group.matches().get("rl vs rl") is not None]
    used = next((group for group in probes if any(recipe(group) == recipe(other) and group.algo == other.algo
                                                  for other in chosen)), None)
    if not scored or used is None or used not in scored:
        return "No probe recipe is used by the campaign's runs." if used is None else \
            f"The campaign uses the recipe of {used.name}."
    best = min(scored, key=lambda group: group.matches()["rl vs rl"].avoidable_rate.mean)
    mine, top = used.matches()["rl vs rl"], best.matches()["rl vs rl"]
    within = top.interval[0] <= mine.avoidable_rate.mean <= top.interval[1]
    return (f"The campaign's runs use the recipe of {used.name}: validation {percent(mine.avoidable_rate.mean)} "
            f"against the lowest, {best.name}'s {percent(top.avoidable_rate.mean)} (Wilson "
            f"[{percent(top.interval[0])}, {percent(top.interval[1])}], "
            f"{'within' if within else 'outside'} it), at {cpu_minutes(used):.1f} CPU minutes per 1M-step run "
            f"against {cpu_minutes(best):.1f}." if used is not best else
            f"The campaign's runs use the recipe of {used.name}, the lowest validation rate "
            f"({percent(mine.avoidable_rate.mean)}), at {cpu_minutes(used):.1f} CPU minutes per run.")


def final_episodes(group: Group) -> tuple[float, float]:
    """Mean cost and collision fraction of the episodes that ended at the last logged timestep (first seed)."""
    from training.experiments.baseline_plots import read_curve

    curve = read_curve(group.curves[0])
    if not len(curve):
        return float("nan"), float("nan")
    last = curve[curve[:, 0] == curve[-1, 0]]
    return float(last[:, 2].mean()), float(last[:, 3].mean())


def setup_lines(cases: dict[str, list[Group]]) -> list[str]:
    """The recipes actually run, read off the run records (one line per algorithm and recipe)."""
    recipes: dict[tuple, list[Group]] = {}
    for groups in cases.values():
        for group in groups:
            recipes.setdefault((group.algo, tuple(recipe(group).items())), []).append(group)
    lines = []
    for (algo, _), groups in recipes.items():
        settings, record = groups[0].settings, groups[0].records[0]
        if algo == "ppo":
            lengths = sorted({group.records[0].get("ppo_rollout_steps") for group in groups})
            batches = sorted({group.records[0].get("ppo_batch") for group in groups})
            lines.append(f"- **PPO**, one policy for both players on the batched simulator "
                         f"(`vector={settings['vector']}`): {settings['copies']} games = "
                         f"{2 * settings['copies']} slots, n_steps = one episode "
                         f"({' or '.join(map(str, lengths))} steps), minibatch {' or '.join(map(str, batches))} "
                         f"({settings['ppo_minibatches']} per epoch), {settings['ppo_epochs']} epochs, lr "
                         f"{settings['learning_rate']:g}, gamma {settings['gamma']}, {settings['hidden']} tanh MLPs, "
                         f"log-std starting at -0.5, clip 0.2, GAE lambda 0.95 (SB3's defaults otherwise).")
        else:
            view = ("one policy for both players on the batched simulator" if settings["vector"] == "simulator"
                    else f"the single-agent view against {record.get('opponent')}")
            lines.append(f"- **SAC**, {view}: {settings['copies']} games = {2 * settings['copies']} slots, "
                         f"{settings['sac_gradient_steps']} gradient step(s) of minibatch "
                         f"{settings['batch_size']} per vector step (one transition per slot), buffer "
                         f"{settings['sac_buffer']:,}, {settings['sac_learning_starts']:,} random steps first, lr "
                         f"{settings['learning_rate']:g}, gamma {settings['gamma']}, {settings['hidden']} MLPs, "
                         f"entropy coefficient tuned (SB3's defaults otherwise).")
    return lines


def report(campaign: str | Path, out: str | Path, probe: str | Path | None = None,
           figures: str | Path | None = None) -> Path:
    """Write the markdown report of ``campaign`` (and the probe section, and curve figures) to ``out``."""
    from training.experiments.baseline_plots import plot_campaign

    campaign, out = Path(campaign), Path(out)
    figures = Path(figures) if figures is not None else out.parent
    cases = load_groups(campaign)
    lines = ["# RL baselines against value policies", "",
             "Written by `python -m training.experiments.baseline_report` from the JSON of the run folders "
             f"(`{campaign}`): `run.json` (settings, timesteps, wall and CPU seconds), `scores.json` and "
             "`reference_scores.json` (`training.experiments.baseline_scores`, the benchmark protocol of "
             "`training.benchmark.score`); do not edit by hand. Every figure of a group row is the mean "
             "[min, max] over its seeds; the pooled count sums collisions and collision-free states over the "
             "seeds, with its Wilson 95 % interval. Avoidable collision rate: closed-loop collisions among the "
             "states whose equilibrium converged and is collision-free; raw collision fraction: among all "
             "converged states; cost gap: each player's mean J_i - V_i(0, x0). `rl` is the trained policy (both "
             "players where it meets itself), `hl`/`sl` the shipped value networks, `idle` each player's "
             "zero-cost control. Timesteps are agent transitions (a joint step of a game gives two); wall "
             "minutes are training only, torch on one thread, on a 2-core machine shared with other jobs (CPU "
             "minutes beside them). This file holds only runs of the recipes below: rows of an earlier recipe "
             "(SuperSuit vector env, 16 slots, 200k-600k steps, one seed, partial test sets) were removed, not "
             "carried over.", "", "## Setup", "",
             *setup_lines(cases), "",
             f"Verdicts: RL *reaches* a value policy's collision rate when the Wilson interval of its pooled "
             f"self-play avoidable collision rate overlaps the value policy's, and its cost when, besides, no RL "
             f"player's mean cost gap exceeds {COST_TOLERANCE:g} times the value policy's larger one (or 0).", ""]
    if probe is not None and Path(probe).is_dir():
        lines += selection_section(Path(probe), [group for groups in cases.values() for group in groups])
    for case, groups in cases.items():
        described = reference_set(campaign, case)
        lines += [f"## {case}", ""]
        if described is not None:
            shipped = "shipped reference set" if described.get("shipped") else "BVP test set"
            planned = described.get("planned_states")
            partial = f" of {planned} planned" if planned and planned != described["states"] else ""
            lines += [f"States: {shipped} `{described['name']}` ({described['states']} states{partial}, from "
                      f"`{described['source']}`).", ""]
        lines += case_table(groups, reference_matches(campaign, case))
        lines += ["", case_sentence(case, groups, reference_matches(campaign, case)), ""]
    paths = plot_campaign(cases, figures / "baselines_steps.png", x="timesteps"), \
        plot_campaign(cases, figures / "baselines_wall.png", x="wall_s")
    lines += ["## Learning curves", "",
              "Training episodes (stochastic policy, both players): mean cost per player episode and collision "
              "fraction of the episodes that ended at each logged timestep, one line per seed, against timesteps "
              "and against training wall-clock time.", ""]
    lines += [f"![{path.stem}]({path.relative_to(out.parent) if path.is_relative_to(out.parent) else path})"
              for path in paths]
    write_bytes(out, ("\n".join(lines) + "\n").encode())
    return out


def main(argv: list[str] | None = None) -> int:
    """Command line: write the report."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--campaign", type=Path, required=True)
    parser.add_argument("--probe", type=Path, default=None, help="campaign folder of the recipe probes")
    parser.add_argument("--out", type=Path, default=Path("results/baselines.md"))
    args = parser.parse_args(argv)
    print(report(args.campaign, args.out, args.probe))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
