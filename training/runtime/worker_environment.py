"""One BLAS thread per worker process: the environment variables BLAS libraries read when they load.

Imports nothing heavy, so a script can apply them before numpy loads (``apply()`` first thing). Worker
processes of ``hjgames data`` start with them: numpy's BLAS (solve_bvp's block products) would otherwise start
a thread per core in every worker and oversubscribe the machine.
"""

from __future__ import annotations

import contextlib
import os

SINGLE_THREAD = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def apply() -> None:
    """Set :data:`SINGLE_THREAD` where the user has not (effective only before numpy is imported)."""
    for name, value in SINGLE_THREAD.items():
        os.environ.setdefault(name, value)


@contextlib.contextmanager
def single_threaded_children():
    """:data:`SINGLE_THREAD` in ``os.environ`` (where the user has not set them) while child processes start."""
    added = {name: value for name, value in SINGLE_THREAD.items() if name not in os.environ}
    os.environ.update(added)
    try:
        yield
    finally:
        for name in added:
            os.environ.pop(name, None)
