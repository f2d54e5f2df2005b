"""General-sum grid dynamic programming for the intersection: two coupled HJ values on (d1, v1, d2, v2).

In time-to-go tau = T - t, each value solves V_i,tau = H_i(x, grad V_i, u_1*, u_2*) with V_i(0, x) = g_i(x),
H_i = l_i + grad V_i . f and u_j* = game.optimal_control(x, (grad V_1, grad V_2))[j]: each player's control
is the closed-form optimum of *its own* value gradient and enters the other's Hamiltonian (paper SV-B).

Scheme (Strang splitting per step h, ``T_{h/2} S_h T_{h/2}``):
- T (transport in d): d_i' = v_i is linear with a speed that is constant along d_i, so V_tau = v . grad_d V + P
  is solved exactly along its characteristics: V(tau + h, x) = V(tau, x + v h) + int_0^h P_i(x + v s) ds, the foot
  sampled by bicubic Lagrange interpolation clipped to the four nodes around it (no new extrema, both axes
  alike; upwind by construction, no CFL limit), the penalty integral by
  Gauss-Legendre quadrature of ``game.penalty`` (computed once; the step is uniform).
- S (speeds): V_tau = l_i(u) + p_v1 u_1 + p_v2 u_2 by ENO2 one-sided derivatives, local Lax-Friedrichs
  dissipation and SSP-RK2; h = T / ceil(T / h_max) with h_max = CFL dv / (alpha_1 + alpha_2), alpha_j the
  largest |u_j| the control bounds allow.
Boundaries: ghost cells, linear in the positions and constant in the speeds (see :mod:`training.dp.schemes`).
Values are float32; every loop runs over d1 slabs so the paper's dx = 0.3 grid (about 300M nodes per value)
fits in 24 GiB.

Symmetric type pairs solve V_1 only: V_2(d1, v1, d2, v2) = V_1(d2, v2, d1, v1) (the scheme treats the two
cars' axes alike, so this is the full solve up to rounding; tested), refreshed after every stage. The slabs
are independent within a sweep and run on a thread pool (numpy releases the GIL), ``threads`` = all cores.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from hjgames_env.games import Box, Intersection, game_parameters
from training.dp.schemes import bracket_range, eno2_derivatives, shift_along
from training.dp.value import DPValue, atomic_save_npz


@dataclasses.dataclass(frozen=True)
class DPSettings:
    """Grid and scheme of the DP solver."""

    position_step: float = 1.0  # target spacing of the d axes (m); the axes hit the box edges exactly
    speed_step: float | None = None  # target spacing of the v axes (m/s); None = position_step
    cfl: float = 0.8  # Courant number of the speed (v) directions, <= 0.8 advised, <= 1 required
    snapshot_interval: float = 0.1  # time-to-go between stored value grids (s); the end points always kept
    quadrature_points: int = 4  # Gauss-Legendre nodes for the penalty integral along a half step
    box: Box | None = None  # grid box over (d1, v1, d2, v2); None = game.domains["hj"]

    def __post_init__(self) -> None:
        if self.position_step <= 0 or (self.speed_step is not None and self.speed_step <= 0):
            raise ValueError("grid steps must be positive")
        if not 0 < self.cfl <= 1:
            raise ValueError(f"cfl must lie in (0, 1], got {self.cfl}")
        if self.snapshot_interval <= 0 or self.quadrature_points < 1:
            raise ValueError("snapshot_interval must be positive and quadrature_points >= 1")


def grid_axes(game, settings: DPSettings) -> tuple[np.ndarray, ...]:
    """The four uniform axes (d1, v1, d2, v2) spanning the box at about the requested steps."""
    box = settings.box or game.domains["hj"]
    if box.dim != 4:
        raise ValueError(f"the DP grid needs a 4D box, got {box.dim}D")
    steps = [settings.position_step, settings.speed_step or settings.position_step] * 2
    return tuple(
        np.linspace(lo, hi, max(2, int(round((hi - lo) / step)) + 1))
        for lo, hi, step in zip(box.low, box.high, steps)
    )


def _check_structure(game) -> None:
    """The scheme needs d_i' = v_i, v_i' = u_i (read from game.dynamics, never assumed)."""
    rng = np.random.default_rng(0)
    x = rng.uniform(1.0, 30.0, size=(16, 4))
    u = rng.uniform(-5.0, 5.0, size=(16, 2, 1))
    if not isinstance(game, Intersection):
        raise ValueError("the DP solver handles the intersection game only")
    f = game.dynamics(x, u)
    if not np.allclose(f, np.stack([x[:, 1], u[:, 0, 0], x[:, 3], u[:, 1, 0]], -1)):
        raise ValueError("the DP solver needs double-integrator dynamics d' = v, v' = u")
    costate = rng.normal(scale=20.0, size=(16, 2, 4))
    only_speeds = np.zeros_like(costate)
    only_speeds[:, 0, 1], only_speeds[:, 1, 3] = costate[:, 0, 1], costate[:, 1, 3]
    if not np.allclose(game.optimal_control(x, costate), game.optimal_control(x, only_speeds)):
        raise ValueError("the DP solver needs u_i* to depend on the costate only through dV_i/dv_i")


def _states(axes, chunk: slice) -> np.ndarray:
    """Grid states of the d1 slabs in ``chunk``: ``(C, M1, N2, M2, 4)`` float64."""
    d1, v1, d2, v2 = axes
    first = d1[chunk]
    x = np.empty((len(first), len(v1), len(d2), len(v2), 4))
    x[..., 0] = first[:, None, None, None]
    x[..., 1] = v1[None, :, None, None]
    x[..., 2] = d2[None, None, :, None]
    x[..., 3] = v2[None, None, None, :]
    return x


def _chunks(axes, target: int = 1 << 18) -> list[slice]:
    """d1 slabs grouped into chunks of about ``target`` nodes (cache-sized work for the speed part)."""
    per_slab = len(axes[1]) * len(axes[2]) * len(axes[3])
    size = max(1, target // per_slab)
    return [slice(k, min(k + size, len(axes[0]))) for k in range(0, len(axes[0]), size)]


def _penalty_integral(game, axes, duration: float, nodes: int, each) -> np.ndarray:
    """int_0^duration P_i(x + (v1, 0, v2, 0) s) ds on the grid, Gauss-Legendre: ``(2, N1, M1, N2, M2)`` float32.

    ``each(function, chunks)`` runs the chunks (the solver's thread pool)."""
    points, weights = np.polynomial.legendre.leggauss(nodes)
    times = 0.5 * duration * (points + 1.0)
    weights = 0.5 * duration * weights
    result = np.empty((2,) + tuple(len(a) for a in axes), dtype=np.float32)

    def integrate(chunk):
        x = _states(axes, chunk)
        total = np.zeros(x.shape[:-1] + (2,))
        for s, w in zip(times, weights):
            moved = x.copy()
            moved[..., 0] += x[..., 1] * s
            moved[..., 2] += x[..., 3] * s
            total += w * game.penalty(moved)
        result[:, chunk] = np.moveaxis(total, -1, 0)

    each(integrate, _chunks(axes))
    return result


def _speed_rate(game, values: np.ndarray, states: np.ndarray, steps: tuple[float, float],
                players: tuple[int, ...] = (0, 1)) -> np.ndarray:
    """S-part rate of ``players``' values on a chunk of d1 slabs: ``values (2, C, M1, N2, M2) -> (len(players), ...)``.

    Local Lax-Friedrichs flux in time-to-go form, V_tau = H(p_bar) + sum_k alpha_k (p^+_k - p^-_k) / 2 (the LF
    flux of -H, so a diffusion that vanishes at second order where V is smooth), of H_i = control_cost_i(u) +
    p_i,v1 u_1 + p_i,v2 u_2 (v_j' = u_j, checked at setup) at the central derivatives p_bar, u =
    game.optimal_control of the own central derivatives; alpha_ii = max |u_i*| over [p^-, p^+], alpha_ij = |u_j|.
    """
    speed_axes = (1, 3)  # v1, v2 axes of a chunk (C, M1, N2, M2)
    minus, plus = {}, {}
    for i in range(2):
        for j, axis in enumerate(speed_axes):
            if i in players or i == j:  # the others' own derivatives set their controls
                minus[i, j], plus[i, j] = eno2_derivatives(values[i], axis, steps[j], constant=True)
    own = np.empty((3, 2) + values.shape[1:], dtype=values.dtype)  # rows: central, minus, plus of dV_i/dv_i
    for i in range(2):
        np.add(minus[i, i], plus[i, i], out=own[0, i])
        own[0, i] *= 0.5
        own[1, i], own[2, i] = minus[i, i], plus[i, i]
    # Read as a joint costate (3, ..., 2, 4) whose entries of player i all equal dV_i/dv_i (optimal_control reads
    # only that entry: checked at setup), so no (..., 2, 4) array is written.
    strides = (own.strides[0],) + own.strides[2:] + (own.strides[1], 0)
    costate = np.lib.stride_tricks.as_strided(own, (3,) + values.shape[1:] + (2, 4), strides, writeable=False)
    joint = game.optimal_control(np.broadcast_to(states, (3,) + states.shape), costate)  # (3, ..., 2, 1)
    effort = np.moveaxis(game.control_cost(joint[0]), -1, 0)  # (2, ...)
    control = np.ascontiguousarray(np.moveaxis(joint[..., 0], -1, 1))  # (3, 2, ...)
    rate = np.empty((len(players),) + values.shape[1:], dtype=values.dtype)
    for row, i in enumerate(players):
        j = 1 - i
        own_speed = np.maximum(np.abs(control[1, i]), np.abs(control[2, i]))  # u_i* is monotone in p
        total = rate[row]
        np.multiply(control[0, i], own[0, i], out=total)
        total += effort[i]
        total += 0.5 * own_speed * (plus[i, i] - minus[i, i])
        # the other's term is linear in dV_i/dv_j with speed u_j: its LF flux with alpha = |u_j| is upwinding
        total += np.maximum(control[0, j], 0) * plus[i, j]
        total += np.minimum(control[0, j], 0) * minus[i, j]
    return rate


class _Solver:
    """One run's grid, step and penalty integrals; ``transport`` and ``speeds`` advance ``values`` in place."""

    def __init__(self, game, settings: DPSettings, threads: int | None = None, use_symmetry: bool = True):
        _check_structure(game)
        self.game, self.settings = game, settings
        self.axes = grid_axes(game, settings)
        same_axes = np.array_equal(self.axes[0], self.axes[2]) and np.array_equal(self.axes[1], self.axes[3])
        self.players = (0,) if use_symmetry and game.symmetric and same_axes else (0, 1)
        threads = (os.cpu_count() or 1) if threads is None else threads
        if threads < 1:
            raise ValueError(f"threads must be >= 1, got {threads}")
        self.pool = ThreadPoolExecutor(threads) if threads > 1 else None
        self.chunks = _chunks(self.axes)
        self.spacing = [float(a[1] - a[0]) for a in self.axes]
        bound = [max(abs(lo), abs(hi)) for lo, hi in zip(game.control_low, game.control_high)][0]
        largest = settings.cfl * min(self.spacing[1], self.spacing[3]) / (2 * bound)
        self.step_count = max(1, math.ceil(game.horizon / largest - 1e-9))
        self.step = game.horizon / self.step_count
        zero = np.zeros((len(self.axes[1]), 2, 1))
        speeds = game.dynamics(np.stack([np.zeros_like(self.axes[1]), self.axes[1]] * 2, -1), zero)
        if np.any(speeds[:, 0] < 0):
            raise ValueError("the grid's speeds must be non-negative (cars drive forward)")
        self.speed = speeds[:, 0], speeds[:, 2]
        quadrature = settings.quadrature_points
        self.penalty = {fraction: _penalty_integral(game, self.axes, fraction * self.step, quadrature, self._each)
                        for fraction in (0.5, 1.0)}

    def _each(self, function, items) -> None:
        """``function(item)`` for every item, on the pool when there is one (items must not overlap)."""
        if self.pool is None:
            for item in items:
                function(item)
        else:
            for future in [self.pool.submit(function, item) for item in items]:
                future.result()

    def mirror(self, values: np.ndarray) -> None:
        """V_2 = V_1 with the cars exchanged, in place (symmetric pairs only solve V_1)."""
        if self.players == (0,):
            values[1] = values[0].transpose(2, 3, 0, 1)

    def close(self) -> None:
        if self.pool is not None:
            self.pool.shutdown()

    def terminal(self) -> np.ndarray:
        values = np.empty((2,) + tuple(len(a) for a in self.axes), dtype=np.float32)

        def fill(chunk):
            values[:, chunk] = np.moveaxis(self.game.terminal_cost(_states(self.axes, chunk)), -1, 0)

        self._each(fill, self.chunks)
        return values

    def transport(self, values: np.ndarray, fraction: float) -> None:
        """T over ``fraction`` of a step: exact d-advection (cubic foot) plus the penalty integral, in place.

        Done in cache-sized blocks (d1 shift over blocks of d2, d2 shift over chunks of d1) without full-size
        temporaries beyond one scratch array.
        """
        duration = fraction * self.step
        cells = (self.speed[0] * duration / self.spacing[0], self.speed[1] * duration / self.spacing[2])
        shifted, low, high = (np.empty_like(values[0]) for _ in range(3))
        per_row = values.shape[1] * values.shape[2] * values.shape[4]  # (d1, v1, one d2, v2)
        width = max(1, (1 << 18) // per_row)
        blocks = [(slice(None), slice(None), slice(start, min(start + width, values.shape[3])))
                  for start in range(0, values.shape[3], width)]
        for i in self.players:
            def along_first(block, i=i):  # along d1, in blocks of d2
                source = values[i][block]
                shifted[block] = shift_along(source, 0, cells[0], 1, monotone=False)
                low[block], high[block] = bracket_range(source, source, 0, cells[0], 1)

            def along_second(chunk, i=i):  # along d2, in chunks of d1; then the 2D limiter and the penalty
                result = shift_along(shifted[chunk], 2, cells[1], 3, monotone=False)
                floor, ceiling = bracket_range(low[chunk], high[chunk], 2, cells[1], 3)
                np.clip(result, floor, ceiling, out=result)
                np.add(result, self.penalty[fraction][i, chunk], out=values[i, chunk])

            self._each(along_first, blocks)
            self._each(along_second, self.chunks)
        self.mirror(values)

    def speeds(self, values: np.ndarray) -> None:
        """S_h: SSP-RK2 of the speed part, chunk by chunk of d1 slabs (no coupling along d1), in place."""
        steps, h, solved = (self.spacing[1], self.spacing[3]), self.step, slice(0, len(self.players))
        stage = np.empty_like(values)

        def first(chunk):
            states = _states(self.axes, chunk)
            rate = _speed_rate(self.game, values[:, chunk], states, steps, self.players)
            np.add(values[solved, chunk], h * rate, out=rate)
            stage[solved, chunk] = rate

        def second(chunk):
            states = _states(self.axes, chunk)
            rate = _speed_rate(self.game, stage[:, chunk], states, steps, self.players)
            rate *= h
            rate += stage[solved, chunk]
            rate += values[solved, chunk]
            rate *= 0.5
            values[solved, chunk] = rate

        self._each(first, self.chunks)
        self.mirror(stage)  # the second stage reads both values everywhere
        self._each(second, self.chunks)
        self.mirror(values)


def solve(game, settings: DPSettings = DPSettings(), progress: bool = True, checkpoint: str | None = None,
          checkpoint_every: float = 300.0, threads: int | None = None, use_symmetry: bool = True) -> DPValue:
    """Solve both values backward from tau = 0 (V_i = g_i) to tau = T; resumable through ``checkpoint`` (npz).

    ``threads`` (default: all cores) changes only the speed; ``use_symmetry`` (V_1 alone for symmetric pairs)
    changes the values by rounding only.
    """
    solver = _Solver(game, settings, threads, use_symmetry)
    try:
        return _run(solver, game, settings, progress, checkpoint, checkpoint_every)
    finally:
        solver.close()


def _run(solver: _Solver, game, settings: DPSettings, progress: bool, checkpoint: str | None,
         checkpoint_every: float) -> DPValue:
    stride = max(1, round(settings.snapshot_interval / solver.step))
    description = json.dumps({"game": game_parameters(game), "settings": _plain(settings)}, sort_keys=True)
    values, done, times, snapshots = solver.terminal(), 0, [0.0], []
    snapshots.append(values.copy())
    if checkpoint and os.path.exists(checkpoint):
        with np.load(checkpoint) as saved:
            if str(saved["description"]) == description:
                values, done = saved["values"], int(saved["done"])
                times, snapshots = list(saved["times"]), list(saved["snapshots"])
    from tqdm import tqdm

    last_save = time.monotonic()
    if done == 0:  # Strang: T_{h/2} S_h T_{h/2}, the inner half steps merged into T_h (checkpoints hold that state)
        solver.transport(values, 0.5)
    for index in tqdm(range(done, solver.step_count), initial=done, total=solver.step_count,
                      disable=not progress, desc=f"DP {'x'.join(str(len(a)) for a in solver.axes)}"):
        solver.speeds(values)
        finished = index + 1
        if finished % stride == 0 or finished == solver.step_count:  # close the Strang step on a copy, so
            snapshot = values.copy()  # the snapshot interval never changes the numerics
            solver.transport(snapshot, 0.5)
            times.append(finished * solver.step)
            snapshots.append(snapshot)
        if finished < solver.step_count:
            solver.transport(values, 1.0)
        if checkpoint and time.monotonic() - last_save > checkpoint_every and finished < solver.step_count:
            atomic_save_npz(checkpoint, description=description, values=values, done=finished,
                            times=np.array(times), snapshots=np.stack(snapshots))
            last_save = time.monotonic()
    metadata = {"game": game_parameters(game), "settings": _plain(settings), "time_step": solver.step,
                "steps": solver.step_count, "shape": [len(a) for a in solver.axes]}
    return DPValue(game, solver.axes, np.array(times), np.stack(snapshots), metadata)


def _plain(settings: DPSettings) -> dict:
    plain = dataclasses.asdict(settings)
    if settings.box is not None:
        plain["box"] = {"low": list(settings.box.low), "high": list(settings.box.high)}
    return plain
