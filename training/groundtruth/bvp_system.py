"""The open-loop Nash Pontryagin system of any game, derived by autodiff of the game's own methods.

Unknown ``y = (x, p_1, p_2, c)`` of size ``d = 3 n + 2`` at every mesh node:

    x'   = f(x, u*(x, p))                      u* = game.optimal_control (closed-form argmin_u H_i)
    p_i' = -dH_i/dx (x, p_i, u) at u = u*      (each player's Hamiltonian at both players' controls)
    c_i' = l_i(x, u*)                          (running cost carried along, so V_i(t) = c_i(T) - c_i(t) + g_i)

    x(0) = x0,  p_i(T) = dg_i/dx(x(T)),  c(0) = 0.

Derivatives are exact derivatives of the game's own methods, never re-typed formulas. Two backends:

- ``"numpy"`` (default): ``dH/dx`` by the complex step, Im H(x + i h e_j, p, u) / h with h = 1e-30, all n
  directions and all mesh nodes in one numpy evaluation of the Hamiltonian's parts (running cost and dynamics,
  :func:`hjgames_env.games.hamiltonian`). Exact to
  rounding (no subtractive cancellation) because H is analytic in x at fixed controls (the games' only
  non-smooth piece, the control clip, acts on u* before H is evaluated). About 20x cheaper per call than torch,
  whose per-call overhead (about 1.5-9 ms per call for ``torch.func.vjp`` on 2 shared cores) dominates.
- ``"torch"``: ``torch.func.vjp`` of the Hamiltonian, and the exact Jacobian of the right-hand side as a
  ``torch.func.jvp`` with all nodes and tangent directions stacked in one batch (used to check the other).

The Jacobian given to :func:`scipy.integrate.solve_bvp` is either that exact torch Jacobian or forward
differences of the right-hand side, all 3n + 1 evaluations batched in one call (it only steers Newton's
iteration; the solution is fixed by :meth:`PontryaginSystem.fun` and :meth:`PontryaginSystem.bc`).
Everything is float64; numpy arrays in SciPy's layout ``(d, m)`` go in and out.
"""

from __future__ import annotations

import numpy as np
import torch
from torch.func import jacfwd, jacrev, jvp, vjp

from hjgames_env.games import hamiltonian, running_cost, state_dim

COMPLEX_STEP = 1e-30  # complex-step size: Im f(x + i h) / h = f'(x) + O(h^2), no cancellation


class PontryaginSystem:
    """Right-hand side, Jacobians and boundary conditions of the PMP boundary-value problem of ``game``."""

    def __init__(self, game, x0: np.ndarray, backend: str = "numpy"):
        if backend not in ("numpy", "torch"):
            raise ValueError(f"backend must be 'numpy' or 'torch', got {backend!r}")
        self.backend = backend
        self.game = game
        self.n = state_dim(game)
        self.d = 3 * self.n + 2
        self.x0 = np.asarray(x0, dtype=np.float64)
        if self.x0.shape != (self.n,):
            raise ValueError(f"x0 must have shape ({self.n},) for game {game.name!r}, got {self.x0.shape}")
        self._eye = torch.eye(self.d, dtype=torch.float64)
        self._recent: list[tuple[np.ndarray, np.ndarray]] = []  # last two (y, F(y)) of fun, for the Jacobian

    # -- batched torch pieces: rows are mesh nodes -------------------------------------------------------
    def split(self, rows: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """``(B, d) -> x (B, n), p (B, 2, n), c (B, 2)``."""
        n = self.n
        return rows[:, :n], rows[:, n : 3 * n].reshape(-1, 2, n), rows[:, 3 * n :]

    def hamiltonian_gradient(self, x: torch.Tensor, costate: torch.Tensor, control: torch.Tensor) -> torch.Tensor:
        """dH_i/dx at fixed controls: ``(B, n), (B, 2, n), (B, 2, m) -> (B, 2, n)`` (one vjp, two pulls)."""
        values, pull = vjp(lambda z: hamiltonian(self.game, z, costate, control), x)
        ones, zeros = torch.ones_like(values[:, 0]), torch.zeros_like(values[:, 0])
        first = pull(torch.stack([ones, zeros], -1))[0]
        second = pull(torch.stack([zeros, ones], -1))[0]
        return torch.stack([first, second], dim=1)

    def rows_rhs(self, rows: torch.Tensor) -> torch.Tensor:
        """F(y) for every row: ``(B, d) -> (B, d)``."""
        x, costate, _ = self.split(rows)
        control = self.game.optimal_control(x, costate)
        f = self.game.dynamics(x, control)
        gradient = self.hamiltonian_gradient(x, costate, control)
        cost = running_cost(self.game, x, control)
        return torch.cat([f, -gradient.reshape(-1, 2 * self.n), cost], dim=1)

    def rows_jacobian(self, rows: torch.Tensor) -> torch.Tensor:
        """dF/dy for every row as ``(J, B, d)`` with ``[j, k, i] = dF_i/dy_j`` at row k (J = 3n: c never enters F)."""
        count, width = rows.shape
        columns = 3 * self.n
        stacked = rows.unsqueeze(0).expand(columns, count, width).reshape(columns * count, width)
        tangents = self._eye[:columns].unsqueeze(1).expand(columns, count, width).reshape(columns * count, width)
        return jvp(self.rows_rhs, (stacked,), (tangents,))[1].reshape(columns, count, width)

    # -- SciPy adapters ---------------------------------------------------------------------------------
    def rows_rhs_numpy(self, rows: np.ndarray) -> np.ndarray:
        """F(y) for every row with complex-step dH/dx: ``(B, d) -> (B, d)``.

        One complex evaluation of the two parts of :func:`hjgames_env.games.hamiltonian`, the running cost l and
        the dynamics f, at x + i h e_j for all n directions j: the real parts are l(x) and f(x) (exact: the O(h^2)
        terms vanish in float64), the imaginary parts h dl/dx_j and h df/dx_j, so dH_i/dx = dl_i/dx + p_i . df/dx
        (H_i = l_i + p_i . f) without the costate entering complex arithmetic (about 2x faster than the
        Hamiltonian itself on complex inputs).
        """
        n, count = self.n, rows.shape[0]
        x, costate = rows[:, :n], rows[:, n : 3 * n].reshape(-1, 2, n)
        control = self.game.optimal_control(x, costate)
        shifted = (x[None] + (1j * COMPLEX_STEP) * np.eye(n)[:, None, :]).reshape(n * count, n)
        held = np.broadcast_to(control[None], (n,) + control.shape).reshape((n * count,) + control.shape[1:])
        f = self.game.dynamics(shifted, held)  # (n B, n), direction j in rows j B ... (j + 1) B - 1
        cost = running_cost(self.game, shifted, held)  # (n B, 2)
        cost_gradient = (cost.imag / COMPLEX_STEP).reshape(n, count, 2).transpose(1, 2, 0)  # (B, 2, n)
        jacobian = (f.imag / COMPLEX_STEP).reshape(n, count, n).transpose(1, 2, 0)  # (B, n, n): [b, k, j] df_k/dx_j
        gradient = cost_gradient + np.matmul(costate, jacobian)  # (B, 2, n)
        return np.concatenate([f[:count].real, -gradient.reshape(count, 2 * n), cost[:count].real], axis=1)

    def evaluate(self, rows: np.ndarray) -> np.ndarray:
        """F(y) for every row with the chosen backend: ``(B, d) -> (B, d)``."""
        if self.backend == "numpy":
            return self.rows_rhs_numpy(rows)
        return self.rows_rhs(torch.from_numpy(np.ascontiguousarray(rows))).detach().numpy()

    def fun(self, t: np.ndarray, y: np.ndarray) -> np.ndarray:
        """solve_bvp right-hand side: ``(m,), (d, m) -> (d, m)`` (the last two kept for the Jacobian's base)."""
        out = self.evaluate(y.T).T
        self._recent = [(y.copy(), out)] + self._recent[:1]
        return out

    def _known(self, y: np.ndarray) -> np.ndarray | None:
        """F(y) rows ``(m, d)`` if :meth:`fun` just evaluated this ``y`` (SciPy's Jacobian follows its residual)."""
        for seen, out in self._recent:
            if seen.shape == y.shape and np.array_equal(seen, y):
                return out.T
        return None

    def stationary_costate(self, x: np.ndarray, control: np.ndarray) -> np.ndarray:
        """Least-norm own-block costates making ``control`` stationary for H_i: ``(B, n), (B, 2, m) -> (B, 2, n)``.

        Solves dl_i/du_i + (df/du_i)^T p_i = 0 for p_i over player i's own states (other blocks zero), so a
        constant-control guess starts with u*(x, p) equal to its control where that control is interior.
        """
        states = torch.as_tensor(x, dtype=torch.float64)
        controls = torch.as_tensor(control, dtype=torch.float64)
        effort = jacrev(lambda u: self.game.control_cost(u).sum(0))(controls)  # (2, B, 2, m)
        drift = jacrev(lambda u: self.game.dynamics(states, u).sum(0))(controls)  # (n, B, 2, m)
        half = self.n // 2
        costate = torch.zeros(states.shape[0], 2, self.n, dtype=torch.float64)
        for player in range(2):
            block = slice(player * half, (player + 1) * half)
            gradient = effort[player, :, player, :]  # (B, m)
            matrix = drift[block, :, player, :].permute(1, 2, 0)  # (B, m, n/2): (df_block/du_i)^T
            costate[:, player, block] = -(torch.linalg.pinv(matrix) @ gradient.unsqueeze(-1)).squeeze(-1)
        return costate.numpy()

    def fun_jac(self, t: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Exact (autodiff) solve_bvp Jacobian: ``(m,), (d, m) -> (d, d, m)``, ``[i, j, k] = dF_i/dy_j`` at node k."""
        partial = self.rows_jacobian(torch.from_numpy(np.ascontiguousarray(y.T))).detach().numpy()
        return self._scipy_layout(partial, y.shape[1])

    def fun_jac_differences(self, t: np.ndarray, y: np.ndarray, step: float = 1e-7) -> np.ndarray:
        """Forward-difference Jacobian of the right-hand side, compressed by the sparsity pattern (one batch).

        Columns with disjoint row supports (:func:`column_groups`) are perturbed together, so a call costs
        groups + 1 evaluations instead of 3n + 1 (intersection 4 instead of 13), and groups alone where :meth:`fun`
        has just evaluated the same y (SciPy's Newton step evaluates the residual first). Cheaper than
        :meth:`fun_jac` in torch (per-call overhead of nested ``torch.func`` transforms); it only steers Newton's
        iteration, the solution itself is set by :meth:`fun` and :meth:`bc`.
        """
        count = y.shape[1]
        columns = 3 * self.n
        pattern, groups = column_groups(self.game)
        rows = y.T
        steps = step * (1.0 + np.abs(rows[:, :columns]))  # (m, J)
        base = self._known(y)
        shifted = np.repeat(rows[None], len(groups) + (base is None), axis=0)
        for slot, group in enumerate(groups):
            shifted[slot][:, group] += steps[:, group]
        out = self.evaluate(shifted.reshape(-1, self.d)).reshape(len(shifted), count, self.d)
        change = out[: len(groups)] - (out[len(groups) :] if base is None else base[None])  # (G, m, d)
        partial = np.zeros((columns, count, self.d))
        for slot, group in enumerate(groups):
            for column in group:
                support = pattern[:, column]
                partial[column][:, support] = change[slot][:, support] / steps[:, column : column + 1]
        return self._scipy_layout(partial, count)

    def _scipy_layout(self, partial: np.ndarray, count: int) -> np.ndarray:
        """``partial (J, m, d)`` ``[j, k, i] = dF_i/dy_j`` at node k -> SciPy's ``(d, d, m)`` ``[i, j, k]``: a view of a
        node-major array, so that SciPy's own transpose to ``(m, d, d)`` is contiguous for its block products."""
        jacobian = np.zeros((count, self.d, self.d))
        jacobian[:, :, : partial.shape[0]] = partial.transpose(1, 2, 0)
        return jacobian.transpose(1, 2, 0)

    def terminal_gradient(self, x: np.ndarray) -> np.ndarray:
        """dg_i/dx at a single state: ``(n,) -> (2, n)``."""
        if self.backend == "numpy":
            shifted = np.asarray(x)[None] + (1j * COMPLEX_STEP) * np.eye(self.n)
            return (self.game.terminal_cost(shifted).imag / COMPLEX_STEP).T
        return jacrev(self.game.terminal_cost)(torch.as_tensor(x, dtype=torch.float64)).numpy()

    def terminal_hessian(self, x: np.ndarray) -> np.ndarray:
        """d2 g_i/dx2 at a single state: ``(n,) -> (2, n, n)`` (numpy: forward differences of the complex step)."""
        if self.backend == "numpy":
            x = np.asarray(x, dtype=np.float64)
            steps = 1e-6 * (1.0 + np.abs(x))
            points = np.concatenate([x[None], x[None] + np.diag(steps)])  # (n + 1, n)
            shifted = points[:, None, :] + (1j * COMPLEX_STEP) * np.eye(self.n)[None]
            gradient = self.game.terminal_cost(shifted).imag / COMPLEX_STEP  # (n + 1, n, 2): [., j, i] dg_i/dx_j
            return ((gradient[1:] - gradient[0]) / steps[:, None, None]).transpose(2, 1, 0)
        return jacfwd(jacrev(self.game.terminal_cost))(torch.as_tensor(x, dtype=torch.float64)).numpy()

    def bc(self, ya: np.ndarray, yb: np.ndarray) -> np.ndarray:
        """Residuals (x(0) - x0, p(T) - dg/dx(x(T)), c(0)): ``(d,), (d,) -> (d,)``."""
        n = self.n
        return np.concatenate(
            [ya[:n] - self.x0, yb[n : 3 * n] - self.terminal_gradient(yb[:n]).reshape(-1), ya[3 * n :]]
        )

    def bc_jac(self, ya: np.ndarray, yb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(d bc/d ya, d bc/d yb), each ``(d, d)``."""
        n, d = self.n, self.d
        at_start = np.zeros((d, d))
        at_start[:n, :n] = np.eye(n)
        at_start[3 * n :, 3 * n :] = np.eye(2)
        at_end = np.zeros((d, d))
        at_end[n : 3 * n, :n] = -self.terminal_hessian(yb[:n]).reshape(2 * n, n)
        at_end[n : 3 * n, n : 3 * n] = np.eye(2 * n)
        return at_start, at_end


_GROUPS: dict = {}


def column_groups(game, samples: int = 16) -> tuple[np.ndarray, list[list[int]]]:
    """Sparsity pattern ``(d, d)`` (``[i, j]``: F_i depends on y_j) and columns grouped with disjoint supports.

    The pattern is the union of nonzeros of the exact torch Jacobian at random states of the hj box and random
    costates on three scales (interior and saturated controls); computed once per game and cached. A missed
    entry would only slow Newton's iteration, never change the solution.
    """
    try:
        return _GROUPS[game]
    except (KeyError, TypeError):
        pass
    from hjgames_env.games import sample_states

    rng = np.random.default_rng(0)
    n = state_dim(game)
    system = PontryaginSystem(game, np.zeros(n), "torch")
    pattern = np.zeros((system.d, system.d), dtype=bool)
    for name in game.domains:  # every domain: saturating penalties are exactly flat far from contact
        for scale in (1e-2, 1.0, 30.0):
            y = rng.normal(scale=scale, size=(system.d, samples))
            y[:n] = sample_states(game, name, samples, rng).T
            pattern |= (np.abs(system.fun_jac(None, y)) > 0).any(-1)
    groups: list[list[int]] = []
    for column in range(3 * n):
        for group in groups:
            if not (pattern[:, group].any(1) & pattern[:, column]).any():
                group.append(column)
                break
        else:
            groups.append([column])
    try:
        _GROUPS[game] = (pattern, groups)
    except TypeError:
        pass
    return pattern, groups
