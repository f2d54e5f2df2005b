"""Checkpoints of an RL baseline run: the training log callback, periodic saves at episode starts, and resume.

Every ``checkpoint_every`` timesteps, at the first rollout that starts with fresh episodes in every slot (the games
run in lock-step, so they end together), the callback writes ``out/checkpoint_<timesteps>/`` (``model.zip``, the
replay buffer of an off-policy model, the curve rows so far) and then, atomically, ``out/checkpoint.json``, which
names that folder and the run it belongs to; older checkpoint folders are removed after. :func:`resume` reloads the
named checkpoint when it belongs to the same run (settings and opponent) and reseeds with ``seed + timesteps``, so
the remaining steps draw fresh games: a resumed run is a valid run of the same settings, not a bitwise replay.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from training.runtime import atomic

POINTER = "checkpoint.json"
CURVE_HEADER = "timesteps,wall_s,episode_cost,collided"


@dataclasses.dataclass(frozen=True)
class TrainingState:
    """What a resumed run carries over: wall and CPU seconds so far, curve rows ``(E, 4)``, the resume timestep."""

    wall_s: float = 0.0
    cpu_s: float = 0.0
    rows: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 4)))
    resumed_at: int | None = None


def write_curve(path: Path, curve: np.ndarray) -> None:
    """Write curve rows ``(E, 4)`` as ``curve.csv`` (timesteps, wall_s, episode_cost, collided), atomically."""
    lines = [CURVE_HEADER] + [",".join(f"{value:.18e}" for value in row) for row in np.reshape(curve, (-1, 4))]
    atomic.write_bytes(path, ("\n".join(lines) + "\n").encode())


def save(model: Any, out: Path, identity: dict, wall_s: float, cpu_s: float, rows: list) -> Path:
    """Write the checkpoint folder of ``model`` at its timestep, then point ``out/checkpoint.json`` at it."""
    from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

    folder = out / f"checkpoint_{model.num_timesteps:012d}"
    folder.mkdir(parents=True, exist_ok=True)  # nothing points here until the pointer below is replaced
    model.save(folder / "model.zip")
    if isinstance(model, OffPolicyAlgorithm):
        model.save_replay_buffer(folder / "replay_buffer.pkl")
    atomic.write_npy(folder / "curve.npy", np.array(rows, dtype=np.float64).reshape(-1, 4))
    atomic.write_json(out / POINTER, {**identity, "folder": folder.name, "timesteps": int(model.num_timesteps),
                                      "train_wall_s": wall_s, "train_cpu_s": cpu_s, "episodes": len(rows)})
    for old in out.glob("checkpoint_*"):
        if old.is_dir() and old != folder:
            shutil.rmtree(old)
    return folder


def remove(out: Path) -> None:
    """Remove ``out``'s checkpoint pointer and folders (the run finished or belongs to other settings)."""
    (out / POINTER).unlink(missing_ok=True)
    for old in out.glob("checkpoint_*"):
        if old.is_dir():
            shutil.rmtree(old)


def resume(out: Path, identity: dict, make_env: Callable[[], Any]) -> tuple[Any, TrainingState] | None:
    """(model on a fresh ``make_env()``, state) from ``out``'s checkpoint of the run ``identity``, else None."""
    from stable_baselines3 import PPO, SAC

    pointer = out / POINTER
    if not pointer.is_file():
        return None
    record = json.loads(pointer.read_text())
    if record.get("settings") != identity["settings"] or record.get("opponent") != identity["opponent"]:
        remove(out)
        return None
    folder = out / record["folder"]
    algorithm = {"ppo": PPO, "sac": SAC}[identity["settings"]["algo"]]
    model = algorithm.load(folder / "model.zip", env=make_env(), device="cpu")
    if (folder / "replay_buffer.pkl").is_file():
        model.load_replay_buffer(folder / "replay_buffer.pkl")
    model.set_random_seed(identity["settings"]["seed"] + model.num_timesteps)
    model._last_obs = None  # the saved observation belongs to the old env: learn() resets the new one
    rows = np.load(folder / "curve.npy").reshape(-1, 4)
    return model, TrainingState(record["train_wall_s"], record["train_cpu_s"], rows, int(model.num_timesteps))


def training_log():
    """The SB3 callback class (imported lazily with SB3): episode rows, checkpoints, an optional tqdm bar."""
    from stable_baselines3.common.callbacks import BaseCallback

    from training.experiments.baselines import EpisodeAccumulator

    class TrainingLog(BaseCallback):
        """Feeds an :class:`EpisodeAccumulator` from SB3's loop and saves checkpoints at episode starts."""

        def __init__(self, reward_scale: float, total: int, progress: bool, out: Path, identity: dict,
                     state: TrainingState, checkpoint_every: int) -> None:
            super().__init__()
            self.reward_scale, self.total, self.progress = reward_scale, total, progress
            self.out, self.identity, self.state, self.checkpoint_every = out, identity, state, checkpoint_every
            self.bar = None
            self.episode_start = True
            self.start, self.cpu_start = time.perf_counter(), time.process_time()

        @property
        def rows(self) -> list:
            return self.episodes.rows

        def elapsed(self) -> float:
            return self.state.wall_s + time.perf_counter() - self.start

        def _on_training_start(self) -> None:
            self.episodes = EpisodeAccumulator(self.training_env.num_envs, self.reward_scale)
            self.episodes.rows = [tuple(row) for row in self.state.rows.tolist()]
            self.next_checkpoint = self.num_timesteps + self.checkpoint_every
            if self.progress:
                from tqdm import tqdm

                self.bar = tqdm(total=self.total, initial=self.num_timesteps, unit="step", desc="training")

        def _on_training_end(self) -> None:
            if self.bar is not None:
                self.bar.close()

        def _on_rollout_start(self) -> None:
            if self.checkpoint_every and self.episode_start and self.num_timesteps >= self.next_checkpoint:
                cpu = self.state.cpu_s + time.process_time() - self.cpu_start
                save(self.model, self.out, self.identity, self.elapsed(), cpu, self.rows)
                self.next_checkpoint = self.num_timesteps + self.checkpoint_every

        def _on_step(self) -> bool:
            collisions = [bool(info.get("collision", False)) for info in self.locals["infos"]]
            dones = np.asarray(self.locals["dones"]).astype(bool)
            self.episodes.update(self.num_timesteps, self.elapsed(), self.locals["rewards"], dones, collisions)
            self.episode_start = bool(dones.all())
            if self.bar is not None:
                self.bar.update(self.training_env.num_envs)
            return True

    return TrainingLog
