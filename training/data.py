"""BVP ground-truth datasets: sharded, atomic, resumable, parallel over processes (or Ray).

File format (one directory per dataset):

- ``manifest.json``: ``metadata`` = {game: game_parameters(game), settings: BVPSettings fields, seed, domain,
  method, count, shard_size, time_step, versions: {hjgames, numpy, scipy, torch, python}}; written first.
- ``states.npy``: the N initial states ``(N, n)`` float64, in dataset order.
- ``shard_00000.npz`` ...: shard k holds states ``k*shard_size ...`` with arrays ``index (S,)``, ``x0 (S, n)``,
  ``t (K,)``, ``x (S, K, n)``, ``value (S, K, 2)``, ``costate (S, K, 2, n)``, ``control (S, K, 2, m)``,
  ``collision (S,)`` bool (1 ms grid), ``converged (S,)`` bool, ``reason (S,)`` str (empty when converged),
  ``guesses_tried (S,)``, ``seconds (S,)``. A failed state keeps its row, NaN-filled, ``converged`` False.

Shards are written to a temporary name and moved into place with ``os.replace``, so a shard file is either
complete or absent; rerunning the same command skips existing shards and computes only the missing ones.
:func:`load` concatenates the shards into arrays shaped as in COMMON.md (``t`` repeated to ``(N, K)``).
"""

from __future__ import annotations

import dataclasses
import json
import os
import platform
from concurrent.futures import ProcessPoolExecutor, as_completed
from multiprocessing import get_context
from pathlib import Path

import numpy as np

from hjgames_env.games import (canonical_parameters, control_dim, game_from_parameters, game_parameters, sample_states,
                               state_dim)
from training.bvp import BVPSettings, resolved, solve_equilibrium
from training.worker_environment import SINGLE_THREAD, single_threaded_children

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
        "guesses_tried": np.zeros(count, int), "seconds": np.zeros(count),
    }
    for row, x0 in enumerate(out["x0"]):
        try:
            equilibrium = solve_equilibrium(game, x0, settings)
        except Exception as error:  # noqa: BLE001 - stored, never dropped
            out["reason"][row] = f"error: {type(error).__name__}: {error}"[:400]
            continue
        out["guesses_tried"][row], out["seconds"][row] = equilibrium.guesses_tried, equilibrium.seconds
        if not equilibrium.converged:
            out["reason"][row] = equilibrium.reason[:400]
            continue
        trajectory = equilibrium.trajectory(settings.time_step)
        for key in ("x", "value", "costate", "control"):
            out[key][row] = trajectory[key]
        out["collision"][row] = equilibrium.min_margin(settings.collision_step) < 0
        out["converged"][row] = True
    return out


def _shard_path(directory: Path, shard: int) -> Path:
    return directory / f"shard_{shard:05d}.npz"


def _write_atomic(path: Path, arrays: dict[str, np.ndarray]) -> None:
    temporary = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(temporary, "wb") as handle:
        np.savez(handle, **arrays)
    os.replace(temporary, path)


def _run_shard(game_description: dict, settings_fields: dict, states: np.ndarray, start: int, path: str) -> int:
    """Worker entry point (top level, spawn-safe): solve one shard and write it atomically."""
    import torch

    torch.set_num_threads(1)
    settings = BVPSettings(**{k: tuple(v) if isinstance(v, list) else v for k, v in settings_fields.items()})
    arrays = solve_states(game_from_parameters(game_description), states, settings)
    arrays["index"] = np.arange(start, start + len(states))
    _write_atomic(Path(path), arrays)
    return len(states)


def generate(game, states: np.ndarray, directory: str | os.PathLike, settings: BVPSettings | None = None,
             shard_size: int = 25, workers: int | None = None, backend: str = "process", metadata: dict | None = None,
             progress: bool = True) -> Path:
    """Solve ``states (N, n)`` into ``directory`` (resuming: existing shards are kept); returns the directory."""
    settings = resolved(game, settings or BVPSettings())  # per-game defaults recorded as the values used
    states = np.asarray(states, dtype=np.float64)
    if states.ndim != 2 or states.shape[1] != state_dim(game):
        raise ValueError(f"states must have shape (N, {state_dim(game)}), got {states.shape}")
    if shard_size < 1:
        raise ValueError("shard_size must be >= 1")
    if backend not in ("process", "ray"):
        raise ValueError(f"backend must be 'process' or 'ray', got {backend!r}")
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    manifest = {"game": game_parameters(game), "settings": dataclasses.asdict(settings), "count": len(states),
                "shard_size": shard_size, "time_step": settings.time_step, **(metadata or {})}
    _check_or_write_manifest(directory, manifest, states)
    shards = [(k, k * shard_size) for k in range(-(-len(states) // shard_size))]
    todo = [(k, start) for k, start in shards if not _shard_path(directory, k).exists()]
    jobs = [(manifest["game"], manifest["settings"], states[start : start + shard_size], start,
             str(_shard_path(directory, k))) for k, start in todo]
    from tqdm import tqdm

    bar = tqdm(total=len(states), initial=len(states) - sum(len(job[2]) for job in jobs), disable=not progress,
               desc=f"bvp {game.name}", unit="state")
    workers = workers or os.cpu_count() or 1
    if backend == "ray":
        _run_ray(jobs, bar)
    elif workers == 1:
        for job in jobs:
            bar.update(_run_shard(*job))
    else:
        context = get_context("spawn")
        with single_threaded_children(), ProcessPoolExecutor(max_workers=workers, mp_context=context) as pool:
            for future in as_completed([pool.submit(_run_shard, *job) for job in jobs]):
                bar.update(future.result())
    bar.close()
    return directory


def _run_ray(jobs: list, bar) -> None:
    try:
        import ray
    except ImportError:
        raise RuntimeError("--backend ray needs Ray: pip install 'hjgames[ray]' (or pip install ray)") from None
    if not ray.is_initialized():
        ray.init()
    remote = ray.remote(num_cpus=1, runtime_env={"env_vars": SINGLE_THREAD})(_run_shard)
    pending = [remote.remote(*job) for job in jobs]
    while pending:
        done, pending = ray.wait(pending)
        bar.update(sum(ray.get(done)))


def _check_or_write_manifest(directory: Path, manifest: dict, states: np.ndarray) -> None:
    path = directory / "manifest.json"
    if path.exists():
        old = json.loads(path.read_text())["metadata"]
        same = {k: old.get(k) for k in ("game", "settings", "count", "shard_size")}
        same["game"] = canonical_parameters(same["game"]) if same["game"] else None
        if same != json.loads(json.dumps({k: manifest[k] for k in same})):
            raise ValueError(f"{directory} holds a different dataset (game/settings/count/shard size); "
                             "use a new --out directory")
        if not np.array_equal(np.load(directory / "states.npy"), states):
            raise ValueError(f"{directory} was generated from different initial states; use a new --out directory")
        return
    np.save(directory / "states.npy", states)
    manifest = {**manifest, "versions": versions()}
    temporary = path.with_name(".manifest.json.tmp")
    temporary.write_text(json.dumps({"metadata": manifest}, indent=1))
    os.replace(temporary, path)


def initial_states(game, count: int, domain: str = "gt", seed: int = 0, method: str = "uniform") -> np.ndarray:
    """Seeded initial states ``(count, n)`` from ``game.domains[domain]`` (uniform or Latin hypercube)."""
    return sample_states(game, domain, count, np.random.default_rng(seed), method)


def load(path: str | os.PathLike, allow_partial: bool = False) -> dict:
    """Concatenate a dataset's shards: arrays t (N,K), x (N,K,n), value (N,K,2), costate (N,K,2,n),
    control (N,K,2,m), collision (N,), converged (N,), x0 (N,n), plus reason, guesses_tried, seconds, index
    and ``metadata``; missing shards raise unless ``allow_partial``."""
    directory = Path(path)
    metadata = json.loads((directory / "manifest.json").read_text())["metadata"]
    shards = -(-metadata["count"] // metadata["shard_size"])
    parts = []
    for shard in range(shards):
        file = _shard_path(directory, shard)
        if not file.exists():
            if allow_partial:
                continue
            raise FileNotFoundError(f"{file} missing: the run is incomplete (rerun the same command to resume)")
        with np.load(file) as data:
            parts.append({key: data[key] for key in data.files})
    if not parts:
        raise FileNotFoundError(f"no shards in {directory}")
    keys = [key for key in parts[0] if key != "t"]
    dataset = {key: np.concatenate([part[key] for part in parts]) for key in keys}
    dataset["t"] = np.repeat(parts[0]["t"][None], len(dataset["x0"]), axis=0)
    dataset["metadata"] = metadata
    return dataset


def concatenate(datasets: list[dict]) -> dict:
    """One dataset from several :func:`load` results of the same game and time grid (trajectories in order).

    ``index`` is offset by the earlier parts' counts (so a partial last part keeps its gaps); ``metadata`` is the
    first's, with the total count and every part's metadata under ``parts``. Raises if the games or time grids
    differ. A single dataset is returned as it is.
    """
    if not datasets:
        raise ValueError("no datasets to concatenate")
    if len(datasets) == 1:
        return datasets[0]
    first = datasets[0]
    for other in datasets[1:]:
        games = [dataset["metadata"].get("game") for dataset in (first, other)]
        if None not in games and canonical_parameters(games[0]) != canonical_parameters(games[1]):
            raise ValueError(f"cannot concatenate datasets of different games: {first['metadata'].get('game')} "
                             f"and {other['metadata'].get('game')}")
        if other["t"].shape[1:] != first["t"].shape[1:] or not np.allclose(other["t"][0], first["t"][0]):
            raise ValueError("cannot concatenate datasets on different time grids (time_step or horizon differ)")
    keys = [key for key in first if key not in ("metadata", "index")]
    combined = {key: np.concatenate([dataset[key] for dataset in datasets]) for key in keys}
    offsets = np.cumsum([0] + [dataset["metadata"]["count"] for dataset in datasets[:-1]])
    combined["index"] = np.concatenate([dataset["index"] + offset for dataset, offset in zip(datasets, offsets)])
    combined["metadata"] = {**first["metadata"], "count": int(offsets[-1] + datasets[-1]["metadata"]["count"]),
                            "parts": [dataset["metadata"] for dataset in datasets]}
    return combined
