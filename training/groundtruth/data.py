"""BVP ground-truth datasets: sharded, atomic, resumable, parallel over processes (or Ray).

File format (one directory per dataset):

- ``manifest.json``: ``metadata`` = {game: game_parameters(game), settings: BVPSettings fields, seed, domain,
  method, count, shard_size, time_step, states_sha256, shard_states_sha256: [one per shard], versions: {hjgames,
  numpy, scipy, torch, python}}; written after ``states.npy``, before any shard.
- ``states.npy``: the N initial states ``(N, n)`` float64, in dataset order.
- ``shard_00000.npz`` ...: shard k holds states ``k*shard_size ...`` with arrays ``index (S,)``, ``x0 (S, n)``,
  ``states_sha256`` (the hash of its ``x0``, :func:`states_hash`), ``t (K,)``, ``x (S, K, n)``, ``value (S, K, 2)``,
  ``costate (S, K, 2, n)``, ``control (S, K, 2, m)``, ``collision (S,)`` bool (1 ms grid), ``converged (S,)`` bool,
  ``reason (S,)`` str (empty when converged), ``guesses_tried (S,)``, ``seconds (S,)`` (wall) and ``cpu_seconds
  (S,)`` (the solving process's CPU time; absent in older datasets). A failed state keeps its row, NaN-filled,
  ``converged`` False.
- ``.lock``: the writer lock (training.runtime.atomic): one ``generate`` per folder at a time; a second one is refused.

Every file is written to a temporary name, flushed and moved into place with ``os.replace``, so it is either
complete or absent. Rerunning the same command verifies the existing shards (readable, the expected indices, the
hash of the expected states), moves a bad one into ``set_aside/`` with a warning and computes it again with the
missing ones. :func:`read_shards` verifies every shard the same way, refuses a bad one by name, and concatenates
them into the arrays of a :class:`training.groundtruth.dataset.Dataset` (``t`` repeated to ``(N, K)``).
Manifests without hashes (older datasets) are checked against ``states.npy``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import platform
import time
import warnings
import zipfile
import zlib
from pathlib import Path

import numpy as np

from hjgames_env.games import (canonical_parameters, control_dim, game_from_parameters, game_parameters, sample_states,
                               state_dim)
from training.runtime.atomic import exclusive_folder, write_json, write_npy, write_npz
from training.groundtruth.bvp import BVPSettings, resolved, solve_equilibrium
from training.runtime.interrupts import Interrupted, signals_raise
from training.runtime.process_pool import completed

ARRAYS = ("t", "x", "value", "costate", "control", "collision", "converged", "x0")


def versions() -> dict[str, str]:
    """Package versions recorded in every manifest."""
    import scipy
    import torch

    try:
        from importlib.metadata import version

        package = version("hjgames")
    except Exception:  # noqa: BLE001 - not installed as a distribution
        package = "unknown"
    return {"hjgames": package, "numpy": np.__version__, "scipy": scipy.__version__, "torch": torch.__version__,
            "python": platform.python_version()}


def solve_states(game, states: np.ndarray, settings: BVPSettings) -> dict[str, np.ndarray]:
    """Solve every state ``(S, n)``; one shard's arrays (failures NaN-filled with their reason)."""
    count, n, m = len(states), state_dim(game), control_dim(game)
    steps = int(round(game.horizon / settings.time_step)) + 1
    out = {
        "x0": np.asarray(states, dtype=np.float64), "t": np.linspace(0.0, game.horizon, steps),
        "x": np.full((count, steps, n), np.nan), "value": np.full((count, steps, 2), np.nan),
        "costate": np.full((count, steps, 2, n), np.nan), "control": np.full((count, steps, 2, m), np.nan),
        "collision": np.zeros(count, bool), "converged": np.zeros(count, bool), "reason": np.zeros(count, "U400"),
        "guesses_tried": np.zeros(count, int), "seconds": np.zeros(count), "cpu_seconds": np.zeros(count),
    }
    if settings.branches:
        out.update(branch_arrays(game, count, steps))
    guesses = checkpoint_guesses(game, settings.guess_checkpoint, out["x0"]) if settings.guess_checkpoint else None
    for row, x0 in enumerate(out["x0"]):
        started = time.process_time()
        try:
            equilibrium = solve_equilibrium(game, x0, settings, guesses=[guesses[row]] if guesses else ())
        except Exception as error:  # noqa: BLE001 - stored, never dropped
            out["reason"][row] = f"error: {type(error).__name__}: {error}"[:400]
            continue
        finally:
            out["cpu_seconds"][row] = time.process_time() - started
        out["guesses_tried"][row], out["seconds"][row] = equilibrium.guesses_tried, equilibrium.seconds
        if not equilibrium.converged:
            out["reason"][row] = equilibrium.reason[:400]
            continue
        trajectory = equilibrium.trajectory(settings.time_step)
        for key in ("x", "value", "costate", "control"):
            out[key][row] = trajectory[key]
        out["collision"][row] = equilibrium.min_margin(settings.collision_step) < 0
        out["converged"][row] = True
        if settings.branches:
            out["interaction_class"][row] = equilibrium.interaction_class
            for label, branch in equilibrium.branches.items():
                path = branch.trajectory(settings.time_step)
                out["branch_x"][row, label], out["branch_value"][row, label] = path["x"], path["value"]
                out["branch_costate"][row, label] = path["costate"]
                out["branch_collision"][row, label] = branch.min_margin(settings.collision_step) < 0
                out["branch_converged"][row, label] = True
    return out


def checkpoint_guesses(game, checkpoint: str, states: np.ndarray) -> list:
    """:func:`~training.groundtruth.bvp.policy_guesses` of the value policy saved at ``checkpoint`` (its game must
    be ``game``) from ``states (S, n)``."""
    from controllers import ValuePolicy
    from training.groundtruth.bvp import policy_guesses

    policy = ValuePolicy.load(checkpoint)
    if canonical_parameters(game_parameters(policy.game)) != canonical_parameters(game_parameters(game)):
        raise ValueError(f"the guess checkpoint {checkpoint} plays {policy.game.name} with other parameters than the "
                         f"data's {game.name}: give a checkpoint of the same game and types")
    if hasattr(policy, "reset"):  # a branch model's remembered classes are forgotten between the rollouts
        policy.reset()
    return policy_guesses(game, policy.controls, states)


def branch_arrays(game, count: int, steps: int) -> dict[str, np.ndarray]:
    """Empty per-class arrays of a shard with branches (C = len(game.interaction_classes)): ``branch_x (S, C, K,
    n)``, ``branch_value (S, C, K, 2)``, ``branch_costate (S, C, K, 2, n)`` (NaN where the class has no
    equilibrium), ``branch_converged``, ``branch_collision (S, C)`` bool, ``interaction_class (S,)`` of the kept
    equilibrium (-1 where none converged)."""
    classes, n = len(game.interaction_classes), state_dim(game)
    return {"branch_x": np.full((count, classes, steps, n), np.nan),
            "branch_value": np.full((count, classes, steps, 2), np.nan),
            "branch_costate": np.full((count, classes, steps, 2, n), np.nan),
            "branch_converged": np.zeros((count, classes), bool), "branch_collision": np.zeros((count, classes), bool),
            "interaction_class": np.full(count, -1)}


class DatasetError(ValueError):
    """A dataset folder that cannot be used as it stands; the message names the file and the way out."""


def states_hash(states: np.ndarray) -> str:
    """SHA-256 of states ``(S, n)`` as float64 (shape included): what a shard or manifest records it holds."""
    states = np.ascontiguousarray(states, dtype=np.float64)
    return hashlib.sha256(repr(states.shape).encode() + states.tobytes()).hexdigest()


def _shard_path(directory: Path, shard: int) -> Path:
    return directory / f"shard_{shard:05d}.npz"


def _shard_ranges(count: int, shard_size: int) -> list[tuple[int, int, int]]:
    """(shard, start, stop) of every shard of ``count`` states."""
    return [(k, start, min(start + shard_size, count)) for k, start in enumerate(range(0, count, shard_size))]


def _run_shard(game_description: dict, settings_fields: dict, states: np.ndarray, start: int, path: str) -> int:
    """Worker entry point (top level, spawn-safe): solve one shard and write it atomically."""
    import torch

    torch.set_num_threads(1)
    settings = BVPSettings(**{k: tuple(v) if isinstance(v, list) else v for k, v in settings_fields.items()})
    arrays = solve_states(game_from_parameters(game_description), states, settings)
    arrays["index"] = np.arange(start, start + len(states))
    arrays["states_sha256"] = np.array(states_hash(arrays["x0"]))
    write_npz(path, arrays)
    return len(states)


def generate(game, states: np.ndarray, directory: str | os.PathLike, settings: BVPSettings | None = None,
             shard_size: int = 25, workers: int | None = None, backend: str = "process", metadata: dict | None = None,
             progress: bool = True, address: str | None = None) -> Path:
    """Solve ``states (N, n)`` into ``directory`` (resuming: verified shards are kept); returns the directory.

    One writer per directory: :class:`training.runtime.atomic.FolderBusy` if another process is generating into it. On
    SIGINT/SIGTERM the workers are stopped, finished shards kept, and :class:`training.runtime.interrupts.Interrupted`
    raised. ``backend="ray"`` runs one task per shard on the Ray cluster at ``address`` (None: a local one of
    ``workers`` CPUs).
    """
    settings = resolved(game, settings or BVPSettings())  # per-game defaults recorded as the values used
    states = np.asarray(states, dtype=np.float64)
    if states.ndim != 2 or states.shape[1] != state_dim(game) or len(states) == 0:
        raise ValueError(f"states must have shape (N, {state_dim(game)}) with N >= 1, got {states.shape}")
    if shard_size < 1:
        raise ValueError(f"shard_size must be >= 1, got {shard_size}")
    if workers is not None and workers < 1:
        raise ValueError(f"workers must be >= 1 (or None for every core), got {workers}")
    if backend not in ("process", "ray"):
        raise ValueError(f"backend must be 'process' or 'ray', got {backend!r}")
    directory = Path(directory)
    ranges = _shard_ranges(len(states), shard_size)
    manifest = {"game": game_parameters(game), "settings": dataclasses.asdict(settings), "count": len(states),
                "shard_size": shard_size, "time_step": settings.time_step, **(metadata or {}),
                "states_sha256": states_hash(states),
                "shard_states_sha256": [states_hash(states[start:stop]) for _, start, stop in ranges]}
    with exclusive_folder(directory, "generated"):
        _check_or_write_manifest(directory, manifest, states, type(settings).stored_defaults())
        todo = [(k, start, stop) for k, start, stop in ranges
                if not _keep_shard(directory, k, start, stop, manifest["shard_states_sha256"][k])]
        jobs = [(manifest["game"], manifest["settings"], states[start:stop], start, str(_shard_path(directory, k)))
                for k, start, stop in todo]
        from tqdm import tqdm

        bar = tqdm(total=len(states), initial=len(states) - sum(len(job[2]) for job in jobs), disable=not progress,
                   desc=f"bvp {game.name}", unit="state")
        try:
            with signals_raise():
                if backend == "ray":
                    _run_ray(jobs, bar, workers, address)
                elif (workers or os.cpu_count() or 1) == 1:
                    for job in jobs:
                        bar.update(_run_shard(*job))
                else:
                    _run_pool(jobs, workers or os.cpu_count() or 1, bar)
        except Interrupted as interrupt:
            raise Interrupted(interrupt.signal_number, f"the finished shards are kept in {directory}; rerun the "
                                                       "same command to resume") from None
        finally:
            bar.close()
    return directory


def _run_pool(jobs: list, workers: int, bar) -> None:
    """Run the jobs on spawned processes; on any exception (an interrupt included) stop the workers at once."""
    for _, count in completed(_run_shard, jobs, workers, join_seconds=10.0):
        bar.update(count)


def _run_ray(jobs: list, bar, workers: int | None, address: str | None) -> None:
    """Run the jobs as Ray tasks (one CPU and one BLAS thread each) at ``address`` or on a local cluster.

    Every finished shard is kept; shards whose task failed are named in one error after the others finish.
    """
    from training.runtime.ray_cluster import RayJobError, connected, single_threaded_runtime

    with connected(address, workers) as ray:
        remote = ray.remote(num_cpus=1, runtime_env=single_threaded_runtime())(_run_shard)
        pending = {remote.remote(*job): job[4] for job in jobs}
        failed = []
        try:
            while pending:
                done, _ = ray.wait(list(pending), num_returns=1)
                for reference in done:
                    path = pending.pop(reference)
                    try:
                        bar.update(ray.get(reference))
                    except ray.exceptions.RayError as error:
                        failed.append(f"{Path(path).name} ({type(error).__name__}: {str(error).splitlines()[0]})")
        except BaseException:
            for reference in pending:
                ray.cancel(reference, force=True)
            raise
    if failed:
        raise RayJobError(f"{len(failed)} shard task(s) failed on Ray: {', '.join(failed)}; the other shards are "
                           "kept, rerun the same command to compute these again")


def read_manifest(directory: str | os.PathLike) -> dict:
    """The ``metadata`` of ``directory/manifest.json``; :class:`DatasetError` naming the file if absent or corrupt."""
    path = Path(directory) / "manifest.json"
    if not path.is_file():
        raise DatasetError(f"{path} not found: {directory} is not a dataset made by `hjgames data` (or its run has "
                           "not started writing)")
    try:
        return json.loads(path.read_text())["metadata"]
    except (json.JSONDecodeError, UnicodeDecodeError, KeyError, TypeError) as error:
        raise DatasetError(f"{path} is truncated or corrupt ({type(error).__name__}: {error}); delete {directory} "
                           "and rerun the `hjgames data` command that made it") from None


def _read_states(directory: Path) -> np.ndarray:
    path = directory / "states.npy"
    try:
        return np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError) as error:
        raise DatasetError(f"{path} is missing or corrupt ({type(error).__name__}: {error}); delete {directory} "
                           "and rerun the `hjgames data` command that made it") from None


def _check_or_write_manifest(directory: Path, manifest: dict, states: np.ndarray, defaults: dict) -> None:
    """Write the folder's manifest, or check that the one there describes the same dataset. A settings field that
    the stored manifest lacks (added to the solver later) counts as its default, ``defaults``."""
    path = directory / "manifest.json"
    if path.exists():
        old = read_manifest(directory)
        same = {k: old.get(k) for k in ("game", "settings", "count", "shard_size")}
        same["game"] = canonical_parameters(same["game"]) if same["game"] else None
        if isinstance(same["settings"], dict):
            same["settings"] = {**json.loads(json.dumps(defaults)), **same["settings"]}
        asked = json.loads(json.dumps({k: manifest[k] for k in same}))
        if same != asked:
            raise DatasetError(f"{directory} holds a different dataset ({_differences(same, asked)}); use a new "
                               "--out directory")
        recorded = old.get("states_sha256")
        if (recorded is not None and recorded != manifest["states_sha256"]) or not np.array_equal(
                _read_states(directory), states):
            raise DatasetError(f"{directory} was generated from different initial states; use a new --out directory")
        return
    write_npy(directory / "states.npy", states)  # before the manifest: a manifest always has its states
    write_json(path, {"metadata": {**manifest, "versions": versions()}})


def _differences(stored: dict, asked: dict) -> str:
    """The manifest fields (settings and game parameters by name) whose stored value is not the asked one."""
    parts = []
    for key in asked:
        if isinstance(stored[key], dict) and isinstance(asked[key], dict):
            names = sorted(set(stored[key]) | set(asked[key]))
            parts += [f"{key}.{name}: stored {stored[key].get(name)!r}, asked {asked[key].get(name)!r}"
                      for name in names if stored[key].get(name) != asked[key].get(name)]
        elif stored[key] != asked[key]:
            parts.append(f"{key}: stored {stored[key]!r}, asked {asked[key]!r}")
    return "; ".join(parts)


def _read_shard(file: Path) -> dict[str, np.ndarray]:
    """Every array of a shard, read in full (zip CRCs checked); :class:`DatasetError` if unreadable."""
    try:
        with np.load(file, allow_pickle=False) as data:
            return {key: data[key] for key in data.files}
    except ValueError:  # numpy's "pickled data" message: the file is not an archive of arrays
        raise DatasetError(f"{file} is truncated or corrupt (not an .npz archive of arrays)") from None
    except (OSError, EOFError, zipfile.BadZipFile, zlib.error) as error:
        raise DatasetError(f"{file} is truncated or corrupt ({type(error).__name__}: {error})") from None


def _shard_problem(arrays: dict, start: int, stop: int, expected_hash: str | None) -> str | None:
    """Why a shard's arrays are not the states ``start:stop`` of the dataset (None when they are)."""
    missing = sorted((set(ARRAYS) | {"index"}) - set(arrays))
    if missing:
        return f"lacks the arrays {missing}"
    if not np.array_equal(arrays["index"], np.arange(start, stop)):
        return f"holds the states {_describe(arrays['index'])}, not {start}..{stop - 1}"
    held = states_hash(arrays["x0"])
    recorded = str(arrays["states_sha256"]) if "states_sha256" in arrays else None
    if recorded is not None and recorded != held:
        return "holds states whose hash differs from the one it records"
    if expected_hash is not None and held != expected_hash:
        return f"holds other initial states than the manifest's {start}..{stop - 1} (a shard of another dataset)"
    return None


def _describe(index: np.ndarray) -> str:
    return f"{index[0]}..{index[-1]}" if index.size else "none"


def _verified_shard(directory: Path, shard: int, start: int, stop: int, expected_hash: str | None) -> dict:
    """A shard's arrays after verification; :class:`DatasetError` naming the file otherwise."""
    file = _shard_path(directory, shard)
    arrays = _read_shard(file)
    problem = _shard_problem(arrays, start, stop, expected_hash)
    if problem is not None:
        raise DatasetError(f"{file} {problem}")
    return arrays


def _keep_shard(directory: Path, shard: int, start: int, stop: int, expected_hash: str) -> bool:
    """Whether an existing shard verifies; a bad one is moved into ``set_aside/`` with a warning."""
    file = _shard_path(directory, shard)
    if not file.exists():
        return False
    try:
        _verified_shard(directory, shard, start, stop, expected_hash)
        return True
    except DatasetError as error:
        aside = directory / "set_aside"
        aside.mkdir(exist_ok=True)
        target = aside / f"{file.name}.{time.strftime('%Y%m%dT%H%M%S')}.{os.getpid()}"
        os.replace(file, target)
        warnings.warn(f"{error}; moved to {target} and computed again", RuntimeWarning, stacklevel=3)
        return False


def _expected_hashes(directory: Path, metadata: dict, ranges: list) -> list[str | None]:
    """Per-shard state hashes: the manifest's, or (older manifests) those of ``states.npy``, or unknown."""
    if "shard_states_sha256" in metadata:
        return list(metadata["shard_states_sha256"])
    if not (directory / "states.npy").exists():
        return [None] * len(ranges)
    states = _read_states(directory)
    return [states_hash(states[start:stop]) for _, start, stop in ranges]


def initial_states(game, count: int, domain: str = "gt", seed: int = 0, method: str = "uniform") -> np.ndarray:
    """Seeded initial states ``(count, n)`` from ``game.domains[domain]`` (uniform or Latin hypercube)."""
    return sample_states(game, domain, count, np.random.default_rng(seed), method)


def read_shards(path: str | os.PathLike, allow_partial: bool = False) -> tuple[dict[str, np.ndarray], dict]:
    """A dataset's verified shards concatenated: (arrays by name, the manifest's metadata); ``t`` repeated to
    ``(N, K)``, every other shard array (``states_sha256`` aside) stacked along the states. A bad shard raises
    :class:`DatasetError`, missing ones too unless ``allow_partial``. :meth:`Dataset.load` wraps it."""
    directory = Path(path)
    metadata = read_manifest(directory)
    ranges = _shard_ranges(metadata["count"], metadata["shard_size"])
    expected = _expected_hashes(directory, metadata, ranges)
    parts = []
    for (shard, start, stop), expected_hash in zip(ranges, expected):
        file = _shard_path(directory, shard)
        if not file.exists():
            if allow_partial:
                continue
            raise FileNotFoundError(f"{file} missing: the run is incomplete (rerun the same command to resume)")
        try:
            parts.append(_verified_shard(directory, shard, start, stop, expected_hash))
        except DatasetError as error:
            raise DatasetError(f"{error}; rerun the `hjgames data` command that made {directory} to set it aside "
                               "and compute it again") from None
    if not parts:
        raise FileNotFoundError(f"no shards in {directory}")
    # an optional array absent from some shards (written by an older version, then resumed) is left out
    keys = [key for key in parts[0] if key not in ("t", "states_sha256") and all(key in part for part in parts)]
    arrays = {key: np.concatenate([part[key] for part in parts]) for key in keys}
    arrays["t"] = np.repeat(parts[0]["t"][None], len(arrays["x0"]), axis=0)
    return arrays, metadata
