"""Grid numerics for the DP solver: ghost cells, ENO2 one-sided derivatives, Lax-Friedrichs, characteristic shift.

Boundary handling: ghost cells along the *positions* are filled by linear extrapolation of the two nodes
nearest the edge, so an affine function is reproduced exactly and no boundary value is imposed; in the
intersection that is exact where it matters (past d = 105 no penalty can act, so each value is affine in
either position there: slope -mu in its own, 0 in the other's). Along the *speeds* ghost cells repeat the edge
value (zero normal derivative): where the flow enters the box (a car braking below 15 m/s or accelerating
past 32 m/s) linear extrapolation of the steep, convex values fed negative costs back in and grew without
bound, while the repeated edge keeps every ghost inside the range of the data (no new extrema).
"""

from __future__ import annotations

import numpy as np


def pad_linear(values: np.ndarray, axis: int, before: int, after: int, constant: bool = False) -> np.ndarray:
    """``values`` with ``before``/``after`` ghost cells along ``axis``: linear extrapolation (``constant``: the
    edge value repeated, i.e. zero normal derivative)."""
    values = np.moveaxis(values, axis, 0)
    count = values.shape[0]
    padded = np.empty((count + before + after,) + values.shape[1:], dtype=values.dtype)
    padded[before : before + count] = values
    if count == 1 or constant:
        padded[:before] = values[0]
        padded[before + count :] = values[-1]
    else:
        low_slope = values[1] - values[0]
        high_slope = values[-1] - values[-2]
        for k in range(1, before + 1):
            padded[before - k] = values[0] - k * low_slope
        for k in range(1, after + 1):
            padded[before + count - 1 + k] = values[-1] + k * high_slope
    return np.moveaxis(padded, 0, axis)


def minmod(first: np.ndarray, second: np.ndarray) -> np.ndarray:
    """The argument of least magnitude when both have the same sign, else 0 (elementwise)."""
    return np.minimum(np.maximum(first, np.minimum(second, 0)), np.maximum(second, 0))  # clip(), but faster


def eno2_derivatives(values: np.ndarray, axis: int, spacing: float, constant: bool = False
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Second-order ENO one-sided derivatives (D^- V, D^+ V) along ``axis``, each the shape of ``values``.

    D^- V_i = (V_i - V_{i-1})/h + minmod(D2_{i-1}, D2_i)/(2h),  D^+ V_i = (V_{i+1} - V_i)/h - minmod(D2_i,
    D2_{i+1})/(2h), D2_k = V_{k+1} - 2 V_k + V_{k-1} (Osher & Fedkiw, ch. 3); two ghost cells each side
    (linear, or ``constant``: see :func:`pad_linear`).
    """
    padded = np.moveaxis(pad_linear(values, axis, 2, 2, constant), axis, 0)
    first = np.diff(padded, axis=0)  # first[j] = V_p[j+1] - V_p[j]; original node i is padded i + 2
    second = np.diff(first, axis=0)  # second[j] = D2 at padded j + 1, i.e. at original j - 1
    count = values.shape[axis]
    correction = 0.5 * minmod(second[:-1], second[1:])  # correction[k] = m(D2_{k-1}, D2_k), k = 0..count
    minus = (first[1 : count + 1] + correction[:count]) / spacing
    plus = (first[2 : count + 2] - correction[1 : count + 1]) / spacing
    return np.moveaxis(minus, 0, axis), np.moveaxis(plus, 0, axis)


def cubic_weights(fraction: np.ndarray) -> np.ndarray:
    """Lagrange weights ``(..., 4)`` on nodes -1, 0, 1, 2 for evaluation at ``fraction`` in [0, 1)."""
    t = np.asarray(fraction, dtype=np.float64)[..., None]
    nodes = np.array([-1.0, 0.0, 1.0, 2.0])
    weights = np.ones(t.shape[:-1] + (4,))
    for j in range(4):
        for k in range(4):
            if k != j:
                weights[..., j] *= (t[..., 0] - nodes[k]) / (nodes[j] - nodes[k])
    return weights


def _runs(whole: np.ndarray):
    """Maximal runs [first, last] of speed indices with the same whole-cell shift."""
    first = 0
    while first < len(whole):
        last = first
        while last + 1 < len(whole) and whole[last + 1] == whole[first]:
            last += 1
        yield first, last
        first = last + 1


def _check_cells(values: np.ndarray, cells: np.ndarray, speed_axis: int) -> np.ndarray:
    cells = np.asarray(cells, dtype=np.float64)
    if cells.shape != (values.shape[speed_axis],) or np.any(cells < 0):
        raise ValueError("a shift needs one non-negative shift per index of speed_axis")
    return cells


def shift_along(values: np.ndarray, axis: int, cells: np.ndarray, speed_axis: int, monotone: bool = True
                ) -> np.ndarray:
    """V(x + c e_axis) by cubic Lagrange interpolation, shift ``c = cells[j] >= 0`` (in cells) per index j of
    ``speed_axis``: the exact solution of the linear advection V_tau = v V_x over a step, sampled at the foot
    of the characteristic (semi-Lagrangian; unconditionally stable, exact for cubics, upwind by construction).
    ``monotone`` clips the result to the two nodes bracketing the foot (Bermejo & Staniforth 1992).
    """
    cells = _check_cells(values, cells, speed_axis)
    whole = np.floor(cells).astype(int)
    weights = cubic_weights(cells - whole).astype(values.dtype)  # (M, 4)
    count = values.shape[axis]
    padded = pad_linear(values, axis, 1, int(whole.max()) + 2)
    result = np.empty_like(values)
    broadcast = [1] * values.ndim
    broadcast[speed_axis] = -1
    for first, last in _runs(whole):  # one vector operation per run of equal whole-cell shifts
        out = [slice(None)] * values.ndim
        out[speed_axis] = slice(first, last + 1)
        target = result[tuple(out)]
        nodes = []
        for k in range(4):
            source = list(out)
            start = whole[first] + k  # padded index of node i + whole - 1 + k, for i = 0
            source[axis] = slice(start, start + count)
            nodes.append(padded[tuple(source)])
            weight = weights[first : last + 1, k].reshape(broadcast)
            if k == 0:
                np.multiply(nodes[0], weight, out=target)
            else:
                target += nodes[k] * weight
        if monotone:
            np.clip(target, np.minimum(nodes[1], nodes[2]), np.maximum(nodes[1], nodes[2]), out=target)
    return result


def bracket_range(low: np.ndarray, high: np.ndarray, axis: int, cells: np.ndarray, speed_axis: int
                  ) -> tuple[np.ndarray, np.ndarray]:
    """(min of ``low``, max of ``high``) over the two nodes bracketing each foot x + c e_axis (as shift_along).

    Chained over two axes it gives the range of the four nodes around a 2D foot, so the limited 2D transport
    clip(bicubic, range) treats both axes alike (clipping after each 1D shift would depend on their order).
    """
    cells = _check_cells(low, cells, speed_axis)
    whole = np.floor(cells).astype(int)
    count = low.shape[axis]
    padded_low = pad_linear(low, axis, 1, int(whole.max()) + 2)
    padded_high = pad_linear(high, axis, 1, int(whole.max()) + 2)
    result_low, result_high = np.empty_like(low), np.empty_like(high)
    for first, last in _runs(whole):
        out = [slice(None)] * low.ndim
        out[speed_axis] = slice(first, last + 1)
        nodes = []
        for k in (1, 2):
            source = list(out)
            source[axis] = slice(whole[first] + k, whole[first] + k + count)
            nodes.append(tuple(source))
        np.minimum(padded_low[nodes[0]], padded_low[nodes[1]], out=result_low[tuple(out)])
        np.maximum(padded_high[nodes[0]], padded_high[nodes[1]], out=result_high[tuple(out)])
    return result_low, result_high
