"""``scipy.integrate.solve_bvp`` with two of its module's helpers routed to faster code, SciPy itself untouched.

>>> result = solve_bvp(fun, bc, times, guess, tol=1e-4)     # as scipy.integrate.solve_bvp

:func:`solve_bvp` runs SciPy's own ``solve_bvp`` from a private copy of its module (``scipy.integrate._bvp``,
loaded once, never registered in ``sys.modules``) whose globals are adapted; importing this module, or solving,
changes nothing in SciPy:

- ``stacked_matmul`` -> ``np.matmul``: SciPy multiplies the stacked ``(m, d, d)`` Jacobian blocks with
  ``np.einsum`` below d = 50 (every game here: d = 14 to 38), slower than the batched BLAS of ``np.matmul``;
  the products are the same up to rounding.
- ``splu`` -> :func:`training.groundtruth.banded_lu.banded_lu`: the collocation Jacobian of a BVP with separated
  boundary conditions is banded once its rows are reordered, and LAPACK's banded LU factorises it faster than
  SuperLU, with the same solutions to rounding.
- ``construct_global_jac`` -> :func:`training.groundtruth.banded_lu.collocation_jacobian` where there are no
  unknown parameters (every BVP here): the Jacobian stays as its blocks, the same values, which the banded LU
  writes into its band directly instead of through a sparse matrix.

A helper is replaced only where the copy has it with the expected form (:func:`adaptations` lists those in use).
"""

from __future__ import annotations

import functools
import importlib.util
from types import ModuleType

import numpy as np

#: the SciPy module whose copy is adapted
MODULE = "scipy.integrate._bvp"


@functools.cache
def adapted_module() -> ModuleType:
    """A private copy of ``scipy.integrate._bvp`` with its block products and factorisation adapted."""
    from scipy.sparse.linalg import splu

    from training.groundtruth.banded_lu import banded_lu, collocation_jacobian

    spec = importlib.util.find_spec(MODULE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    if callable(getattr(module, "stacked_matmul", None)):
        module.stacked_matmul = np.matmul
    if getattr(module, "splu", None) is splu:
        module.splu = banded_lu
        original = getattr(module, "construct_global_jac", None)
        if callable(original):
            def construct_global_jac(n, m, k, i_jac, j_jac, h, df_dy, df_dy_middle, df_dp, df_dp_middle, dbc_dya,
                                     dbc_dyb, dbc_dp):
                if k > 0:
                    return original(n, m, k, i_jac, j_jac, h, df_dy, df_dy_middle, df_dp, df_dp_middle, dbc_dya,
                                    dbc_dyb, dbc_dp)
                return collocation_jacobian(n, m, h, df_dy, df_dy_middle, dbc_dya, dbc_dyb)

            module.construct_global_jac = construct_global_jac
    return module


def adaptations() -> tuple[str, ...]:
    """The helpers of the adapted copy that differ from SciPy's: ``stacked_matmul``, ``splu``,
    ``construct_global_jac`` (or fewer)."""
    import scipy.integrate._bvp as stock

    module = adapted_module()
    return tuple(name for name in ("stacked_matmul", "splu", "construct_global_jac")
                 if getattr(module, name, None) is not getattr(stock, name, None))


def solve_bvp(fun, bc, x, y, **options):
    """``scipy.integrate.solve_bvp(fun, bc, x (m,), y (d, m), **options)`` run by the adapted module copy."""
    return adapted_module().solve_bvp(fun, bc, x, y, **options)
