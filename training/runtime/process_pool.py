"""Spawned worker processes that stop together: (index, result) as jobs finish; on any exception, no orphans."""

from __future__ import annotations

import signal
from concurrent.futures import ProcessPoolExecutor, as_completed
from multiprocessing import active_children, get_context
from typing import Callable, Iterator, Sequence

from training.runtime.worker_environment import single_threaded_children


def ignore_interrupt() -> None:
    """Worker initialiser: a terminal's Ctrl-C reaches the whole process group; the parent decides the shutdown."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def completed(function: Callable, jobs: Sequence[tuple], workers: int, join_seconds: float = 30.0
              ) -> Iterator[tuple[int, object]]:
    """(index, ``function(*jobs[index])``) in finishing order on ``workers`` spawned single-threaded processes; any
    exception (an interrupt included) cancels what is queued and sends the started workers SIGTERM."""
    before = set(active_children())
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn"), initializer=ignore_interrupt)
    try:
        with single_threaded_children():  # the workers start on submission, with these in their environment
            futures = {pool.submit(function, *job): index for index, job in enumerate(jobs)}
        for future in as_completed(futures):
            yield futures[future], future.result()
    except BaseException:
        started = set(active_children()) - before
        pool.shutdown(wait=False, cancel_futures=True)
        for child in started:
            child.terminate()
        for child in started:
            child.join(timeout=join_seconds)
        raise
    pool.shutdown()
