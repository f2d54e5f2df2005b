"""Ground-truth open-loop Nash equilibria by Pontryagin's principle: multi-start ``scipy.integrate.solve_bvp``.

>>> from hjgames_env.games import make_game
>>> equilibrium = solve_equilibrium(make_game("intersection"), [18.0, 20.0, 17.0, 22.0])
>>> equilibrium.value0, equilibrium.collision          # doctest: +SKIP

The two-point BVP (see :mod:`training.groundtruth.bvp_system`) is solved from constant-control rollouts on a grid of
controls (``guess_levels`` per control dimension, the same grid for both players, all pairs). Rather than solving every
guess, the guesses are grouped by how their rollout interacts: colliding or not (unless the game's
:class:`~hjgames_env.games.SolverPreset` sets ``pattern_classes``), and the sign pattern of the collision margin's
gradient at the rollout's closest approach (which player passes first, on which side; every guess is its own class where
the preset sets ``every_guess``). Classes are visited by their cheapest rollout, and each class's guesses are solved
cheapest first at a coarse tolerance on a small mesh until ``class_solutions`` converged, or
``colliding_class_solutions`` while every equilibrium the class reached collides (at most ``class_tries`` solves; the
screening mesh is capped at ``coarse_max_nodes``; both per game from its preset). Unless the preset sets
``search_colliding``, collision-free rollouts go first and colliding ones are skipped once a collision-free equilibrium
has converged; of their own interaction class (``game.interaction_class`` of the rollout and of the solution) where the
preset sets ``skip_within_class``, so that a class whose constant-control rollouts all collide (the drones' side of
passage that starts below the other) is still searched. Coarse equilibria are refined (warm start) to ``tolerance``
cheapest first: one that another guess already reached (same cost and path) is refined once, and one whose coarse cost
exceeds the best refined cost by more than ``refine_margin`` plus the observed coarse-to-fine cost change is skipped.
The converged one with the lowest total cost J_1 + J_2 is kept (the paper's Pareto choice). If none converges, the
remaining guesses are tried, then the classes again without the mesh cap. ``search="all"`` coarse-solves every guess
instead (``benchmarks/bvp.py --against-all`` counts the states where the screened search keeps a costlier equilibrium).
More guesses (``guesses``: a value policy's closed loops, :func:`policy_guesses`) are solved after these, coarse then
refined, and kept where they reach a cheaper equilibrium. Every solve is reported; a failure carries a reason.
"""

from __future__ import annotations

import dataclasses
import itertools
import time
from typing import Any, ClassVar

import numpy as np
import torch

from hjgames_env.games import control_dim, solver_preset, state_dim, step
from training.groundtruth.bvp_system import PontryaginSystem
from training.groundtruth.scipy_adapter import solve_bvp

@dataclasses.dataclass(frozen=True)
class BVPSettings:
    """Solver settings (all recorded in dataset metadata)."""

    tolerance: float = 1e-4  # solve_bvp relative collocation residual (and boundary residual)
    coarse_tolerance: float = 5e-2  # screening tolerance before the warm-started refinement
    max_nodes: int = 20000
    coarse_max_nodes: int | None = None  # screening mesh cap (None: the game's preset, else max_nodes);
    # if no guess fits the cap, the class representatives are retried uncapped
    initial_nodes: int | None = None  # uniform mesh of the guesses (None: the game's preset)
    guess_levels: tuple[int, ...] | None = None  # None: the game's preset
    search: str = "classes"  # "classes" (screened multi-start) or "all" (solve every guess)
    refine_margin: float = 0.02  # refine coarse equilibria costing up to (1 + margin) x the best refined one
    class_tries: int | None = None  # classes: most guesses tried per class, rollout-cost order (None: the
    # game's preset)
    class_solutions: int = 1  # classes: stop a class once this many of its guesses converged ...
    colliding_class_solutions: int = 2  # ... or this many, while all of the class's equilibria enter the
    # collision set (colliding equilibria are many: the first found can cost 2x a later one of the same class)
    skip_colliding: bool | None = None  # classes: skip colliding rollouts once a collision-free equilibrium
    # converged (None: per game, off where the preset sets search_colliding)
    skip_within_class: bool | None = None  # skip_colliding counts only a collision-free equilibrium of the colliding
    # rollout's own interaction class (game.interaction_class), so each class is searched until one of its
    # collision-free equilibria converged (None: per game, on where the preset sets it)
    jacobian: str = "differences"  # "differences" (batched, fast) or "autodiff" (exact torch.func)
    derivatives: str = "numpy"  # dH/dx by the complex step in numpy (fast) or "torch" (torch.func.vjp)
    time_step: float = 0.1  # output grid
    collision_step: float = 1e-3  # grid on which the collision flag is checked
    branches: bool = False  # also keep the cheapest equilibrium of every interaction class the game declares
    # (game.interaction_classes): the cheapest coarse solution of each class not yet refined is refined too
    guess_checkpoint: str | None = None  # a value-policy checkpoint whose closed-loop rollout from each state is one
    # more initial guess (policy_guesses), solved after the constant-control ones: the kept cost can only fall
    guess_checkpoint_sha256: str | None = None  # its file's hash, so that a resume with another file is refused

    #: the value a field added to the solver later had before it existed: what a stored manifest without it means
    ABSENT: ClassVar[dict] = {"skip_within_class": False}

    @classmethod
    def stored_defaults(cls) -> dict:
        """What each field means where a stored manifest lacks it: the default, or its :attr:`ABSENT` value."""
        return {**dataclasses.asdict(cls()), **cls.ABSENT}

    def __post_init__(self) -> None:
        if self.search not in ("classes", "all"):
            raise ValueError(f"search must be 'classes' or 'all', got {self.search!r}")
        if self.jacobian not in ("differences", "autodiff"):
            raise ValueError(f"jacobian must be 'differences' or 'autodiff', got {self.jacobian!r}")
        tries = 1 if self.class_tries is None else self.class_tries
        if min(tries, self.class_solutions, self.colliding_class_solutions) < 1:
            raise ValueError(f"class_tries, class_solutions and colliding_class_solutions must be >= 1, got "
                             f"{self.class_tries}, {self.class_solutions}, {self.colliding_class_solutions}")
        if not (self.tolerance > 0 and self.coarse_tolerance >= self.tolerance):
            raise ValueError("need 0 < tolerance <= coarse_tolerance")
        nodes = 3 if self.initial_nodes is None else self.initial_nodes
        if self.time_step <= 0 or self.collision_step <= 0 or nodes < 3:
            raise ValueError("time_step and collision_step must be positive, initial_nodes >= 3")


@dataclasses.dataclass(frozen=True)
class GuessRecord:
    """What happened to one initial guess."""

    index: int
    control: tuple  # the constant control pair ((u_1...), (u_2...))
    stage: str  # "coarse" or "refined"
    status: int  # solve_bvp status (0 = converged), -1 = not solved
    message: str
    iterations: int
    nodes: int
    max_residual: float  # max relative collocation residual
    total_cost: float  # J_1 + J_2 at t = 0 (nan unless converged)


@dataclasses.dataclass
class Equilibrium:
    """The lowest-cost converged equilibrium from x0, or a failure record (``converged`` False, ``reason``)."""

    game: Any
    x0: np.ndarray
    converged: bool
    reason: str
    guesses: list[GuessRecord]
    chosen: int | None = None  # index of the guess that gave the kept equilibrium
    solution: Any = None  # scipy BVP result (dense .sol over y = (x, p_1, p_2, c))
    seconds: float = 0.0
    system: Any = None
    branches: dict = dataclasses.field(default_factory=dict)  # class index -> Equilibrium of that class (settings
    # branches=True; the kept equilibrium is one of them)
    interaction_class: int | None = None  # the kept equilibrium's class (settings branches=True)

    @property
    def guesses_tried(self) -> int:
        return len({record.index for record in self.guesses})

    def _terminal_cost(self) -> np.ndarray:
        return self.game.terminal_cost(self.solution.y[: self.system.n, -1])

    def sample(self, times: np.ndarray) -> dict[str, np.ndarray]:
        """x (K, n), costate (K, 2, n), value (K, 2) and control (K, 2, m) at physical times ``times (K,)``."""
        if not self.converged:
            raise ValueError(f"no equilibrium to sample: {self.reason}")
        n = self.system.n
        y = self.solution.sol(np.asarray(times, dtype=np.float64)).T
        x, costate, carried = y[:, :n], y[:, n : 3 * n].reshape(-1, 2, n), y[:, 3 * n :]
        value = self.solution.y[3 * n :, -1] + self._terminal_cost() - carried
        return {"x": x, "costate": costate, "value": value, "control": self.game.optimal_control(x, costate)}

    @property
    def value0(self) -> np.ndarray:
        """(J_1, J_2) at t = 0."""
        return self.sample(np.zeros(1))["value"][0]

    @property
    def costate0(self) -> np.ndarray:
        """(dV_1/dx, dV_2/dx) at t = 0: ``(2, n)``."""
        return self.sample(np.zeros(1))["costate"][0]

    def min_margin(self, collision_step: float = 1e-3) -> float:
        """Least collision margin over a uniform grid of spacing ``collision_step``."""
        count = int(round(self.game.horizon / collision_step)) + 1
        x = self.sample(np.linspace(0.0, self.game.horizon, count))["x"]
        return float(np.min(self.game.collision_margin(x)))

    @property
    def collision(self) -> bool:
        return self.min_margin() < 0

    def trajectory(self, time_step: float = 0.1) -> dict[str, np.ndarray]:
        """Uniform-grid trajectory: t (K,), x, costate, value, control (as :meth:`sample`)."""
        count = int(round(self.game.horizon / time_step)) + 1
        times = np.linspace(0.0, self.game.horizon, count)
        return {"t": times, **self.sample(times)}


def default_guess_levels(game) -> tuple[int, ...]:
    """Guess levels per control dimension: the game's preset, else 3 each."""
    return solver_preset(game).guess_levels or (3,) * control_dim(game)


def guess_controls(game, levels: tuple[int, ...] | None = None) -> np.ndarray:
    """Constant-control guesses: every pair of per-player grid controls, ``(G, 2, m)``."""
    levels = levels or default_guess_levels(game)
    if len(levels) != control_dim(game) or min(levels) < 1:
        raise ValueError(f"guess_levels needs {control_dim(game)} positive counts, got {levels}")
    axes = [
        np.linspace(low, high, count) if count > 1 else np.array([(low + high) / 2])
        for low, high, count in zip(game.control_low, game.control_high, levels)
    ]
    single = np.array(list(itertools.product(*axes)))  # (S, m)
    return np.array([[first, second] for first in single for second in single])


def rollouts(game, x0: np.ndarray, controls: np.ndarray, nodes: int) -> dict[str, np.ndarray]:
    """Constant-control rollouts of every guess: times (K,), x (G, K, n), cost (G, K, 2), margin (G, K),
    total (G,) = J_1 + J_2, collides (G,) = the rollout enters the collision set."""
    count = controls.shape[0]
    times = np.linspace(0.0, game.horizon, nodes)
    states = [np.repeat(np.asarray(x0, dtype=np.float64)[None], count, 0)]
    costs = [np.zeros((count, 2))]
    margins = [game.collision_margin(states[0])]
    for dt in np.diff(times):
        result = step(game, states[-1], controls, float(dt))
        states.append(result.state)
        costs.append(costs[-1] + result.cost)
        margins.append(result.margin)
    x = np.stack(states, 1)
    total = np.stack(costs, 1)
    margin = np.stack(margins, 1)
    return {"times": times, "x": x, "cost": total, "margin": margin, "collides": margin.min(1) < 0,
            "total": total[:, -1].sum(-1) + game.terminal_cost(x[:, -1]).sum(-1)}


def interaction_classes(game, rolled: dict[str, np.ndarray], by_collision: bool = True) -> list[tuple]:
    """Class key per guess: (rollout collides, sign pattern of d margin/dx at the closest approach: who passes
    first, on which side); the collision flag is None when ``by_collision`` is False."""
    closest = rolled["margin"].argmin(1)
    states = torch.tensor(rolled["x"][np.arange(len(closest)), closest], requires_grad=True)
    (gradient,) = torch.autograd.grad(game.collision_margin(states).sum(), states)
    signs = np.sign(np.where(np.abs(gradient.numpy()) > 1e-9, gradient.numpy(), 0.0)).astype(int)
    return [(bool(hit) if by_collision else None, tuple(row.tolist())) for hit, row in zip(rolled["collides"], signs)]


def _refine(system, controls, coarse, settings, jacobian, records, converged=None) -> tuple[float, int, Any] | None:
    """Refine coarse equilibria (cheapest first) to ``tolerance``; skip those that cannot beat the best refined.

    A coarse equilibrium is refined unless its coarse cost exceeds the best refined cost by more than
    ``refine_margin`` x |best| plus twice the largest coarse-to-refined cost change seen so far. Every converged
    refinement is appended to ``converged`` (a list) as (total cost, guess index, result) when given.
    """
    best, error, kept = None, 0.0, []
    converged = [] if converged is None else converged
    for cost, index, result in coarse:
        if best is not None and cost - 2.0 * error > best[0] + settings.refine_margin * abs(best[0]):
            continue
        if any(_same_equilibrium(system, result, other, cost, other_cost) for other_cost, other in kept):
            continue  # another guess already reached this equilibrium
        kept.append((cost, result))
        refined = _solve_one(system, result.x, result.y, settings.tolerance, settings, jacobian)
        records.append(_record(system, index, controls[index], "refined", refined))
        if refined.status != 0:
            continue
        error = max(error, abs(records[-1].total_cost - cost))
        converged.append((records[-1].total_cost, index, refined))
        if best is None or records[-1].total_cost < best[0]:
            best = (records[-1].total_cost, index, refined)
    return best


def _collision_free(game, result, count: int = 301) -> bool:
    """The solution's state path stays outside the collision set on ``count`` uniform times."""
    times = np.linspace(result.x[0], result.x[-1], count)
    return bool(np.min(game.collision_margin(result.sol(times)[: state_dim(game)].T)) >= 0)


def _same_equilibrium(system, first, second, first_cost, second_cost, tolerance: float = 1e-3) -> bool:
    """Two coarse solutions with equal total cost and state paths (relative ``tolerance``) are one equilibrium."""
    if abs(first_cost - second_cost) > tolerance * (1.0 + abs(first_cost)):
        return False
    times = np.linspace(first.x[0], first.x[-1], 61)
    a, b = first.sol(times)[: system.n], second.sol(times)[: system.n]
    return bool(np.max(np.abs(a - b)) <= 10 * tolerance * (1.0 + np.max(np.abs(a))))


def _solve_one(system, times, guess, tolerance, settings, jacobian, max_nodes=None):
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return solve_bvp(system.fun, system.bc, times, guess, fun_jac=jacobian, bc_jac=system.bc_jac,
                         tol=tolerance, bc_tol=tolerance, max_nodes=max_nodes or settings.max_nodes)


def _record(system, index, control, stage, result) -> GuessRecord:
    total = float("nan")
    if result.status == 0:
        n = system.n
        total = float(result.y[3 * n :, -1].sum() + system.game.terminal_cost(result.y[:n, -1]).sum())
    residual = float(np.max(result.rms_residuals)) if result.rms_residuals.size else float("nan")
    return GuessRecord(index, tuple(map(tuple, np.asarray(control).tolist())), stage, int(result.status),
                       str(result.message), int(result.niter), int(result.x.size), residual, total)


def resolved(game, settings: BVPSettings) -> BVPSettings:
    """``settings`` with every per-game default (the None fields) filled in from the game's
    :func:`~hjgames_env.games.solver_preset` (as recorded in datasets)."""
    preset = solver_preset(game)
    return dataclasses.replace(
        settings,
        guess_levels=tuple(settings.guess_levels or default_guess_levels(game)),
        coarse_max_nodes=min(settings.coarse_max_nodes or preset.coarse_max_nodes or settings.max_nodes,
                             settings.max_nodes),
        class_tries=settings.class_tries or preset.class_tries,
        initial_nodes=settings.initial_nodes or preset.initial_nodes,
        skip_colliding=(not preset.search_colliding if settings.skip_colliding is None else settings.skip_colliding),
        skip_within_class=(preset.skip_within_class if settings.skip_within_class is None
                           else settings.skip_within_class))


def policy_guesses(game, policy, states: np.ndarray, dt: float = 0.02) -> list[tuple[np.ndarray, np.ndarray]]:
    """Closed-loop rollouts of ``policy`` (``controls(time_to_go, x)``) from ``states (S, n)`` as BVP initial guesses:
    per state (times (K,), y (3n + 2, K)) with y = (rollout state, stationary costates of the applied controls,
    carried running cost), the layout of the constant-control guesses."""
    from hjgames_env.simulator import rollout

    states = np.asarray(states, dtype=np.float64)
    result = rollout(game, policy, states, dt=dt)
    x, applied = np.asarray(result.states), np.asarray(result.controls)  # (S, K, n), (S, K - 1, 2, m)
    held = np.concatenate([applied, applied[:, -1:]], 1)
    carried = [np.zeros((len(states), 2))]
    for index in range(applied.shape[1]):
        carried.append(carried[-1] + step(game, x[:, index], applied[:, index], dt).cost)
    system = PontryaginSystem(game, states[0], BVPSettings.derivatives)
    costate = system.stationary_costate(x.reshape(-1, x.shape[-1]), held.reshape(-1, *held.shape[2:]))
    costate = costate.reshape(*x.shape[:2], -1)
    y = np.concatenate([x, costate, np.stack(carried, 1)], -1)  # (S, K, 3n + 2)
    return [(np.asarray(result.times, dtype=np.float64), path.T.copy()) for path in y]


def solve_equilibrium(game, x0, settings: BVPSettings | None = None, guesses=(), **overrides) -> Equilibrium:
    """Lowest-total-cost open-loop Nash equilibrium from ``x0 (n,)``; settings as :class:`BVPSettings` fields;
    ``guesses``: more initial guesses, each (times (K,), y (3n + 2, K)) as :func:`policy_guesses` makes them."""
    settings = dataclasses.replace(settings or BVPSettings(), **overrides)
    start = time.perf_counter()
    system = PontryaginSystem(game, x0, settings.derivatives)
    jacobian = system.fun_jac if settings.jacobian == "autodiff" else system.fun_jac_differences
    settings = resolved(game, settings)
    controls = guess_controls(game, settings.guess_levels)
    rolled = rollouts(game, system.x0, controls, settings.initial_nodes)
    order = np.argsort(rolled["total"], kind="stable")
    cap = settings.coarse_max_nodes
    collides = rolled["collides"]
    skip = settings.search == "classes" and settings.skip_colliding
    within = skip and settings.skip_within_class
    if within and not getattr(game, "interaction_classes", None):
        raise ValueError(f"skip_within_class needs a game that declares interaction_classes; {game.name} declares "
                         "none")
    rollout_class = game.interaction_class(rolled["times"], rolled["x"]) if within else np.zeros(len(controls), int)
    if settings.search == "classes":
        keys = list(range(len(controls))) if solver_preset(game).every_guess else interaction_classes(
            game, rolled, not solver_preset(game).pattern_classes)
        if skip:
            order = order[np.argsort(collides[order], kind="stable")]  # collision-free rollouts first
        members: dict[Any, list[int]] = {}
        for index in order:  # classes by their first rollout, members in order
            members.setdefault(keys[index], []).append(int(index))
        groups = list(members.values())
        tries = settings.class_tries
    else:
        groups, tries = [[int(i)] for i in order], 1
    stages = [(groups, tries, cap), (None, 1, cap)]  # None: every guess the first stage did not try
    if cap < settings.max_nodes:  # nothing fit the screening cap: retry uncapped
        stages.append((groups, tries, settings.max_nodes))
    records: list[GuessRecord] = []
    best: tuple[float, int, Any] | None = None
    tried: set[int] = set()
    ranked: list = []
    refined: list = []
    for stage_groups, stage_tries, stage_cap in stages:
        if stage_groups is None:
            stage_groups = [[int(i)] for i in order if i not in tried]
        coarse = []
        for group in stage_groups:  # a group's guesses in order until enough converged (at most stage_tries)
            attempts, solutions, free_solutions = 0, 0, 0
            for index in group:
                if attempts == stage_tries:
                    break
                if skip and collides[index] and any(free and label == rollout_class[index]
                                                    for _, _, _, free, label in coarse):
                    continue
                attempts += 1
                tried.add(index)
                guess = _initial_guess(system, rolled, controls, index)
                result = _solve_one(system, rolled["times"], guess, settings.coarse_tolerance, settings, jacobian,
                                    stage_cap)
                records.append(_record(system, index, controls[index], "coarse", result))
                if result.status == 0:
                    free = _collision_free(game, result)
                    label = solution_class(game, result) if within else 0
                    coarse.append((records[-1].total_cost, index, result, free, label))
                    solutions, free_solutions = solutions + 1, free_solutions + free
                    needed = settings.class_solutions if free_solutions else max(settings.class_solutions,
                                                                                settings.colliding_class_solutions)
                    if solutions >= needed:
                        break
        if not coarse:
            continue
        ranked = [item[:3] for item in sorted(coarse, key=lambda item: item[0])]
        refined = []
        best = _refine(system, controls, ranked, settings, jacobian, records, refined)
        if best is not None:
            break
    for number, (times, guess) in enumerate(guesses):  # each solved coarse, then refined; kept where cheaper
        coarse_result = _solve_one(system, np.asarray(times), np.asarray(guess), settings.coarse_tolerance, settings,
                                   jacobian, cap)
        records.append(_record(system, -1 - number, np.zeros_like(controls[0]), "guess coarse", coarse_result))
        if coarse_result.status != 0:
            continue
        result = _solve_one(system, coarse_result.x, coarse_result.y, settings.tolerance, settings, jacobian)
        records.append(_record(system, -1 - number, np.zeros_like(controls[0]), "guess refined", result))
        if result.status == 0:
            refined.append((records[-1].total_cost, -1 - number, result))
            if best is None or records[-1].total_cost < best[0]:
                best = refined[-1]
    if best is None:
        reasons = sorted({f"{r.stage}: {r.message}" for r in records})
        reason = f"no guess converged ({len(records)} solves): " + "; ".join(reasons)
        return Equilibrium(game, system.x0, False, reason, records, seconds=time.perf_counter() - start,
                           system=system)
    if not settings.branches:
        return Equilibrium(game, system.x0, True, "", records, best[1], best[2], time.perf_counter() - start, system)
    branches = _branches(system, controls, ranked, refined, settings, jacobian, records)
    chosen = solution_class(game, best[2])
    branches[chosen] = best  # the kept equilibrium is the cheapest of all, so of its class
    seconds = time.perf_counter() - start
    equilibria = {label: Equilibrium(game, system.x0, True, "", [], index, result, seconds, system)
                  for label, (_, index, result) in sorted(branches.items())}
    return Equilibrium(game, system.x0, True, "", records, best[1], best[2], seconds, system, equilibria, chosen)


def solution_class(game, result, count: int = 301) -> int:
    """``game.interaction_class`` of a BVP solution's state path on ``count`` uniform times."""
    times = np.linspace(result.x[0], result.x[-1], count)
    return int(game.interaction_class(times, result.sol(times)[: state_dim(game)].T))


def _branches(system, controls, ranked, refined, settings, jacobian, records) -> dict[int, tuple]:
    """Class index -> the cheapest refined (total, guess index, result) of that class: from the refined
    equilibria, then by refining each missing class's cheapest coarse solution (classes of the paths)."""
    game = system.game
    if not getattr(game, "interaction_classes", None):
        raise ValueError(f"branches=True needs a game that declares interaction_classes; {game.name} declares none")
    branches: dict[int, tuple] = {}
    for cost, index, result in sorted(refined, key=lambda item: item[0]):
        branches.setdefault(solution_class(game, result), (cost, index, result))
    for cost, index, result in ranked:  # cheapest coarse first
        label = solution_class(game, result)
        if label in branches:
            continue
        solved = _solve_one(system, result.x, result.y, settings.tolerance, settings, jacobian)
        records.append(_record(system, index, controls[index], "branch", solved))
        if solved.status == 0 and solution_class(game, solved) == label:
            branches[label] = (records[-1].total_cost, index, solved)
    return branches


def _initial_guess(system, rolled, controls, index) -> np.ndarray:
    """y on the guess mesh: rollout state, stationary costate for the held control, carried rollout cost."""
    x = rolled["x"][index]
    held = np.repeat(controls[index][None], x.shape[0], 0)
    costate = system.stationary_costate(x, held)
    return np.concatenate([x, costate.reshape(x.shape[0], -1), rolled["cost"][index]], axis=1).T


def solve_from(equilibrium: Equilibrium, x0, settings: BVPSettings | None = None, **overrides) -> Equilibrium:
    """Warm start (continuation): solve from ``x0`` with ``equilibrium``'s converged mesh and solution as guess."""
    if not equilibrium.converged:
        raise ValueError(f"cannot warm-start from a failed solve: {equilibrium.reason}")
    settings = dataclasses.replace(settings or BVPSettings(), **overrides)
    start = time.perf_counter()
    game = equilibrium.game
    system = PontryaginSystem(game, x0, settings.derivatives)
    jacobian = system.fun_jac if settings.jacobian == "autodiff" else system.fun_jac_differences
    guess = equilibrium.solution.y.copy()
    guess[: system.n] += (system.x0 - equilibrium.x0)[:, None]
    result = _solve_one(system, equilibrium.solution.x, guess, settings.tolerance, settings, jacobian)
    control = np.asarray(equilibrium.guesses[0].control) if equilibrium.guesses else np.zeros((2, 1))
    records = [_record(system, -1, control, "warm", result)]
    seconds = time.perf_counter() - start
    if result.status != 0:
        return Equilibrium(game, system.x0, False, f"warm start failed: {result.message}", records,
                           seconds=seconds, system=system)
    return Equilibrium(game, system.x0, True, "", records, -1, result, seconds, system)
