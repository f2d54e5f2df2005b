"""The fastest of several equivalent backends on this machine, timed once and cached.

A choice is keyed by :func:`machine_key` (CPU model and flags, machine, Python, numpy and torch versions) plus
what the caller adds (the compiled library, the network's layout), and kept in ``backends.json`` under the kernel
cache directory, so a later process on the same machine and installation reuses it. ``HJGAMES_BACKEND`` names a
backend to use without timing (where it is one of the candidates).
"""

from __future__ import annotations

import hashlib
import json
import os
import platform
import statistics
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from . import cache_directory, cpu_signature

OVERRIDE = "HJGAMES_BACKEND"
CACHE_NAME = "backends.json"

_lock = threading.Lock()


def machine_key(*parts: object) -> str:
    """A hash of the CPU (model, flags), the platform, the Python, numpy and torch versions, the instruction set
    torch dispatches to (``ATEN_CPU_CAPABILITY`` may lower it) and ``parts``."""
    text = "\0".join([cpu_signature(), platform.machine(), sys.version, np.__version__, torch.__version__,
                      torch.backends.cpu.get_cpu_capability(), *map(str, parts)])
    return hashlib.sha256(text.encode()).hexdigest()[:24]


def fastest(candidates: dict[str, Callable[[], object]], repeats: int = 5, margin: float = 0.0) -> str:
    """The candidate with the least median wall time over ``repeats`` interleaved rounds (one warm-up each); a
    later candidate displaces an earlier one only where its median is below (1 - ``margin``) times the earlier's
    (the first is the default that a near tie keeps)."""
    times: dict[str, list[float]] = {name: [] for name in candidates}
    for function in candidates.values():
        function()
    for _ in range(repeats):  # interleaved: a load burst on a shared CPU slows every candidate alike
        for name, function in candidates.items():
            start = time.perf_counter()
            function()
            times[name].append(time.perf_counter() - start)
    medians = {name: statistics.median(measured) for name, measured in times.items()}
    best = next(iter(medians))
    for name, median in medians.items():
        if median < (1.0 - margin) * medians[best]:
            best = name
    return best


def _cache_file() -> Path:
    return cache_directory() / CACHE_NAME


def _read() -> dict:
    try:
        return json.loads(_cache_file().read_text())
    except (OSError, ValueError):
        return {}


def _write(choices: dict) -> None:
    """Atomic replace (concurrent processes leave one complete file); an unwritable cache is skipped."""
    try:
        directory = _cache_file().parent
        directory.mkdir(parents=True, exist_ok=True)
        handle, temporary = tempfile.mkstemp(prefix=".backends-", suffix=".json", dir=directory)
        with os.fdopen(handle, "w") as file:
            json.dump(choices, file, indent=1, sort_keys=True)
        os.replace(temporary, _cache_file())
    except OSError:
        pass


def choose(key: str, candidates: dict[str, Callable[[], object]], repeats: int = 5, margin: float = 0.0) -> str:
    """The name of the fastest candidate under ``key``: ``$HJGAMES_BACKEND`` where it names one, else the cached
    choice, else :func:`fastest` (then cached)."""
    override = os.environ.get(OVERRIDE)
    if override in candidates:
        return override
    with _lock:
        cached = _read().get(key)
        if cached in candidates:
            return cached
        choice = fastest(candidates, repeats, margin)
        _write({**_read(), key: choice})
        return choice
