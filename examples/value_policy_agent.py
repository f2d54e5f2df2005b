"""Plug a value network into the PettingZoo intersection as both agents, and score it in closed loop.

    python examples/value_policy_agent.py [--checkpoint model.pt | --types a,na] [--seed 0]

Without a checkpoint it uses the shipped HL network of the type pair (``ValuePolicy.pretrained``):
1. the ValuePolicy maps observations to actions through the game's closed-form optimal controls;
2. it plays one episode of the PettingZoo env (both agents from one policy);
3. the same policy drives 600 lock-step rollouts of the batched simulator.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from controllers import ValuePolicy
from hjgames_env.env import GameEnv
from hjgames_env.games import sample_states
from hjgames_env.simulator import rollout


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", help="a controllers.checkpoint file (default: the shipped HL checkpoint)")
    parser.add_argument("--types", default="a,a", help="the intersection's type pair for the shipped checkpoint")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    if args.checkpoint:
        policy = ValuePolicy.load(args.checkpoint)
    else:
        policy = ValuePolicy.pretrained("intersection", tuple(args.types.split(",")), "hl")
    game = policy.game

    env = GameEnv(game)
    observations, _ = env.reset(seed=args.seed)
    print("initial joint state", np.round(env.state(), 2))
    returns = {agent: 0.0 for agent in env.agents}
    collided = False
    while env.agents:
        observations, rewards, terminations, truncations, infos = env.step(policy(observations))
        for agent, reward in rewards.items():
            returns[agent] += reward
        collided |= any(info["collision"] for info in infos.values())
    print(f"episode: returns (= -cost) {returns}, collision {collided}, final state {np.round(env.state(), 2)}")

    x0 = sample_states(game, "gt", 600, np.random.default_rng(args.seed))
    start = time.perf_counter()
    result = rollout(game, policy.controls, x0, dt=0.02, samples=20)
    print(f"600 lock-step rollouts in {time.perf_counter() - start:.2f} s: "
          f"{result.collision.mean():.1%} collide, mean cost per player {np.round(result.cost.mean(0), 1)}")


if __name__ == "__main__":
    main()
