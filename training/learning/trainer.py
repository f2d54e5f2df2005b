"""Loop infrastructure shared by the methods: optimiser, schedule, progress bar, CSV log, atomic checkpoints, resume.

A method owns its loop and calls the trainer::

    for iteration in trainer.iterations(total):
        terms = {...}                       # scalar loss tensors
        trainer.step(terms, weights)        # weighted sum, Adam step, log, periodic checkpoint

Two files are written: ``out`` (the model checkpoint, via the method's ``export``) and ``out.train.pt`` (the full
training state: modules, optimiser, iteration, RNG, elapsed time, the run's identity) from which ``resume=True``
continues exactly. The state is saved every ``checkpoint_every`` iterations and at least ten times per run, at the
end, and on SIGINT/SIGTERM (after the step in progress; then :class:`training.runtime.interrupts.Interrupted` is raised).
Resuming refuses a run whose identity (method, seed, game, settings, data) differs, naming each difference; only
:data:`SAFE_TO_CHANGE` may change. On resume the CSV log keeps only the rows up to the restored iteration, so the
replayed iterations are not logged twice; a fresh run starts a new log.
"""

from __future__ import annotations

import csv
import dataclasses
import os
import pathlib
import time
import warnings
from typing import Callable, Iterator

import torch
from tqdm import tqdm

from training.runtime.atomic import write_bytes
from training.runtime.interrupts import DeferredSignals, Interrupted


def atomic_save(obj, path: pathlib.Path) -> None:
    """torch.save to a temporary file, then rename over ``path`` (no half-written checkpoints)."""
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = path.with_name(path.name + ".tmp")
    torch.save(obj, temporary)
    os.replace(temporary, path)


def state_path(out: pathlib.Path) -> pathlib.Path:
    """Where the resumable training state of checkpoint ``out`` lives."""
    out = pathlib.Path(out)
    return out.with_name(out.name + ".train.pt")


#: Columns of the CSV log (one row per iteration and loss term).
LOG_COLUMNS = ("iteration", "elapsed_s", "learning_rate", "term", "value")

#: Settings fields that a resumed run may change (they change what is written when, or how the exported model
#: selects, not what is learnt); the
#: train command's --minutes, --threads and --quiet may change too, and --data may point to a moved copy of the data.
SAFE_TO_CHANGE = ("checkpoint_every", "log_every", "feasibility_threshold", "colliding_margin", "clean_controls",
                  "hysteresis")

#: Least number of checkpoints of a run: the period is min(checkpoint_every, total // CHECKPOINTS_PER_RUN).
CHECKPOINTS_PER_RUN = 10


def run_identity(metadata: dict, settings) -> dict:
    """What a resumed run must share with the saved one: method, seed, game, settings (less SAFE_TO_CHANGE), data."""
    fields = {key: value for key, value in _plain(dataclasses.asdict(settings)).items() if key not in SAFE_TO_CHANGE}
    return {"method": metadata.get("method"), "seed": metadata.get("seed"), "game": _plain(metadata.get("game")),
            "settings": fields, "data": _plain(metadata.get("data_metadata"))}


def identity_differences(saved: dict, current: dict) -> list[str]:
    """Each difference between two run identities as ``name: saved -> current`` (settings field by field)."""
    differences = []
    for key in current:
        if key not in saved:
            continue
        if key == "settings":
            differences += [f"{name}: {saved[key].get(name)!r} -> {value!r}" for name, value in current[key].items()
                            if name in saved[key] and saved[key][name] != value]
        elif saved[key] != current[key]:
            differences.append(f"{key}: {saved[key]!r} -> {current[key]!r}")
    return differences


def check_fresh_output(out: str | os.PathLike, overwrite: bool) -> None:
    """Refuse to start a fresh run where a run's files are, unless ``overwrite``."""
    out = pathlib.Path(out)
    used = [path for path in (out, state_path(out), out.with_suffix(".csv")) if path.exists()]
    if used and not overwrite:
        raise FileExistsError(f"{used[0]} exists: {out} already holds a training run; pass --resume to continue it, "
                              "--overwrite to replace it, or choose another --out")


class Trainer:
    """Adam over ``modules`` with the settings' schedule, a wall-clock budget and resumable state."""

    def __init__(self, modules: dict[str, torch.nn.Module], settings, out: str | os.PathLike, *,
                 export: Callable[[pathlib.Path, dict], None], metadata: dict | None = None, seed: int = 0,
                 minutes: float | None = None, resume: bool = False, progress: bool = True) -> None:
        self.modules = modules
        self.settings = settings
        self.out = pathlib.Path(out)
        self.export = export
        self.metadata = dict(metadata or {})
        self.minutes = minutes
        self.progress = progress
        parameters = [p for module in modules.values() for p in module.parameters()]
        self.optimizer = torch.optim.Adam(parameters, lr=settings.learning_rate)
        self.generator = torch.Generator().manual_seed(seed)
        self.iteration = 0
        self.elapsed = 0.0  # training wall seconds, summed over the processes that ran it (resumes included)
        self.cpu_seconds = 0.0  # process CPU seconds, summed likewise (honest under a shared CPU)
        self.total = 0
        self.last_terms: dict[str, float] = {}
        self.stopped_early = False
        self.signals = DeferredSignals()
        if resume:
            self._load()
            self._truncate_log()
        else:  # a fresh run replaces what an earlier one left (the train command asks for --overwrite first)
            self.log_path.unlink(missing_ok=True)
            state_path(self.out).unlink(missing_ok=True)

    @property
    def log_path(self) -> pathlib.Path:
        return self.out.with_suffix(".csv")

    def _load(self) -> None:
        path = state_path(self.out)
        if not path.exists():
            raise FileNotFoundError(f"cannot resume: no training state at {path}")
        state = torch.load(path, weights_only=False)
        saved = state.get("identity") or run_identity(state.get("metadata", {}), self.settings)  # older states
        differences = identity_differences(saved, run_identity(self.metadata, self.settings))
        if differences:
            raise ValueError(f"cannot resume {self.out} with other settings than it was started with: "
                             f"{'; '.join(differences)}. Resume with the original values or start a new --out "
                             f"(safe to change on resume: --minutes, --threads, --quiet, "
                             f"{', '.join('--' + name.replace('_', '-') for name in SAFE_TO_CHANGE)})")
        for name, module in self.modules.items():
            module.load_state_dict(state["modules"][name])
        self.optimizer.load_state_dict(state["optimizer"])
        self.generator.set_state(state["generator"])
        self.iteration = state["iteration"]
        self.elapsed = state["elapsed"]
        self.cpu_seconds = state.get("cpu_seconds", 0.0)
        self.metadata = {**state.get("metadata", {}), **self.metadata}

    def _truncate_log(self) -> None:
        """Keep the log rows up to the restored iteration (later ones are replayed and logged again)."""
        path = self.log_path
        if not path.exists():
            return
        with path.open(newline="") as handle:
            rows = list(csv.reader(handle))
        kept = [row for row in rows[1:] if row and row[0].isdigit() and int(row[0]) <= self.iteration]
        text = "".join(",".join(row) + "\r\n" for row in [list(LOG_COLUMNS), *kept])
        write_bytes(path, text.encode())

    @property
    def checkpoint_period(self) -> int:
        """Iterations between saves: ``checkpoint_every``, or less so that a run saves at least ten times."""
        return max(1, min(self.settings.checkpoint_every, self.total // CHECKPOINTS_PER_RUN))

    def iterations(self, total: int) -> Iterator[int]:
        """Yield iteration numbers from the current one to ``total`` (stopping early at the time budget or a signal)."""
        if total < 1:
            raise ValueError(f"a training run needs at least one iteration, got {total}")
        self.total = total
        bar = tqdm(total=total, initial=self.iteration, disable=not self.progress, dynamic_ncols=True,
                   desc=self.metadata.get("method", "train"))
        self._started = time.perf_counter()
        cpu_started = time.process_time()
        start_elapsed, start_cpu = self.elapsed, self.cpu_seconds
        try:
            with self.signals.installed():
                yield from self._loop(total, bar, start_elapsed, start_cpu, cpu_started)
        finally:
            bar.close()
        self.save()
        if self.signals.received is not None:
            raise Interrupted(self.signals.received, f"training state saved at iteration {self.iteration} of {total} "
                                                     f"to {state_path(self.out)}; continue with --resume")
        if self.stopped_early:  # after saving, so that warnings-as-errors lose nothing
            warnings.warn(
                f"{self.metadata.get('method', 'training')}: the {self.minutes:g}-minute budget stopped training at "
                f"iteration {self.iteration} of {total}, before its schedule finished (learning-rate decay and any "
                f"curriculum: tau-window, hardening stages): {self.out} is not the configured run's result "
                f"(metadata completed=False). Continue it with --resume and a larger --minutes, or lower "
                f"--iterations to fit the budget.", RuntimeWarning, stacklevel=2)

    def _loop(self, total: int, bar, start_elapsed: float, start_cpu: float,
              cpu_started: float) -> Iterator[int]:
        """The iterations of one process: stop at ``total``, the time budget or a received signal."""
        while self.iteration < total and self.signals.received is None:
            if self.minutes is not None and self.elapsed >= 60.0 * self.minutes:
                self.stopped_early = True
                break
            yield self.iteration
            self.elapsed = start_elapsed + time.perf_counter() - self._started
            self.cpu_seconds = start_cpu + time.process_time() - cpu_started
            bar.update(1)
            if self.iteration % self.settings.log_every == 0:
                bar.set_postfix({key: f"{value:.3g}" for key, value in self.last_terms.items()})

    def step(self, terms: dict[str, torch.Tensor], weights: dict[str, float]) -> float:
        """One Adam step on sum_k w_k * term_k; logs the terms; returns the weighted total."""
        total = sum(weights.get(name, 1.0) * term for name, term in terms.items())
        learning_rate = self.settings.learning_rate_at(self.iteration, self.total)
        for group in self.optimizer.param_groups:
            group["lr"] = learning_rate
        self.optimizer.zero_grad(set_to_none=True)
        total.backward()
        self.optimizer.step()
        self.last_terms = {name: float(term.detach()) for name, term in terms.items()}
        self.last_terms["total"] = float(total.detach())
        self.iteration += 1
        if self.iteration % self.settings.log_every == 0 or self.iteration == 1:
            self._log(learning_rate)
        if self.iteration % self.checkpoint_period == 0:
            self.save()
        return self.last_terms["total"]

    def _log(self, learning_rate: float) -> None:
        """Append one row per loss term (long format: the terms change between phases)."""
        path = self.log_path
        path.parent.mkdir(parents=True, exist_ok=True)
        new = not path.exists() or path.stat().st_size == 0
        with path.open("a", newline="") as handle:
            writer = csv.writer(handle)
            if new:
                writer.writerow(LOG_COLUMNS)
            for term, value in self.last_terms.items():
                writer.writerow([self.iteration, round(self.elapsed, 3), f"{learning_rate:.3g}", term, f"{value:.6g}"])

    def checkpoint_metadata(self) -> dict:
        """Metadata stored with the model: the run's metadata plus iteration, time and settings."""
        return {**self.metadata, "iteration": self.iteration, "training_seconds": round(self.elapsed, 2),
                "training_cpu_seconds": round(self.cpu_seconds, 2),
                "settings": _plain(dataclasses.asdict(self.settings)), "completed": self.iteration >= self.total}

    def save(self) -> None:
        """Write the training state and export the model checkpoint, both atomically."""
        metadata = self.checkpoint_metadata()
        atomic_save({"modules": {name: module.state_dict() for name, module in self.modules.items()},
                     "optimizer": self.optimizer.state_dict(), "generator": self.generator.get_state(),
                     "iteration": self.iteration, "elapsed": self.elapsed,
                     "cpu_seconds": self.cpu_seconds, "metadata": self.metadata,
                     "identity": run_identity(self.metadata, self.settings)},
                    state_path(self.out))
        self.export(self.out, metadata)


def _plain(value):
    if isinstance(value, dict):
        return {key: _plain(item) for key, item in value.items()}
    if isinstance(value, (tuple, list)):
        return [_plain(item) for item in value]
    return value
