"""Plug a value network into the PettingZoo intersection as both agents, and score it in closed loop.

    python examples/value_policy_agent.py [--checkpoint model.pt] [--seed 0]

Without a checkpoint it uses an untrained 3x64 tanh network (the story is the plumbing, not the skill):
1. ValuePolicy(network) maps observations to actions through the game's closed-form optimal controls;
2. it plays one episode of the PettingZoo env (both agents from one policy);
3. the same policy drives 600 lock-step rollouts of the batched simulator.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from controllers import ValueNetwork, ValuePolicy
from hjgames_env.env import GameEnv
from hjgames_env.games import make_game, sample_states
from hjgames_env.simulator import rollout


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", help="a controllers.checkpoint file (default: an untrained network)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    torch.manual_seed(args.seed)
    if args.checkpoint:
        policy = ValuePolicy.load(args.checkpoint)
        game = policy.game
    else:
        game = make_game("intersection", types=("a", "a"))
        policy = ValuePolicy(ValueNetwork(game, value_scale=100.0))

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
