"""Seed and variant sweeps: one training recipe over seeds (and flag variants), each run trained, evaluated into a
result row, resumable, on a local process pool or as Ray tasks.

A run owns the folder ``<out>/<label>/seed<seed>/``: ``model.pt`` (and its ``.train.pt`` state) from ``hjgames
train``, ``train.log`` (what the train command printed) and ``row.json``, the result row written last, atomically,
once training completed and the checkpoint was evaluated. A rerun keeps every run with a ``row.json``, records a
completed checkpoint without training it again, resumes a run with a saved state and starts the others afresh.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import os
import shlex
from pathlib import Path
from typing import Callable, Iterator

from training.runtime import atomic

#: train flags a sweep sets itself, per run
OWNED_FLAGS = ("--seed", "--out", "--resume", "--overwrite", "--threads", "--quiet")
BACKENDS = ("process", "ray")


@dataclasses.dataclass(frozen=True)
class SweepRun:
    """One training run of a sweep: its row label, seed, ``hjgames train`` flags (less those it owns) and folder."""

    label: str
    seed: int
    train_arguments: tuple[str, ...]
    folder: str
    threads: int = 1

    @property
    def checkpoint(self) -> Path:
        return Path(self.folder) / "model.pt"

    @property
    def row_file(self) -> Path:
        return Path(self.folder) / "row.json"

    def train_argv(self, resume: bool) -> list[str]:
        """The ``hjgames train`` arguments of this run (``--resume`` to continue a saved state)."""
        return ["train", *self.train_arguments, "--seed", str(self.seed), "--out", str(self.checkpoint), "--quiet",
                "--threads", str(self.threads), "--resume" if resume else "--overwrite"]

    def command(self) -> str:
        """The run as one shell command (recorded in its row)."""
        return shlex.join(["hjgames", *self.train_argv(resume=False)[:-1]])


def parse_seeds(text: str) -> tuple[int, ...]:
    """``"0,1,2"`` or ``"0-2"`` -> (0, 1, 2); distinct non-negative integers, in order."""
    seeds: list[int] = []
    try:
        for part in text.split(","):
            low, _, high = part.strip().partition("-")
            seeds += range(int(low), int(high or low) + 1)
    except ValueError:
        raise ValueError(f"--seeds takes integers like 0,1,2 or 0-2, got {text!r}") from None
    if not seeds or min(seeds) < 0 or len(set(seeds)) != len(seeds):
        raise ValueError(f"--seeds must name distinct non-negative integers, got {text!r}")
    return tuple(seeds)


def parse_variant(text: str) -> tuple[str, tuple[str, ...]]:
    """``NAME=FLAGS`` (e.g. ``tanh=--activation tanh``) -> (name, flags)."""
    name, separator, flags = text.partition("=")
    if not separator or not name.strip() or "/" in name:
        raise ValueError(f"--variant takes NAME=FLAGS, e.g. tanh='--activation tanh', got {text!r}")
    return name.strip(), tuple(shlex.split(flags))


def plan(label: str, seeds: tuple[int, ...], train_arguments: tuple[str, ...], out: str | os.PathLike,
         variants: tuple[tuple[str, tuple[str, ...]], ...] = (), threads: int = 1) -> list[SweepRun]:
    """Every run of the sweep, variant by variant, seed by seed; refuses train flags the sweep sets itself."""
    owned = [flag for flag in train_arguments + sum((flags for _, flags in variants), ())
             if flag.split("=")[0] in OWNED_FLAGS]
    if owned:
        raise ValueError(f"the sweep sets {', '.join(OWNED_FLAGS)} of each run itself; drop {owned} from the train "
                         "flags (--seeds, --out and --threads are the sweep's)")
    if len({name for name, _ in variants}) != len(variants):
        raise ValueError("--variant names must be distinct")
    runs = []
    for name, flags in variants or (("", ()),):
        run_label = f"{label}-{name}" if name else label
        runs += [SweepRun(run_label, seed, train_arguments + flags, str(Path(out) / run_label / f"seed{seed}"),
                          threads) for seed in seeds]
    return runs


def _completed(checkpoint: Path) -> bool:
    """Whether ``checkpoint`` holds a run trained to its last iteration."""
    import torch

    if not checkpoint.is_file():
        return False
    try:
        payload = torch.load(checkpoint, map_location="cpu", weights_only=True)
    except Exception:  # noqa: BLE001 - unreadable: train it again
        return False
    return bool(isinstance(payload, dict) and (payload.get("metadata") or {}).get("completed"))


def train(run: SweepRun) -> str:
    """Train ``run`` unless its checkpoint is complete; returns "kept", "resumed", "trained" or "stopped early"."""
    from training.cli import main
    from training.learning.trainer import state_path

    if _completed(run.checkpoint):
        return "kept"
    resume = state_path(run.checkpoint).exists()
    with open(Path(run.folder) / "train.log", "a") as log, contextlib.redirect_stdout(log):
        main(run.train_argv(resume))
    if not _completed(run.checkpoint):
        return "stopped early"
    return "resumed" if resume else "trained"


def record_parser() -> argparse.ArgumentParser:
    """``hjgames record``'s parser, which reads a sweep's evaluation flags into a row."""
    from training.experiments import record

    parser = argparse.ArgumentParser(prog="hjgames record")
    record.add_arguments(parser)
    return parser


def evaluate(run: SweepRun, record_arguments: tuple[str, ...]) -> dict:
    """The result row of a trained run, as ``hjgames record`` makes it from ``record_arguments`` (--test ...)."""
    from training.experiments import record

    args = record_parser().parse_args(["--results", str(Path(run.folder).parent), "--label", run.label,
                                       "--checkpoint", str(run.checkpoint), "--command", run.command(),
                                       *record_arguments])
    return record.evaluate_row(args, str(run.checkpoint))


def execute(run: SweepRun, record_arguments: tuple[str, ...]) -> dict:
    """Worker entry point (top level, spawn-safe): train and evaluate one run; {"status", "row"} (row None if
    training stopped early or failed; a failure's status is "failed: <its one-line error>")."""
    import torch

    from training.cli import one_line

    torch.set_num_threads(run.threads)
    folder = Path(run.folder)
    try:
        with atomic.exclusive_folder(folder, "trained by a sweep"):
            if run.row_file.is_file():
                return {"status": "kept", "row": json.loads(run.row_file.read_text())}
            status = train(run)
            if status == "stopped early":
                return {"status": status, "row": None}
            row = evaluate(run, record_arguments)
            atomic.write_json(run.row_file, row)
            return {"status": status, "row": row}
    except Exception as error:  # noqa: BLE001 - reported with the run, the other runs go on
        return {"status": f"failed: {type(error).__name__}: {one_line(error)}", "row": None}


def check_train_arguments(runs: list[SweepRun]) -> None:
    """Parse every run's ``hjgames train`` arguments before any starts (argparse exits naming a bad flag)."""
    from training.cli import build_parser

    parser = build_parser()
    for run in runs:
        parser.parse_args(run.train_argv(resume=False))


def run_locally(runs: list[SweepRun], record_arguments: tuple[str, ...], workers: int) -> Iterator[tuple[int, dict]]:
    """(index, result) of each run as it finishes, on ``workers`` spawned processes; any exception (an interrupt
    included) sends the workers SIGTERM, on which each saves its training state."""
    from training.runtime.process_pool import completed

    yield from completed(execute, [(run, record_arguments) for run in runs], workers)


def run_on_ray(runs: list[SweepRun], record_arguments: tuple[str, ...], workers: int | None,
               address: str | None) -> Iterator[tuple[int, dict]]:
    """(index, result) of each run as it finishes, one Ray task of ``threads`` CPUs each, at ``address`` or on a
    local cluster of ``workers`` CPUs; an exception cancels the tasks still running (their saved states remain)."""
    from training.runtime.ray_cluster import connected, single_threaded_runtime

    with connected(address, workers) as ray:
        remote = ray.remote(runtime_env=single_threaded_runtime())(execute)
        pending = {remote.options(num_cpus=run.threads).remote(run, record_arguments): index
                   for index, run in enumerate(runs)}
        try:
            while pending:
                done, _ = ray.wait(list(pending), num_returns=1)
                for reference in done:
                    yield pending.pop(reference), ray.get(reference)
        except BaseException:
            for reference in pending:
                ray.cancel(reference, force=True)
            raise


def sweep(runs: list[SweepRun], record_arguments: tuple[str, ...], backend: str = "process",
          workers: int | None = None, address: str | None = None,
          report: Callable[[SweepRun, dict], None] | None = None) -> list[dict]:
    """Execute every run (``backend`` "process" or "ray"); their results in plan order, ``report`` called as each
    finishes."""
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    if address is not None and backend != "ray":
        raise ValueError("--address joins a Ray cluster: add --backend ray")
    check_train_arguments(runs)
    if backend == "ray":
        finished = run_on_ray(runs, record_arguments, workers, address)
    else:
        cores = os.cpu_count() or 1
        workers = workers or max(1, cores // runs[0].threads)
        finished = run_locally(runs, record_arguments, min(workers, len(runs)))
    results: list[dict | None] = [None] * len(runs)
    for index, result in finished:
        results[index] = result
        if report is not None:
            report(runs[index], result)
    return results
