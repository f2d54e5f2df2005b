"""Solve the intersection on a grid by dynamic programming and drive the PettingZoo env with the result.

    python examples/dp_value.py [--dx 1.5] [--grid saved.npz]

1. training.dp.solver.solve: both players' values V_i(tau, d1, v1, d2, v2) backward from the terminal costs on a
   coarse grid over d in [15, 60] (past 60 m no penalty acts, so the grid's linear ghost cells are exact there);
2. the solution is a value function (value_and_costate), so a ValuePolicy plays both agents of the env;
3. the same policy drives 200 lock-step rollouts from X_GT; how many collide, what each player pays.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from controllers import ValuePolicy
from hjgames_env.env import GameEnv
from hjgames_env.games import Box, make_game, sample_states
from hjgames_env.simulator import rollout
from training.dp.solver import DPSettings, solve
from training.dp.value import DPValue


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dx", type=float, default=1.5, help="grid spacing (m and m/s)")
    parser.add_argument("--grid", default=None, help="a grid saved by `hjgames dp` instead of solving")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    game = make_game("intersection", types=("a", "a"))
    if args.grid:
        value = DPValue.load(args.grid, game=game)
    else:
        box = Box((15.0, 15.0, 15.0, 15.0), (60.0, 32.0, 60.0, 32.0))
        start = time.perf_counter()
        value = solve(game, DPSettings(position_step=args.dx, box=box, snapshot_interval=0.1), progress=False)
        print(f"solved {'x'.join(map(str, value.metadata['shape']))} grid, {value.metadata['steps']} steps "
              f"in {time.perf_counter() - start:.1f} s")
    state = np.array([[18.0, 20.0, 17.0, 21.0]])
    values, costate = value.value_and_costate(np.array([game.horizon]), state)
    print(f"V(t=0, {state[0]}) = {np.round(values[0], 2)}; "
          f"controls {np.round(game.optimal_control(state, costate)[0, :, 0], 2)} m/s^2")

    policy = ValuePolicy(value)
    env = GameEnv(game)
    observations, _ = env.reset(seed=args.seed)
    returns, collided = {agent: 0.0 for agent in env.agents}, False
    while env.agents:
        observations, rewards, _, _, infos = env.step(policy(observations))
        for agent, reward in rewards.items():
            returns[agent] += reward
        collided |= any(info["collision"] for info in infos.values())
    print(f"env episode: returns (= -cost) {returns}, collision {collided}")

    x0 = sample_states(game, "gt", 200, np.random.default_rng(args.seed))
    result = rollout(game, policy.controls, x0, dt=0.02, samples=20)
    print(f"200 rollouts from X_GT: {result.collision.mean():.1%} collide, "
          f"mean cost per player {np.round(result.cost.mean(0), 1)}")


if __name__ == "__main__":
    main()
