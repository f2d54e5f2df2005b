"""Banded LU for ``scipy.integrate.solve_bvp``'s collocation Jacobian (LAPACK ``gbtrf``/``gbtrs``).

With separated boundary conditions (each residual depends on y(a) only or on y(b) only: every BVP of this
project) the Jacobian's rows, ordered by their first nonzero column, form a band of width about 3 d around the
diagonal (d unknowns per node): rows for y(a) first, then the collocation blocks, then the rows for y(b).
Gaussian elimination with partial pivoting inside that band (LAPACK) costs O(N d^2) and is 2-3x faster than
SuperLU's general sparse factorisation on these matrices; :func:`banded_lu` falls back to SuperLU wherever the
band would be wide (coupled boundary conditions) or the matrix is not real float64.

:func:`collocation_jacobian` builds that Jacobian as its blocks (:class:`CollocationJacobian`) instead of a sparse
matrix, so :func:`banded_lu` fills the band from the blocks directly, without a sparse matrix's construction and
conversion.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import numpy as np
from scipy.linalg import lapack
from scipy.sparse.linalg import splu


class BandedLU:
    """An LU factorisation of ``P A`` (P the row order making A banded) with SuperLU's ``solve(b)``."""

    def __init__(self, factors: np.ndarray, pivots: np.ndarray, order: np.ndarray, lower: int, upper: int):
        self.factors, self.pivots, self.order = factors, pivots, order
        self.lower, self.upper = lower, upper
        self.shape = (factors.shape[1], factors.shape[1])

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        """x with A x = rhs: ``(N,) or (N, r) -> same``."""
        solution, info = lapack.dgbtrs(self.factors, self.lower, self.upper, np.asarray(rhs)[self.order],
                                       self.pivots)
        if info != 0:
            raise RuntimeError(f"LAPACK dgbtrs failed (info {info})")
        return solution


class CollocationJacobian(NamedTuple):
    """solve_bvp's collocation Jacobian without unknown parameters, as blocks: N = m n rows and columns.

    Rows i n .. (i + 1) n - 1 (i < m - 1) hold ``diagonal[i]`` at columns i n .. (i + 1) n - 1 and
    ``off_diagonal[i]`` at the next n columns; the last n rows (the boundary conditions) hold ``start`` at the
    first n columns and ``end`` at the last n.
    """

    diagonal: np.ndarray  # (m - 1, n, n)
    off_diagonal: np.ndarray  # (m - 1, n, n)
    start: np.ndarray  # (n, n): d bc / d y(a)
    end: np.ndarray  # (n, n): d bc / d y(b)

    @property
    def shape(self) -> tuple[int, int]:
        size = (self.diagonal.shape[0] + 1) * self.diagonal.shape[1]
        return size, size

    @property
    def dtype(self) -> np.dtype:
        return np.result_type(self.diagonal, self.off_diagonal, self.start, self.end)

    def tocsc(self):
        """The same matrix as SciPy builds it (``construct_global_jac``): ``scipy.sparse.csc_matrix``."""
        from scipy.integrate._bvp import compute_jac_indices
        from scipy.sparse import coo_matrix, csc_matrix

        nodes, width = self.diagonal.shape[0] + 1, self.diagonal.shape[1]
        rows, columns = compute_jac_indices(width, nodes, 0)
        values = np.hstack((self.diagonal.ravel(), self.off_diagonal.ravel(), self.start.ravel(), self.end.ravel()))
        return csc_matrix(coo_matrix((values, (rows, columns))))


def collocation_jacobian(n: int, m: int, h: np.ndarray, df_dy: np.ndarray, df_dy_middle: np.ndarray,
                         dbc_dya: np.ndarray, dbc_dyb: np.ndarray) -> CollocationJacobian:
    """solve_bvp's collocation Jacobian without unknown parameters as blocks, by SciPy's block arithmetic
    (``construct_global_jac``; Kierzenka and Shampine 2001, p. 306): ``df_dy (n, n, m)``, ``df_dy_middle
    (n, n, m - 1)``, ``h (m - 1,)``."""
    df_dy = np.transpose(df_dy, (2, 0, 1))
    df_dy_middle = np.transpose(df_dy_middle, (2, 0, 1))
    h = h[:, np.newaxis, np.newaxis]
    diagonal = np.empty((m - 1, n, n), dtype=df_dy.dtype)
    diagonal[:] = -np.identity(n)
    diagonal -= h / 6 * (df_dy[:-1] + 2 * df_dy_middle)
    diagonal -= h**2 / 12 * np.matmul(df_dy_middle, df_dy[:-1])
    off_diagonal = np.empty((m - 1, n, n), dtype=df_dy.dtype)
    off_diagonal[:] = np.identity(n)
    off_diagonal -= h / 6 * (df_dy[1:] + 2 * df_dy_middle)
    off_diagonal += h**2 / 12 * np.matmul(df_dy_middle, df_dy[1:])
    return CollocationJacobian(diagonal, off_diagonal, np.asarray(dbc_dya), np.asarray(dbc_dyb))


def _span(pattern: np.ndarray, width: int) -> tuple[np.ndarray, np.ndarray]:
    """First and last nonzero column of each row of a boolean ``pattern`` (rows, columns); ``width`` / -1 if
    none."""
    columns = np.arange(pattern.shape[1])
    first = np.where(pattern, columns, width).min(1, initial=width)
    last = np.where(pattern, columns, -1).max(1, initial=-1)
    return first, last


def _row_order(first: np.ndarray, last: np.ndarray) -> tuple[np.ndarray, np.ndarray, int, int] | None:
    """Rows ordered by first nonzero column, ties by last (y(a) rows before the first block): (order, each row's
    position, lower and upper band widths), or None where the band would be wide (not worth a banded LU)."""
    size = len(first)
    order = np.lexsort((last, first))
    position = np.empty(size, dtype=np.intp)
    position[order] = np.arange(size)
    lower = int(np.max(position - first, initial=0))
    upper = int(np.max(last - position, initial=0))
    if 2 * lower + upper + 1 > size // 4:
        return None
    return order, position, lower, upper


def _factorise(band: np.ndarray, order: np.ndarray, lower: int, upper: int) -> BandedLU:
    """LAPACK's banded LU of a matrix in band storage ``(2 lower + upper + 1, size)``, rows in ``order``."""
    factors, pivots, info = lapack.dgbtrf(band, lower, upper)
    if info > 0:
        raise RuntimeError("Factor is exactly singular")
    if info < 0:
        raise RuntimeError(f"LAPACK dgbtrf failed (info {info})")
    return BandedLU(factors, pivots, order, lower, upper)


class _BandPlan(NamedTuple):
    """Where a :class:`CollocationJacobian`'s entries go in LAPACK's band: row order, band widths, the entries'
    flat positions in the band and the nonzeros of the blocks' common pattern."""

    order: np.ndarray
    lower: int
    upper: int
    flat: np.ndarray  # (entries,) positions in the band (2 lower + upper + 1, size), row-major
    block_entries: tuple[np.ndarray, np.ndarray]  # (row, column) in a (n, 2n) block of the common pattern


@functools.lru_cache(maxsize=64)
def _band_plan(intervals: int, width: int, pattern_bytes: bytes, start_bytes: bytes, end_bytes: bytes):
    """The :class:`_BandPlan` of a Jacobian with these nonzero patterns (cached: Newton's iterations repeat
    them), or None where the boundary conditions are coupled (a row on both y(a) and y(b)), a row is empty or the
    band would be wide."""
    pattern = np.frombuffer(pattern_bytes, dtype=bool).reshape(width, 2 * width)
    on_start = np.frombuffer(start_bytes, dtype=bool).reshape(width, width)
    on_end = np.frombuffer(end_bytes, dtype=bool).reshape(width, width)
    if (on_start.any(1) & on_end.any(1)).any() or not (on_start | on_end).any(1).all() or not pattern.any(1).all():
        return None
    size = (intervals + 1) * width
    block_first, block_last = _span(pattern, 2 * width)
    start_first, start_last = _span(on_start, width)
    end_first, end_last = _span(on_end, width)
    offsets = width * np.arange(intervals)[:, None]
    boundary = ~on_start.any(1)  # boundary rows on y(b)
    shift = (size - width) * boundary
    first = np.concatenate([(offsets + block_first).ravel(), np.where(boundary, end_first + shift, start_first)])
    last = np.concatenate([(offsets + block_last).ravel(), np.where(boundary, end_last + shift, start_last)])
    layout = _row_order(first, last)
    if layout is None:
        return None
    order, position, lower, upper = layout
    row_in_block, column_in_block = np.nonzero(pattern)
    start_rows, start_columns = np.nonzero(on_start)
    end_rows, end_columns = np.nonzero(on_end)
    boundary_rows = size - width
    rows = np.concatenate([position[(offsets + row_in_block).ravel()], position[boundary_rows + start_rows],
                           position[boundary_rows + end_rows]])
    columns = np.concatenate([(offsets + column_in_block).ravel(), start_columns, size - width + end_columns])
    flat = (lower + upper + rows - columns) * size + columns
    return _BandPlan(order, lower, upper, flat, (row_in_block, column_in_block))


def _banded_blocks(matrix: CollocationJacobian) -> BandedLU | None:
    """:class:`BandedLU` of a :class:`CollocationJacobian` from its blocks, or None (:func:`_band_plan`)."""
    intervals, width = matrix.diagonal.shape[0], matrix.diagonal.shape[1]
    blocks = np.concatenate([matrix.diagonal, matrix.off_diagonal], axis=2)  # (m - 1, n, 2n)
    pattern = (blocks != 0).any(0)  # every interval's nonzeros: one band for all
    on_start, on_end = matrix.start != 0, matrix.end != 0
    plan = _band_plan(intervals, width, pattern.tobytes(), on_start.tobytes(), on_end.tobytes())
    if plan is None:
        return None
    size = (intervals + 1) * width
    band = np.zeros((2 * plan.lower + plan.upper + 1, size))  # band[lower + upper + i - j, j] = A[i, j]
    band.flat[plan.flat] = np.concatenate([blocks[:, plan.block_entries[0], plan.block_entries[1]].ravel(),
                                           matrix.start[on_start], matrix.end[on_end]])
    return _factorise(band, plan.order, plan.lower, plan.upper)


def banded_lu(matrix):
    """:class:`BandedLU` of a sparse square ``matrix`` or a :class:`CollocationJacobian` (rows reordered by first,
    then last nonzero column), else SuperLU.

    Drop-in for :func:`scipy.sparse.linalg.splu` as solve_bvp calls it: an exactly singular factor raises
    ``RuntimeError`` as SuperLU does.
    """
    if isinstance(matrix, CollocationJacobian):
        if matrix.dtype == np.float64 and matrix.shape[0] >= 8:
            factors = _banded_blocks(matrix)
            if factors is not None:
                return factors
    matrix = matrix.tocsc()
    size = matrix.shape[0]
    if matrix.dtype != np.float64 or matrix.shape != (size, size) or size < 8:
        return splu(matrix)
    stored = matrix.data != 0  # solve_bvp stores the boundary blocks whole, zeros included
    rows = matrix.indices[stored]
    columns = np.repeat(np.arange(size), np.diff(matrix.indptr))[stored]
    first, last = np.full(size, size), np.full(size, -1)
    np.minimum.at(first, rows, columns)
    np.maximum.at(last, rows, columns)
    layout = _row_order(first, last)
    if layout is None:  # not usefully banded: general sparse LU
        return splu(matrix)
    order, position, lower, upper = layout
    banded_rows = position[rows]
    band = np.zeros((2 * lower + upper + 1, size))  # LAPACK layout: band[lower + upper + i - j, j] = A[i, j]
    band[lower + upper + banded_rows - columns, columns] = matrix.data[stored]
    return _factorise(band, order, lower, upper)
