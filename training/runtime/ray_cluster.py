"""Joining a Ray cluster: an existing one at an address, or a local one started (and stopped) for the job.

Imports nothing heavy; Ray itself is imported only when a job asks for it (the ``ray`` extra).
"""

from __future__ import annotations

import contextlib
from typing import Iterator

from training.runtime.worker_environment import SINGLE_THREAD

INSTALL_HINT = "pip install 'hjgames[ray]' (or pip install 'ray[rllib]')"


class RayJobError(RuntimeError):
    """A job on Ray could not run or finish; the message says what to do."""


class RayUnavailable(RayJobError):
    """Ray is not installed; the message says how to install it."""


def import_ray(purpose: str = "--backend ray"):
    """The ``ray`` module; :class:`RayUnavailable` naming ``purpose`` and the install command if it is missing."""
    try:
        import ray
    except ImportError:
        raise RayUnavailable(f"{purpose} needs Ray: {INSTALL_HINT}") from None
    return ray


@contextlib.contextmanager
def connected(address: str | None = None, cpus: int | None = None) -> Iterator[object]:
    """Ray, joined to the cluster at ``address`` ("auto": the one ``ray start`` made here) or to a local one.

    Where Ray is already initialised it is used as it stands and left running. Otherwise a local cluster gets
    ``cpus`` CPUs (None: every core) and, like a joined cluster, is disconnected when the block ends.
    """
    ray = import_ray()
    if ray.is_initialized():
        yield ray
        return
    if address is not None:
        ray.init(address=address, log_to_driver=False)
    else:
        ray.init(num_cpus=cpus, include_dashboard=False, log_to_driver=False)
    try:
        yield ray
    finally:
        ray.shutdown()


def single_threaded_runtime() -> dict:
    """The runtime environment of every task: one BLAS thread (:data:`SINGLE_THREAD`), as the process pool's."""
    return {"env_vars": dict(SINGLE_THREAD)}
