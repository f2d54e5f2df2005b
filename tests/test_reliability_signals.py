"""SIGTERM to ``hjgames data``: the workers stop with it, the finished shards stay and the rerun resumes them."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from training.groundtruth.dataset import Dataset

ROOT = Path(__file__).resolve().parents[1]


def group_alive(group: int) -> bool:
    try:
        os.killpg(group, 0)
        return True
    except ProcessLookupError:
        return False


@pytest.mark.slow  # spawns two workers that import torch and solve BVPs: tens of seconds
def test_sigterm_stops_the_workers_and_keeps_the_finished_shards(tmp_path):
    out = tmp_path / "d"
    argv = [sys.executable, "-m", "training", "data", "--n", "40", "--shard-size", "1", "--workers", "2",
            "--time-step", "0.5", "--out", str(out), "--quiet"]
    process = subprocess.Popen(argv, cwd=ROOT, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        deadline = time.monotonic() + 240
        while not list(out.glob("shard_*.npz")) and time.monotonic() < deadline:
            time.sleep(0.2)
        assert list(out.glob("shard_*.npz")), "no shard finished in time"
        process.send_signal(signal.SIGTERM)  # the parent only, as `kill PID` does
        assert process.wait(timeout=30) == 128 + signal.SIGTERM
        assert "interrupted by SIGTERM; the finished shards are kept" in process.stderr.read()
        deadline = time.monotonic() + 10
        while group_alive(process.pid) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not group_alive(process.pid), "a worker outlived its parent"
    finally:
        if group_alive(process.pid):
            os.killpg(process.pid, signal.SIGKILL)
    finished = Dataset.load(out, allow_partial=True)
    assert 1 <= len(finished.index) < 40
