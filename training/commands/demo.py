"""``hjgames demo``: roll out the intersection with a scripted policy, save a GIF and a PNG, print the costs.

The scripted policy: the car that would reach the crossing first accelerates fully, the other brakes fully,
until one has cleared the crossing; then both steer their speed to the game's target speed (18 m/s). It is a demo, not an
equilibrium: it collides from about 3 in 100 X_GT states (seeds 0-99, types a/a).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from training.commands.arguments import non_negative_int, positive_int

def scripted_policy(game, observation: np.ndarray) -> np.ndarray:
    """Ego-first observation [tau, d_own, v_own, d_other, v_other] -> acceleration (1,) in physical units."""
    _, own, own_speed, other, other_speed = (float(value) for value in observation)
    lower, upper = game.box_edges(1.0)
    if own >= upper or other >= upper:  # someone has cleared the crossing: no conflict left
        acceleration = 2.0 * (game.target_speed - own_speed)
    else:
        own_arrival = (lower - own) / max(own_speed, 1e-3)
        other_arrival = (lower - other) / max(other_speed, 1e-3)
        acceleration = game.control_high[0] if own_arrival <= other_arrival else game.control_low[0]
    return np.clip([acceleration], game.control_low, game.control_high).astype(np.float32)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, default=Path("demo"), help="folder for intersection.gif / .png")
    parser.add_argument("--seed", type=non_negative_int, default=0, help="seed of the initial state drawn from X_GT")
    parser.add_argument("--types", nargs=2, default=("a", "a"), choices=("a", "na"), help="player types")
    parser.add_argument("--policy", choices=("scripted", "random"), default="scripted", help="who drives")
    parser.add_argument("--frame-every", type=positive_int, default=3, help="keep every k-th step in the GIF")


def run(args: argparse.Namespace) -> int:
    from hjgames_env import intersection_v0
    from hjgames_env.rendering import save_gif

    env = intersection_v0.parallel_env(types=tuple(args.types), render_mode="rgb_array")
    observations, infos = env.reset(seed=args.seed)
    for index, agent in enumerate(env.possible_agents):
        env.action_space(agent).seed(args.seed + index)
    x0 = env.state()
    frames, costs, collided, cycle = [env.render()], np.zeros(2), False, 0
    while env.agents:
        if args.policy == "scripted":
            actions = {agent: scripted_policy(env.game, observations[agent]) for agent in env.agents}
        else:
            actions = {agent: env.action_space(agent).sample() for agent in env.agents}
        observations, rewards, _, _, infos = env.step(actions)
        costs -= [rewards[agent] for agent in env.possible_agents]
        collided |= infos["player_0"]["collision"]
        cycle += 1
        if cycle % args.frame_every == 0 or not env.agents:
            frames.append(env.render())
    args.out.mkdir(parents=True, exist_ok=True)
    gif, png = args.out / "intersection.gif", args.out / "intersection.png"
    save_gif(frames, gif, fps=env.metadata["render_fps"] / args.frame_every)
    from PIL import Image

    Image.fromarray(frames[-1]).save(png)
    print(f"intersection, types {tuple(args.types)}, {args.policy} policy, seed {args.seed}, "
          f"x0 = (d1, v1, d2, v2) = {np.round(x0, 2).tolist()}")
    for index, agent in enumerate(env.possible_agents):
        print(f"{agent}: cost {costs[index]:.2f}, collided {'yes' if collided else 'no'}")
    print(f"saved {gif} ({len(frames)} frames) and {png}")
    env.close()
    return 0
