"""Random agents on the intersection: one PettingZoo episode, then 600 lock-step rollouts on the simulator.

    python examples/random_rollout.py
"""

import numpy as np

from hjgames_env import intersection_v0
from hjgames_env.games import sample_states
from hjgames_env.simulator import rollout

# 1. One episode through the PettingZoo parallel API (both players act every 0.02 s).
env = intersection_v0.parallel_env(types=("a", "na"))
observations, infos = env.reset(seed=0)
print("initial joint state (d1, v1, d2, v2):", env.state())
print("player_1 sees [time_to_go, own d, own v, other d, other v, player flag]:", observations["player_1"])
returns = dict.fromkeys(env.possible_agents, 0.0)
collided = False
while env.agents:
    actions = {agent: env.action_space(agent).sample() for agent in env.agents}
    observations, rewards, terminations, truncations, infos = env.step(actions)
    for agent, reward in rewards.items():
        returns[agent] += reward
    collided |= infos["player_0"]["collision"]
print(f"after {env.horizon} s: returns {returns}, collided: {collided}")

# 2. The same game, 600 initial states at once, uniform random controls as a feedback "policy".
rng = np.random.default_rng(0)
game = env.game
low, high = np.asarray(game.control_low), np.asarray(game.control_high)
states = sample_states(game, "gt", 600, rng)
result = rollout(game, lambda time_to_go, x: low + (high - low) * rng.random((len(x), 2, 1)), states)
print(f"600 random rollouts: mean cost per player {result.cost.mean(0).round(1)}, "
      f"collision rate {result.collision.mean():.1%}")
