"""Two cars that do not know each other's type learn it from each other's actions (paper §IV-A).

    python examples/belief_agents.py [--method hl]

1. The incomplete-information intersection: each player observes its own type, not the other's; a belief model
   (controllers.belief.BeliefAgents over the shipped value networks of all four type pairs) updates both beliefs
   after every step and reports them in ``infos``.
2. Decentralised agents: each player acts with the value policy of (its own type, the other's most likely type
   from its belief). Both cars are non-aggressive but start believing the other is aggressive (prior 0.8).
3. The same agents batched over 200 X_GT states, empathetic vs non-empathetic.
"""

from __future__ import annotations

import argparse

import numpy as np

from controllers import ValuePolicy
from controllers.belief import TYPE_PAIRS, BeliefAgents, BeliefSettings
from controllers.pretrained import path
from hjgames_env.games import make_game, sample_states
from hjgames_env.incomplete import IncompleteInformationEnv
from hjgames_env.simulator import rollout

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--method", default="hl", help="shipped checkpoints to use (hl or sl)")
parser.add_argument("--checkpoints", default=None, help="folder with <game>_<t1>_<t2>_<method>.pt instead")
args = parser.parse_args()

if args.checkpoints:
    from pathlib import Path

    from controllers.pretrained import file_name

    policies = {pair: ValuePolicy.load(Path(args.checkpoints) / file_name("intersection", pair, args.method))
                for pair in TYPE_PAIRS}
else:
    policies = {pair: ValuePolicy.load(path("intersection", pair, args.method)) for pair in TYPE_PAIRS}

# 1. the env hides the other's type and reports beliefs updated by the (empathetic) belief model
env = IncompleteInformationEnv(BeliefAgents(policies), dt=0.05, prior=(0.8, 0.8))
observations, infos = env.reset(seed=0, options={"types": ("na", "na"), "state": [17.0, 20.0, 17.5, 20.5]})


def act(agent: str, observation: np.ndarray, info: dict) -> np.ndarray:
    """Own type from the observation's last entry, the other's most likely type from the belief in infos."""
    own = "a" if observation[-1] == 1.0 else "na"
    other = "a" if info["belief"] >= 0.5 else "na"
    pair = (own, other) if agent == "player_0" else (other, own)
    return policies[pair].act(agent, observation[:-1])


# 2. decentralised play: each agent sees only its own observation and its own belief
print("  t     Pr(player_1 a | player_0)   Pr(player_0 a | player_1)   d1      d2")
collided = False
while env.agents:
    if round(env.env.time / 0.05) % 10 == 0:
        state = env.state()
        print(f"{env.env.time:4.2f}   {infos['player_0']['belief']:26.3f}   {infos['player_1']['belief']:26.3f}   "
              f"{state[0]:5.1f}   {state[2]:5.1f}")
    actions = {agent: act(agent, observations[agent], infos[agent]) for agent in env.agents}
    observations, rewards, terminations, truncations, infos = env.step(actions)
    collided |= infos["player_0"]["collision"]
print(f"true types (na, na); final beliefs {infos['player_0']['belief']:.3f} / {infos['player_1']['belief']:.3f}; "
      f"collided: {'yes' if collided else 'no'}")

# 3. batched: the same rule over 200 initial states, both settings, wrong prior
x0 = sample_states(make_game("intersection", types=("na", "na")), "gt", 200, np.random.default_rng(0))
for empathetic in (True, False):
    agents = BeliefAgents(policies, BeliefSettings(empathetic=empathetic))
    agents.reset(("na", "na"), prior=(0.8, 0.8), count=len(x0))
    result = rollout(agents.game(("na", "na")), agents, x0, dt=0.05, samples=50)
    learned = (np.array(agents.belief_history)[-1] < 0.5).mean()
    print(f"{'empathetic' if empathetic else 'non-empathetic'}: {result.collision.mean():.1%} of 200 rollouts "
          f"collide; the other's type is learned (most likely na at T) in {learned:.1%} of (state, player)")
