"""RL baselines on the same games: SB3 PPO with parameter sharing (both players as slots) and SAC on one player.

PPO: ``2 * copies`` vector slots in learner units (:class:`hjgames_env.scaling.Scaling`, ``normalize=True``), slot
``2 b + i`` player i of game b: by default the batched simulator's SB3 VecEnv (``vector="simulator"``,
:func:`hjgames_env.sb3_vector.simulator_vec_env`, ``copies`` games in lock-step), or the PettingZoo parallel env
through ``pettingzoo_env_to_vec_env_v1`` + ``concat_vec_envs_v1`` (``vector="supersuit"``,
:func:`hjgames_env.sb3.sb3_vec_env`); the two give the same observations, rewards and episode ends, and differ in
their random draws. One policy acts for both players (ego-first observations, a player flag in asymmetric games).
SAC: :class:`hjgames_env.single_agent.SingleAgentEnv` (one learner, a fixed opponent).
Rewards are ``-reward_scale * cost`` (default 0.01: collision penalties reach 1e4 per second).
``steps`` counts SB3 timesteps = agent transitions (a PPO joint env step gives two, one per player).

>>> result = train(BaselineSettings(algo="ppo", steps=100_000), "runs/ppo")
"""

from __future__ import annotations

import dataclasses
import json
import os
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from hjgames_env.env import GameEnv
from hjgames_env.games import AGENTS
from hjgames_env.scaling import REWARD_SCALE, Scaling
from hjgames_env.single_agent import SingleAgentEnv

ALGORITHMS = ("ppo", "sac")
#: PPO's vector envs: the batched simulator's SB3 VecEnv, or SuperSuit's copies of the parallel env.
VECTOR_ENVS = ("simulator", "supersuit")


@dataclasses.dataclass(frozen=True)
class BaselineSettings:
    """One RL baseline run: algorithm, game, budget, seed and the few hyperparameters that matter."""

    algo: str = "ppo"  # "ppo" (parameter sharing on the parallel env) or "sac" (single-agent view)
    game: str = "intersection"  # a name of hjgames_env.games.GAMES
    types: tuple[str, str] | None = None  # intersection player types, e.g. ("a", "na"); None = game default
    steps: int = 100_000  # SB3 timesteps = agent transitions
    seed: int = 0  # seeds torch, the envs and the opponent's random draws
    reward_scale: float = REWARD_SCALE  # reward = -reward_scale * cost (0.01, the normalised views' default)
    dt: float = 0.02  # control period (s), as the value policies' closed loop
    copies: int = 8  # PPO: games (2 agent slots each)
    vector: str = "simulator"  # PPO: one of VECTOR_ENVS
    learner: str = "player_0"  # SAC: who learns; the other is the opponent
    hidden: tuple[int, ...] = (64, 64)  # policy and value/critic hidden layers
    learning_rate: float = 3e-4
    gamma: float = 0.995  # episodes are 150-200 steps; costs are undiscounted, so discount little
    ppo_rollout: int = 256  # PPO n_steps per slot (x 2 copies slots per update)
    batch_size: int = 256
    sac_buffer: int = 100_000
    sac_learning_starts: int = 1_000

    def __post_init__(self) -> None:
        if self.algo not in ALGORITHMS:
            raise ValueError(f"algo must be one of {ALGORITHMS}, got {self.algo!r}")
        if self.steps < 1 or self.copies < 1:
            raise ValueError(f"steps and copies must be positive, got {self.steps}, {self.copies}")
        if not (np.isfinite(self.reward_scale) and self.reward_scale > 0):
            raise ValueError(f"reward_scale must be positive, got {self.reward_scale}")
        if self.vector not in VECTOR_ENVS:
            raise ValueError(f"vector must be one of {VECTOR_ENVS}, got {self.vector!r}")
        if self.learner not in AGENTS:
            raise ValueError(f"learner must be one of {list(AGENTS)}, got {self.learner!r}")

    def game_kwargs(self) -> dict:
        return {} if self.types is None else {"types": tuple(self.types)}


def scaling_for(game) -> Scaling:
    """The learner-unit maps of ``game``: a player flag exactly when the game is asymmetric."""
    return Scaling(game, indicator=not game.symmetric)


def scaled_parallel_env(settings: BaselineSettings) -> GameEnv:
    """The PettingZoo parallel env in learner units: ``normalize=True`` with the settings' reward scale."""
    return GameEnv(settings.game, dt=settings.dt, normalize=True, reward_scale=settings.reward_scale,
                   **settings.game_kwargs())


def ppo_vec_env(settings: BaselineSettings):
    """``2 * copies`` SB3 vector slots with parameter sharing, built as ``settings.vector`` says."""
    if settings.vector == "simulator":
        from hjgames_env.sb3_vector import simulator_vec_env

        return simulator_vec_env(settings.game, settings.copies, dt=settings.dt, reward_scale=settings.reward_scale,
                                 **settings.game_kwargs())
    from hjgames_env.sb3 import sb3_vec_env

    return sb3_vec_env(scaled_parallel_env(settings), settings.copies)


def sac_env(settings: BaselineSettings, opponent: Any = "idle") -> SingleAgentEnv:
    """The single-agent view for SAC: ``settings.learner`` against ``opponent`` in learner units."""
    return SingleAgentEnv(settings.game, opponent=opponent, learner=settings.learner, normalize=True,
                          reward_scale=settings.reward_scale, dt=settings.dt, **settings.game_kwargs())


class EpisodeAccumulator:
    """Per finished episode of every vector slot: rows (timesteps, wall s, cost = -return / reward_scale, collided)."""

    def __init__(self, slots: int, reward_scale: float) -> None:
        self.reward_scale = reward_scale
        self.returns = np.zeros(slots)
        self.collided = np.zeros(slots, dtype=bool)
        self.rows: list[tuple[int, float, float, bool]] = []

    def update(self, timesteps: int, elapsed: float, rewards, dones, collisions) -> None:
        """Add one vector step: rewards (slots,), dones (slots,) (any 0/1 type), collisions (slots,)."""
        dones = np.asarray(dones).astype(bool)  # SuperSuit may hand back 0/1 integers, never index with those
        self.returns += np.asarray(rewards, dtype=np.float64)
        self.collided |= np.asarray(collisions).astype(bool)
        for slot in np.flatnonzero(dones):
            self.rows.append((timesteps, elapsed, -self.returns[slot] / self.reward_scale, bool(self.collided[slot])))
        self.returns[dones] = 0.0
        self.collided[dones] = False


def _episode_log():
    from stable_baselines3.common.callbacks import BaseCallback

    class EpisodeLog(BaseCallback):
        """Feeds an :class:`EpisodeAccumulator` from SB3's rollout loop; an optional tqdm bar."""

        def __init__(self, reward_scale: float, total: int, progress: bool) -> None:
            super().__init__()
            self.reward_scale, self.total, self.progress = reward_scale, total, progress
            self.bar = None
            self.start = time.perf_counter()

        @property
        def rows(self) -> list:
            return self.episodes.rows

        def _on_training_start(self) -> None:
            self.episodes = EpisodeAccumulator(self.training_env.num_envs, self.reward_scale)
            if self.progress:
                from tqdm import tqdm

                self.bar = tqdm(total=self.total, unit="step", desc="training")

        def _on_training_end(self) -> None:
            if self.bar is not None:
                self.bar.close()

        def _on_step(self) -> bool:
            collisions = [bool(info.get("collision", False)) for info in self.locals["infos"]]
            self.episodes.update(self.num_timesteps, time.perf_counter() - self.start, self.locals["rewards"],
                                 self.locals["dones"], collisions)
            if self.bar is not None:
                self.bar.update(self.training_env.num_envs)
            return True

    return EpisodeLog


def build_model(settings: BaselineSettings, opponent: Any = "idle"):
    """The untrained SB3 model with its training env (seeded)."""
    from stable_baselines3 import PPO, SAC
    from stable_baselines3.common.vec_env import DummyVecEnv

    policy_kwargs = {"net_arch": list(settings.hidden)}
    if settings.algo == "ppo":
        env = ppo_vec_env(settings)
        env.seed(settings.seed)
        return PPO("MlpPolicy", env, learning_rate=settings.learning_rate, n_steps=settings.ppo_rollout,
                   batch_size=settings.batch_size, gamma=settings.gamma, seed=settings.seed, device="cpu",
                   policy_kwargs={**policy_kwargs, "log_std_init": -0.5}, verbose=0)
    env = DummyVecEnv([lambda: sac_env(settings, opponent)])
    env.seed(settings.seed)
    return SAC("MlpPolicy", env, learning_rate=settings.learning_rate, buffer_size=settings.sac_buffer,
               learning_starts=min(settings.sac_learning_starts, settings.steps), batch_size=settings.batch_size,
               gamma=settings.gamma, seed=settings.seed, device="cpu", policy_kwargs=policy_kwargs, verbose=0)


def write_json(path: Path, payload: dict) -> None:
    """Write ``payload`` as indented JSON atomically (temporary file + rename)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    with os.fdopen(handle, "w") as stream:
        json.dump(payload, stream, indent=2)
    os.replace(temporary, path)


def train(settings: BaselineSettings, out: str | os.PathLike, opponent: Any = "idle",
          opponent_name: str | None = None, progress: bool = False) -> tuple[Any, dict]:
    """Train, save ``out/model.zip``, ``out/curve.csv`` and ``out/run.json`` (settings, seed, budget, time)."""
    import stable_baselines3
    import torch

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    for stale in ("run.json", "evaluation.json"):  # never leave a record that describes another model
        (out / stale).unlink(missing_ok=True)
    model = build_model(settings, opponent)
    log = _episode_log()(settings.reward_scale, settings.steps, progress)
    start, cpu_start = time.perf_counter(), time.process_time()
    model.learn(total_timesteps=settings.steps, callback=log)
    wall, cpu = time.perf_counter() - start, time.process_time() - cpu_start
    model.save(out / "model.zip")
    curve = np.array(log.rows, dtype=np.float64).reshape(-1, 4)
    np.savetxt(out / "curve.csv", curve, delimiter=",", header="timesteps,wall_s,episode_cost,collided",
               comments="")
    from hjgames_env.games import game_parameters

    record = {
        "settings": {**dataclasses.asdict(settings), "types": settings.types and list(settings.types)},
        "game": game_parameters(model.get_env().get_attr("game")[0] if settings.algo == "sac"
                                else GameEnv(settings.game, **settings.game_kwargs()).game),
        "opponent": None if settings.algo == "ppo" else opponent_name if opponent_name is not None
        else opponent if isinstance(opponent, str) else type(opponent).__name__,
        "timesteps": int(model.num_timesteps), "episodes": int(len(curve)), "train_wall_s": wall,
        "train_cpu_s": cpu,
        "torch_threads": torch.get_num_threads(), "versions": {"stable_baselines3": stable_baselines3.__version__,
                                                               "torch": torch.__version__},
        "model": "model.zip", "curve": "curve.csv",
    }
    write_json(out / "run.json", record)
    return model, record


def load(out: str | os.PathLike) -> tuple[Any, dict]:
    """(SB3 model, run record) of a finished run folder."""
    from stable_baselines3 import PPO, SAC

    out = Path(out)
    record = json.loads((out / "run.json").read_text())
    algorithm = {"ppo": PPO, "sac": SAC}[record["settings"]["algo"]]
    return algorithm.load(out / "model.zip", device="cpu"), record


__all__ = ["ALGORITHMS", "VECTOR_ENVS", "BaselineSettings", "EpisodeAccumulator", "build_model", "load", "ppo_vec_env",
           "sac_env", "scaled_parallel_env", "scaling_for", "train", "write_json"]
