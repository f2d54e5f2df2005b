"""The paper's incomplete-information experiment (§IV-A, Table 4): belief-update agents at the intersection.

Grid: (empathetic, non-empathetic) x (correct prior, wrong prior) x (both aggressive, both non-aggressive);
both players share the setting. A prior "a" is Pr(theta = a) = 0.8 for each player, "na" is 0.2. Every setting
rolls the belief agents (:class:`controllers.belief.BeliefAgents`) out in closed loop from the X_GT test states
of the true type pair, dt = 0.05 s, collisions checked every 1 ms. Collision rate as the paper's Col.%: among
test states whose BVP equilibrium is collision-free (and converged), the fraction whose rollout collides; with
no test set, the fraction of all rollouts from seeded X_GT draws.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Mapping

import numpy as np

from controllers.belief import BeliefAgents, BeliefSettings
from hjgames_env.games import make_game, sample_states
from hjgames_env.simulator import rollout
from training.groundtruth.dataset import Dataset

#: (empathetic, initial belief, true type) in the order of the paper's Table 4
ROWS = ((True, "a", "a"), (False, "a", "a"), (True, "na", "na"), (False, "na", "na"),
        (True, "a", "na"), (False, "a", "na"), (True, "na", "a"), (False, "na", "a"))
#: the paper's Table 4 collision rates (%): row -> (hybrid, supervised)
PAPER = dict(zip(ROWS, ((0.00, 0.00), (0.00, 0.00), (0.67, 6.67), (0.67, 6.67), (2.00, 2.67), (2.67, 2.67),
                        (2.00, 8.00), (2.67, 4.00))))


@dataclasses.dataclass(frozen=True)
class BeliefExperimentSettings:
    """The experiment's settings (paper values by default)."""

    dt: float = 0.05  # control and belief-update period (s)
    samples: int = 50  # collision/cost sample points per step: 1 ms
    confident: float = 0.8  # prior Pr(theta = a) of a belief "a"; a belief "na" is 1 - confident
    smoothing: float = 0.05  # eps of p <- (1 - eps) p + eps p(0)
    temperature: float = 1.0  # Boltzmann temperature (cost units)
    count: int = 600  # X_GT draws per true type when no test set is given
    seed: int = 0  # seed of those draws
    rule: str = "map"  # decision rule (controllers.belief_rules.RULES)
    caution: float = BeliefSettings.caution  # cautious rule: least probability of a type its prediction survives
    lookahead: float = BeliefSettings.lookahead  # cautious rule: prediction horizon (s)

    def belief_settings(self, empathetic: bool) -> BeliefSettings:
        """The agents' settings for one belief-update model."""
        return BeliefSettings(empathetic=empathetic, smoothing=self.smoothing, temperature=self.temperature,
                              rule=self.rule, caution=self.caution, lookahead=self.lookahead)


@dataclasses.dataclass(frozen=True)
class TestStates:
    """Initial states of one true type pair and which of them count for the collision rate."""

    x0: np.ndarray  # (N, 4) used states (converged BVP, or draws)
    counted: np.ndarray  # (N,) bool: BVP equilibrium collision-free (all True without a test set)
    source: str  # where they came from

    @classmethod
    def from_dataset(cls, dataset: Dataset, source: str) -> "TestStates":
        """The converged states of a BVP test set (training.groundtruth.dataset.Dataset)."""
        converged = np.asarray(dataset.converged, dtype=bool)
        collision = np.asarray(dataset.collision, dtype=bool)
        return cls(np.asarray(dataset.x0)[converged], ~collision[converged], source)

    @classmethod
    def from_reference(cls, types: tuple[str, str]) -> "TestStates":
        """The converged X_GT states of the shipped reference set of a type pair (training.benchmark)."""
        from training.benchmark.catalogue import load

        reference, entry = load(make_game("intersection", types=types), "gt")
        converged = reference.converged
        return cls(reference.x0[converged], ~reference.collision[converged],
                   f"shipped reference set `{entry['name']}` (version {entry['version']}, sha256 "
                   f"{entry['sha256'][:12]}; {len(reference)} states, {int(converged.sum())} converged)")

    @classmethod
    def drawn(cls, types: tuple[str, str], count: int, seed: int) -> "TestStates":
        """``count`` seeded uniform draws from X_GT (no BVP: every state counts)."""
        game = make_game("intersection", types=types)
        x0 = sample_states(game, "gt", count, np.random.default_rng(seed))
        return cls(x0, np.ones(count, bool), f"{count} X_GT draws, seed {seed} (no BVP test set: all states count)")


@dataclasses.dataclass(frozen=True)
class RowResult:
    """One setting of the grid for one method."""

    method: str
    row: tuple[bool, str, str]
    collided: np.ndarray  # (N,) bool
    counted: np.ndarray  # (N,) bool
    cost: np.ndarray  # (N, 2) each player's realised cost J_i
    beliefs: np.ndarray  # (K + 1, N, 2) Pr(theta_i = a) held by the other player
    times: np.ndarray  # (K + 1,)
    wall_s: float
    rule: str = "map"

    @property
    def collision_rate(self) -> float:
        """Percentage of counted states whose rollout collided."""
        return 100.0 * float(self.collided[self.counted].mean()) if self.counted.any() else float("nan")

    def correct_belief(self, step: int | None = None) -> float:
        """Percentage of (state, player) whose most likely type is the true one at ``step`` (None: all steps)."""
        correct = (self.beliefs >= 0.5) == (self.row[2] == "a")
        return 100.0 * float((correct if step is None else correct[step]).mean())


def run_row(value_functions: Mapping, states: TestStates, row: tuple[bool, str, str], method: str,
            settings: BeliefExperimentSettings = BeliefExperimentSettings()) -> RowResult:
    """Roll the belief agents out from every state for one (setting, initial belief, true type)."""
    empathetic, belief, truth = row
    start = time.perf_counter()
    agents = BeliefAgents(value_functions, settings.belief_settings(empathetic))
    prior = settings.confident if belief == "a" else 1.0 - settings.confident
    types = (truth, truth)
    agents.reset(types, prior=(prior, prior), count=len(states.x0))
    result = rollout(agents.game(types), agents, states.x0, dt=settings.dt, samples=settings.samples)
    return RowResult(method, row, result.collision, states.counted, np.asarray(result.cost),
                     np.array(agents.belief_history), result.times, time.perf_counter() - start, settings.rule)


def complete_information(value_functions: Mapping, states: TestStates, truth: str, method: str,
                         settings: BeliefExperimentSettings = BeliefExperimentSettings()) -> RowResult:
    """Reference: the same rollout with certain, true beliefs (prior Pr(a) = 1 or 0 at the truth; smoothing keeps
    it), i.e. both players on the true pair's value policy at dt: the complete-information closed loop."""
    certain = dataclasses.replace(settings, confident=1.0, rule="map")
    return run_row(value_functions, states, (True, truth, truth), method, certain)


def run_experiment(value_sets: Mapping[str, Mapping], test_states: Mapping[str, TestStates],
                   settings: BeliefExperimentSettings = BeliefExperimentSettings(),
                   progress: Callable | None = None, rules: tuple[str, ...] | None = None) -> list[RowResult]:
    """Every row of the grid for every method and decision rule: ``value_sets`` method -> {pair: value function};
    ``test_states`` true type ("a" or "na") -> its states; ``rules`` default: the settings' one."""
    results = []
    for rule in rules or (settings.rule,):
        ruled = dataclasses.replace(settings, rule=rule)
        for method, values in value_sets.items():
            for row in ROWS:
                results.append(run_row(values, test_states[row[2]], row, method, ruled))
                if progress is not None:
                    progress(results[-1])
    return results


def cost_change(result: RowResult, reference: RowResult) -> float:
    """Mean realised total cost sum_i J_i over the counted states against the reference's from the same states,
    as a fraction: mean(J) / mean(J_ref) - 1."""
    if not np.array_equal(result.counted, reference.counted):
        raise ValueError("the result and its reference come from different test states")
    counted = result.counted
    return float(result.cost[counted].sum(1).mean() / reference.cost[counted].sum(1).mean() - 1.0)


def rule_table(results: list[RowResult], references: list[RowResult], method: str) -> str:
    """For one method, every rule's collision rate (Wilson 95 % interval) and mean realised cost against the
    complete-information closed loop from the same states, per row of the grid, beside the paper's column."""
    from training.experiments.intervals import rate_cell

    rules = list(dict.fromkeys(r.rule for r in results if r.method == method))
    by_key = {(r.rule, r.row): r for r in results if r.method == method}
    reference = {r.row[2]: r for r in references if r.method == method}
    paper_column = 0 if method == "hl" else 1 if method == "sl" else None
    header = ["Belief update model", "Initial belief", "True type"]
    for rule in rules:
        header += [f"`{rule}` Col.% [95 % interval] (collided / counted)", f"`{rule}` cost vs complete"]
    if paper_column is not None:
        header.append(f"paper {('Hybrid', 'Supervised')[paper_column]}")
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for row in ROWS:
        cells = ["(e,e)" if row[0] else "(ne,ne)", f"({row[1]},{row[1]})", f"({row[2]},{row[2]})"]
        for rule in rules:
            r = by_key[(rule, row)]
            cells += [rate_cell(int(r.collided[r.counted].sum()), int(r.counted.sum())),
                      f"{100 * cost_change(r, reference[row[2]]):+.1f} %"]
        if paper_column is not None:
            cells.append(f"{PAPER[row][paper_column]:.2f}%")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def decision_time(value_functions: Mapping, settings: BeliefSettings, steps: int = 500, seed: int = 0) -> float:
    """Median seconds of one belief update plus both players' decisions at one state (batch 1, the caller's
    threads), over ``steps`` random (tau, x) in X_GT with wrong priors (so the rules' fallbacks are exercised)."""
    agents = BeliefAgents(value_functions, settings)
    game = agents.game(("a", "na"))
    rng = np.random.default_rng(seed)
    states = sample_states(game, "gt", steps, rng)
    taus = rng.uniform(0.0, game.horizon, steps)
    agents.reset(("na", "na"), prior=(0.8, 0.8))
    times = []
    for tau, state in zip(taus, states):
        start = time.perf_counter()
        agents(tau, state[None])
        times.append(time.perf_counter() - start)
    return float(np.median(times[len(times) // 10:]))


def reference_table(references: list[RowResult], methods: list[str]) -> str:
    """Collision rates of the complete-information references, one row per true type."""
    by_key = {(r.method, r.row[2]): r for r in references}
    lines = ["| True type | " + " | ".join(f"{m.upper()} Col.% (collided / counted)" for m in methods) + " |",
             "|" + "---|" * (1 + len(methods))]
    for truth in ("a", "na"):
        cells = []
        for method in methods:
            r = by_key[(method, truth)]
            cells.append(f"{r.collision_rate:.2f}% ({int(r.collided[r.counted].sum())} / {int(r.counted.sum())})")
        lines.append(f"| ({truth},{truth}) | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def markdown_table(results: list[RowResult], methods: list[str]) -> str:
    """The Table 4 analogue: collision rates (%) per row and method, with the paper's hybrid/supervised figures."""
    by_key = {(r.method, r.row): r for r in results}
    header = "| Belief update model | Initial belief | True type | " + " | ".join(
        f"{m.upper()} Col.% (collided / counted)" for m in methods) + " | paper Hybrid | paper Supervised |"
    lines = [header, "|" + "---|" * (5 + len(methods))]
    for row in ROWS:
        model = "(e,e)" if row[0] else "(ne,ne)"
        cells = []
        for method in methods:
            r = by_key[(method, row)]
            cells.append(f"{r.collision_rate:.2f}% ({int(r.collided[r.counted].sum())} / {int(r.counted.sum())})")
        hybrid, supervised = PAPER[row]
        lines.append(f"| {model} | ({row[1]},{row[1]}) | ({row[2]},{row[2]}) | " + " | ".join(cells)
                     + f" | {hybrid:.2f}% | {supervised:.2f}% |")
    return "\n".join(lines) + "\n"


def belief_table(results: list[RowResult], methods: list[str]) -> str:
    """How often the most likely type is the true one: over all steps, at t = 1 s and at T; mean Pr(a) at T."""
    by_key = {(r.method, r.row): r for r in results}
    lines = ["| Belief update model | Initial belief | True type | " + " | ".join(
        f"{m.upper()} correct type % (all steps / t = 1 s / T), mean Pr(a) at T" for m in methods) + " |",
        "|" + "---|" * (3 + len(methods))]
    for row in ROWS:
        cells = []
        for method in methods:
            r = by_key[(method, row)]
            second = int(np.argmin(np.abs(r.times - 1.0)))
            cells.append(f"{r.correct_belief():.1f} / {r.correct_belief(second):.1f} / {r.correct_belief(-1):.1f}, "
                         f"{r.beliefs[-1].mean():.3f}")
        lines.append(f"| {'(e,e)' if row[0] else '(ne,ne)'} | ({row[1]},{row[1]}) | ({row[2]},{row[2]}) | "
                     + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def plot_beliefs(results: list[RowResult], method: str, path, states: int = 4) -> None:
    """Beliefs over time for the first ``states`` states of every row of ``method`` (one panel per row)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [r for r in results if r.method == method]
    figure, axes = plt.subplots(2, 4, figsize=(16, 7), sharex=True, sharey=True)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for axis, result in zip(axes.T.ravel(), rows):
        for index in range(min(states, result.beliefs.shape[1])):
            style = dict(color=colours[index % len(colours)], alpha=0.9)
            axis.plot(result.times, result.beliefs[:, index, 0], "-", **style,
                      label=f"state {index}: Pr(θ1=a)" + (" (collided)" if result.collided[index] else ""))
            axis.plot(result.times, result.beliefs[:, index, 1], "--", **style, label=f"state {index}: Pr(θ2=a)")
        empathetic, belief, truth = result.row
        axis.set_title(f"{'(e,e)' if empathetic else '(ne,ne)'} prior ({belief},{belief}) true ({truth},{truth})",
                       fontsize=10)
        axis.axhline(0.5, color="grey", lw=0.5)
        axis.set_ylim(-0.02, 1.02)
    for axis in axes[-1]:
        axis.set_xlabel("t (s)")
    for axis in axes[:, 0]:
        axis.set_ylabel("belief Pr(aggressive)")
    axes[0, 0].legend(fontsize=6, loc="center right")
    figure.suptitle(f"{method.upper()}: beliefs over time (solid: about player 1, dashed: about player 2)")
    figure.tight_layout()
    figure.savefig(path, dpi=90)
    plt.close(figure)
