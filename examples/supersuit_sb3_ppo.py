"""PPO with parameter sharing on a PettingZoo game: SuperSuit's vector recipe and Stable-Baselines3, top to bottom.

One policy acts for both players of ``copies`` env copies (2 slots each). ``normalize=True`` gives learner units:
observations and actions in about [-1, 1] and reward = -0.01 cost; the lane change adds a player flag.

    python examples/supersuit_sb3_ppo.py --steps 20000
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np
from stable_baselines3 import PPO

from hjgames_env import ENVS
from hjgames_env.sb3 import sb3_vec_env


@dataclasses.dataclass(frozen=True)
class Args:
    """What the recipe trains."""

    game: str = "lane_change"  # a key of hjgames_env.ENVS
    steps: int = 4_096  # SB3 timesteps = agent transitions (one joint step of a copy gives two)
    copies: int = 8  # env copies; 2 * copies vector slots
    seed: int = 0  # seeds the policy and copy i's initial states with seed + i
    rollout: int = 256  # PPO n_steps per slot


def make_vec_env(args: Args):
    """The SuperSuit recipe: pettingzoo_env_to_vec_env_v1 + concat_vec_envs_v1, as a seedable SB3 VecEnv."""
    return sb3_vec_env(ENVS[args.game].parallel_env(normalize=True), args.copies)


def main(args: Args) -> PPO:
    venv = make_vec_env(args)
    model = PPO("MlpPolicy", venv, n_steps=args.rollout, batch_size=min(256, args.rollout * venv.num_envs),
                seed=args.seed, device="cpu", policy_kwargs={"log_std_init": -0.5}, verbose=0)
    first = venv.reset()  # what the first rollout starts from (seed, seed + 1, ... per copy)
    distinct = len(np.unique(first[0::2].round(6), axis=0))
    print(f"{args.game}: {venv.num_envs} slots, {distinct} distinct initial states over {args.copies} copies")
    model.learn(total_timesteps=args.steps)
    observations = venv.reset()
    actions, _ = model.predict(observations, deterministic=True)
    print(f"trained {model.num_timesteps} timesteps; first slot's action {actions[0].round(3)}")
    venv.close()
    return model


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    for field in dataclasses.fields(Args):
        parser.add_argument(f"--{field.name}", type=type(field.default), default=field.default)
    main(Args(**vars(parser.parse_args())))
