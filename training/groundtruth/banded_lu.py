"""Banded LU for ``scipy.integrate.solve_bvp``'s collocation Jacobian (LAPACK ``gbtrf``/``gbtrs``).

With separated boundary conditions (each residual depends on y(a) only or on y(b) only: every BVP of this
project) the Jacobian's rows, ordered by their first nonzero column, form a band of width about 3 d around the
diagonal (d unknowns per node): rows for y(a) first, then the collocation blocks, then the rows for y(b).
Gaussian elimination with partial pivoting inside that band (LAPACK) costs O(N d^2) and is 2-3x faster than
SuperLU's general sparse factorisation on these matrices; :func:`banded_lu` falls back to SuperLU wherever the
band would be wide (coupled boundary conditions) or the matrix is not real float64.
"""

from __future__ import annotations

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


def banded_lu(matrix):
    """:class:`BandedLU` of a sparse square ``matrix`` (rows reordered by first, then last nonzero column), else
    SuperLU.

    Drop-in for :func:`scipy.sparse.linalg.splu` as solve_bvp calls it: an exactly singular factor raises
    ``RuntimeError`` as SuperLU does.
    """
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
    order = np.lexsort((last, first))  # by first nonzero column, ties by last: y(a) rows before the first block
    position = np.empty(size, dtype=np.intp)
    position[order] = np.arange(size)
    banded_rows = position[rows]
    lower = int(np.max(banded_rows - columns, initial=0))
    upper = int(np.max(columns - banded_rows, initial=0))
    if 2 * lower + upper + 1 > size // 4:  # not usefully banded: general sparse LU
        return splu(matrix)
    band = np.zeros((2 * lower + upper + 1, size))  # LAPACK layout: band[lower + upper + i - j, j] = A[i, j]
    band[lower + upper + banded_rows - columns, columns] = matrix.data[stored]
    factors, pivots, info = lapack.dgbtrf(band, lower, upper)
    if info > 0:
        raise RuntimeError("Factor is exactly singular")
    if info < 0:
        raise RuntimeError(f"LAPACK dgbtrf failed (info {info})")
    return BandedLU(factors, pivots, order, lower, upper)
