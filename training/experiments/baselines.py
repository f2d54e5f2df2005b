"""RL baselines on the same games: SB3 PPO and SAC with parameter sharing (both players as slots), or SAC on one player.

Both algorithms train one policy for both players on ``2 * copies`` vector slots in learner units
(:class:`hjgames_env.scaling.Scaling`, ``normalize=True``), slot ``2 b + i`` player i of game b: by default the
batched simulator's SB3 VecEnv (``vector="simulator"``, :func:`hjgames_env.sb3_vector.simulator_vec_env`, ``copies``
games in lock-step). PPO can also run on the PettingZoo parallel env through ``pettingzoo_env_to_vec_env_v1`` +
``concat_vec_envs_v1`` (``vector="supersuit"``, :func:`hjgames_env.sb3.sb3_vec_env`: the same observations, rewards
and episode ends, other random draws); SAC on :class:`hjgames_env.single_agent.SingleAgentEnv` (``vector="single"``:
one learner, a fixed opponent). Observations are ego-first with a player flag in asymmetric games.
PPO's rollout defaults to one whole episode of every slot (``n_steps`` = the horizon's steps), split into
``ppo_minibatches`` minibatches for ``ppo_epochs`` epochs. SAC on the simulator takes ``sac_gradient_steps``
gradient steps per vector step (one transition per slot).
Rewards are ``-reward_scale * cost`` (default 0.01: collision penalties reach 1e4 per second).
``steps`` counts SB3 timesteps = agent transitions (a joint step of a game gives two, one per player).
:func:`train` checkpoints every ``checkpoint_every`` timesteps (:mod:`training.experiments.baseline_checkpoint`) and
resumes from the last checkpoint of the same settings.

>>> result = train(BaselineSettings(algo="ppo", steps=1_000_000), "runs/ppo")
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
from hjgames_env.games import AGENTS, make_game
from hjgames_env.scaling import REWARD_SCALE, Scaling
from hjgames_env.env import steps_to_horizon
from hjgames_env.single_agent import SingleAgentEnv

ALGORITHMS = ("ppo", "sac")
#: per algorithm, the envs it trains on: the batched simulator's SB3 VecEnv (one policy for both players),
#: SuperSuit's copies of the parallel env (PPO), or the single-agent view against a fixed opponent (SAC).
VECTOR_ENVS = {"ppo": ("simulator", "supersuit"), "sac": ("simulator", "single")}


@dataclasses.dataclass(frozen=True)
class BaselineSettings:
    """One RL baseline run: algorithm, game, budget, seed and the few hyperparameters that matter."""

    algo: str = "ppo"  # one of ALGORITHMS
    game: str = "intersection"  # a name of hjgames_env.games.GAMES
    types: tuple[str, str] | None = None  # intersection player types, e.g. ("a", "na"); None = game default
    steps: int = 100_000  # SB3 timesteps = agent transitions
    seed: int = 0  # seeds torch, the envs and the opponent's random draws
    reward_scale: float = REWARD_SCALE  # reward = -reward_scale * cost (0.01, the normalised views' default)
    dt: float = 0.02  # control period (s), as the value policies' closed loop
    copies: int = 64  # games in lock-step (2 agent slots each) on the simulator and SuperSuit envs
    vector: str = "simulator"  # one of VECTOR_ENVS[algo]
    learner: str = "player_0"  # SAC on the single-agent view: who learns; the other is the opponent
    hidden: tuple[int, ...] = (64, 64)  # policy and value/critic hidden layers
    learning_rate: float = 3e-4
    gamma: float = 0.995  # episodes are 150-200 steps; costs are undiscounted, so discount little
    ppo_rollout: int | None = None  # PPO n_steps per slot; None = the horizon's steps (one episode per slot)
    ppo_minibatches: int = 4  # PPO minibatches per epoch: batch = slots * n_steps / ppo_minibatches
    ppo_epochs: int = 5  # PPO passes over each rollout
    batch_size: int = 256  # SAC minibatch
    sac_buffer: int = 1_000_000
    sac_learning_starts: int = 1_000
    sac_gradient_steps: int = 1  # SAC gradient steps per vector step (one transition per slot)

    def __post_init__(self) -> None:
        if self.algo not in ALGORITHMS:
            raise ValueError(f"algo must be one of {ALGORITHMS}, got {self.algo!r}")
        counts = (self.steps, self.copies, self.ppo_minibatches, self.ppo_epochs, self.batch_size,
                  self.sac_gradient_steps, self.ppo_rollout or 1)
        if min(counts) < 1:
            raise ValueError(f"steps, copies, batch and epoch counts must be positive, got {counts}")
        if not (np.isfinite(self.reward_scale) and self.reward_scale > 0):
            raise ValueError(f"reward_scale must be positive, got {self.reward_scale}")
        if self.vector not in VECTOR_ENVS[self.algo]:
            raise ValueError(f"vector must be one of {VECTOR_ENVS[self.algo]} for {self.algo}, got {self.vector!r}")
        if self.learner not in AGENTS:
            raise ValueError(f"learner must be one of {list(AGENTS)}, got {self.learner!r}")

    def game_kwargs(self) -> dict:
        return {} if self.types is None else {"types": tuple(self.types)}

    @property
    def slots(self) -> int:
        """Vector slots: both players of every game, or the one learner of the single-agent view."""
        return 1 if self.vector == "single" else 2 * self.copies

    def rollout_steps(self) -> int:
        """PPO ``n_steps`` per slot: ``ppo_rollout``, or the horizon's steps at ``dt``."""
        if self.ppo_rollout is not None:
            return self.ppo_rollout
        return steps_to_horizon(make_game(self.game, **self.game_kwargs()).horizon, self.dt)

    def ppo_batch(self) -> int:
        """PPO minibatch size: the rollout (slots x n_steps) over ``ppo_minibatches``, at least 2."""
        return max(2, self.slots * self.rollout_steps() // self.ppo_minibatches)

    def record(self) -> dict:
        """JSON-ready fields (types as a list), as run records store them."""
        return json.loads(json.dumps({**dataclasses.asdict(self), "types": self.types and list(self.types)}))


def scaling_for(game) -> Scaling:
    """The learner-unit maps of ``game``: a player flag exactly when the game is asymmetric."""
    return Scaling(game, indicator=not game.symmetric)


def scaled_parallel_env(settings: BaselineSettings) -> GameEnv:
    """The PettingZoo parallel env in learner units: ``normalize=True`` with the settings' reward scale."""
    return GameEnv(settings.game, dt=settings.dt, normalize=True, reward_scale=settings.reward_scale,
                   **settings.game_kwargs())


def shared_vec_env(settings: BaselineSettings):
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


def training_env(settings: BaselineSettings, opponent: Any = "idle"):
    """The SB3 vector env of a run: the shared-policy slots, or the single-agent view in a ``DummyVecEnv``."""
    if settings.vector != "single":
        return shared_vec_env(settings)
    from stable_baselines3.common.vec_env import DummyVecEnv

    return DummyVecEnv([lambda: sac_env(settings, opponent)])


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


def build_model(settings: BaselineSettings, opponent: Any = "idle"):
    """The untrained SB3 model with its training env (seeded)."""
    from stable_baselines3 import PPO, SAC

    policy_kwargs = {"net_arch": list(settings.hidden)}
    env = training_env(settings, opponent)
    env.seed(settings.seed)
    if settings.algo == "ppo":
        return PPO("MlpPolicy", env, learning_rate=settings.learning_rate, n_steps=settings.rollout_steps(),
                   batch_size=settings.ppo_batch(), n_epochs=settings.ppo_epochs, gamma=settings.gamma,
                   seed=settings.seed, device="cpu", policy_kwargs={**policy_kwargs, "log_std_init": -0.5},
                   verbose=0)
    gradient_steps = 1 if settings.vector == "single" else settings.sac_gradient_steps
    return SAC("MlpPolicy", env, learning_rate=settings.learning_rate, buffer_size=settings.sac_buffer,
               learning_starts=min(settings.sac_learning_starts, settings.steps), batch_size=settings.batch_size,
               gamma=settings.gamma, train_freq=1, gradient_steps=gradient_steps, seed=settings.seed, device="cpu",
               policy_kwargs=policy_kwargs, verbose=0)


def write_json(path: Path, payload: dict) -> None:
    """Write ``payload`` as indented JSON atomically (temporary file + rename)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    with os.fdopen(handle, "w") as stream:
        json.dump(payload, stream, indent=2)
    os.replace(temporary, path)


def train(settings: BaselineSettings, out: str | os.PathLike, opponent: Any = "idle",
          opponent_name: str | None = None, progress: bool = False,
          checkpoint_every: int = 1_000_000) -> tuple[Any, dict]:
    """Train (resuming ``out``'s checkpoint of the same run), save ``out/model.zip``, ``curve.csv``, ``run.json``."""
    import stable_baselines3
    import torch

    from training.experiments import baseline_checkpoint

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    for stale in ("run.json", "evaluation.json"):  # never leave a record that describes another model
        (out / stale).unlink(missing_ok=True)
    opponent_label = None if settings.vector != "single" else opponent_name if opponent_name is not None \
        else opponent if isinstance(opponent, str) else type(opponent).__name__
    identity = {"settings": settings.record(), "opponent": opponent_label}
    resumed = baseline_checkpoint.resume(out, identity, lambda: training_env(settings, opponent))
    if resumed is None:
        model, state = build_model(settings, opponent), baseline_checkpoint.TrainingState()
    else:
        model, state = resumed
    log = baseline_checkpoint.training_log()(settings.reward_scale, settings.steps, progress, out, identity, state,
                                             checkpoint_every)
    start, cpu_start = time.perf_counter(), time.process_time()
    model.learn(total_timesteps=settings.steps - model.num_timesteps, callback=log,
                reset_num_timesteps=resumed is None)
    wall = state.wall_s + time.perf_counter() - start
    cpu = state.cpu_s + time.process_time() - cpu_start
    model.save(out / "model.zip")
    curve = np.array(log.rows, dtype=np.float64).reshape(-1, 4)
    baseline_checkpoint.write_curve(out / "curve.csv", curve)
    from hjgames_env.games import game_parameters

    record = {
        **identity,
        "game": game_parameters(make_game(settings.game, **settings.game_kwargs())),
        "timesteps": int(model.num_timesteps), "episodes": int(len(curve)), "train_wall_s": wall,
        "train_cpu_s": cpu, "resumed_at": state.resumed_at, "ppo_batch": settings.ppo_batch(),
        "ppo_rollout_steps": settings.rollout_steps(),
        "torch_threads": torch.get_num_threads(), "versions": {"stable_baselines3": stable_baselines3.__version__,
                                                               "torch": torch.__version__},
        "model": "model.zip", "curve": "curve.csv",
    }
    write_json(out / "run.json", record)
    baseline_checkpoint.remove(out)
    return model, record


def load(out: str | os.PathLike) -> tuple[Any, dict]:
    """(SB3 model, run record) of a finished run folder."""
    from stable_baselines3 import PPO, SAC

    out = Path(out)
    record = json.loads((out / "run.json").read_text())
    algorithm = {"ppo": PPO, "sac": SAC}[record["settings"]["algo"]]
    return algorithm.load(out / "model.zip", device="cpu"), record


__all__ = ["ALGORITHMS", "VECTOR_ENVS", "BaselineSettings", "EpisodeAccumulator", "build_model", "load", "shared_vec_env",
           "sac_env", "scaled_parallel_env", "scaling_for", "train", "training_env", "write_json"]
