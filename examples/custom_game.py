"""Bring your own game: two boats crossing at a channel junction, declared, registered and used end to end.
``python examples/custom_game.py [--tiny] [--out runs/custom_game]``: PettingZoo's API test, BVP data, SL training,
closed-loop evaluation and a ValuePolicy driving the env. Boat i holds (p_i, q_i, vp_i, vq_i), p along its course
(boat 1 east, boat 2 north), q across it: they are at (p1, q1) and (q2, p2), kept 2 m apart (separation penalty).
"""

import argparse
import dataclasses
from pathlib import Path
from typing import ClassVar

import numpy as np
from pettingzoo.test import parallel_api_test

from controllers import ValuePolicy
from hjgames_env import GameEnv
from hjgames_env.games import (Array, Box, both_players, clip_control, namespace, norm, per_player, register_game,
                               separation_collision_margin, separation_constraint, separation_penalty, stack_last)
from training.experiments.evaluation import evaluate
from training.groundtruth import data
from training.groundtruth.dataset import Dataset
from training.learning.methods import fit
from training.learning.settings import SupervisedSettings


@register_game
@dataclasses.dataclass(frozen=True)
class ChannelCrossing:
    """p' = vp, q' = vq, vp' = a, vq' = c; l_i = a^2 + k c^2 + b S(gamma (eta - s)), s = ||(q2 - p1, p2 - q1)||;
    g_i = -mu p_i + (vp_i - v_target)^2 + q_i^2 + vq_i^2."""

    threshold: float = 2.0  # eta, metres
    lateral_weight: float = 4.0  # k
    penalty_weight: float = 1e3  # b
    penalty_slope: float = 5.0  # gamma
    progress_weight: float = 1e-6  # mu
    target_speed: float = 4.0
    horizon: float = 4.0
    control_low: tuple[float, ...] = (-2.0, -1.0)
    control_high: tuple[float, ...] = (2.0, 1.0)

    name: ClassVar[str] = "channel_crossing"
    player_state_names: ClassVar[tuple[str, ...]] = ("p", "q", "vp", "vq")
    control_names: ClassVar[tuple[str, ...]] = ("along", "across")
    symmetric: ClassVar[bool] = True  # exchanging the players' blocks keeps the distance

    @property
    def domains(self) -> dict[str, Box]:
        gt = Box((-12.0, -0.5, 3.5, 0.0), (-8.0, 0.5, 4.5, 0.0))
        hj = Box((-12.0, -3.0, 1.0, -1.0), (8.0, 3.0, 6.0, 1.0))
        return {"gt": Box.product(gt, gt), "hj": Box.product(hj, hj)}

    def separation(self, x: Array) -> Array:
        return norm(stack_last([x[..., 5] - x[..., 0], x[..., 4] - x[..., 1]]))

    penalty, constraint, collision_margin = separation_penalty, separation_constraint, separation_collision_margin

    def dynamics(self, x: Array, u: Array) -> Array:
        return per_player(lambda s, c: namespace(s).concatenate([s[..., 2:4], c], axis=-1), x, u)

    def control_cost(self, u: Array) -> Array:
        return u[..., 0] ** 2 + self.lateral_weight * u[..., 1] ** 2

    def terminal_cost(self, x: Array) -> Array:
        p, q, vp, vq = x[..., 0::4], x[..., 1::4], x[..., 2::4], x[..., 3::4]
        return -self.progress_weight * p + (vp - self.target_speed) ** 2 + q**2 + vq**2

    def optimal_control(self, x: Array, costate: Array) -> Array:  # argmin_u H_i = clip(-p_vp / 2, -p_vq / 2k)
        law = lambda own: stack_last([own[..., 2] / -2.0, own[..., 3] / (-2.0 * self.lateral_weight)])  # noqa: E731
        return clip_control(self, both_players(law, costate))

    def swapped(self) -> "ChannelCrossing":  # symmetric: the same game
        return self


def main(tiny: bool, out: Path) -> dict:
    game = ChannelCrossing()
    parallel_api_test(GameEnv(game), num_cycles=20 if tiny else 200)
    count, iterations = (4, 60) if tiny else (200, 5000)
    train, test = out / "train", out / "test"
    for folder, size, seed in ((train, count, 0), (test, max(2, count // 2), 1)):  # no preset: the defaults
        data.generate(game, data.initial_states(game, size, seed=seed), folder, workers=1, progress=False)
    settings = dataclasses.replace(SupervisedSettings.preset(game), iterations=iterations, batch_size=64,
                                   hidden=(16, 16) if tiny else (64, 64, 64))  # no learning_presets: the defaults
    fit(game, "sl", settings, out / "sl.pt", Dataset.load(train), progress=False)
    policy = ValuePolicy.load(out / "sl.pt", game=game)
    metrics = evaluate(policy, Dataset.load(test)).metrics
    env, costs = GameEnv(game), np.zeros(2)
    observations, _ = env.reset(seed=0)
    while env.agents:
        observations, rewards, _, _, _ = env.step(policy(observations))
        costs -= list(rewards.values())
    print(f"{game.name}: value MAE {metrics['value_mae']:.3g}, collision rate {metrics['collision_rate']}, "
          f"one episode's costs {np.round(costs, 2).tolist()}")
    return metrics


if __name__ == "__main__":  # BVP workers (if any) re-import this file, which registers the game again
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tiny", action="store_true", help="a few states and iterations (smoke test)")
    parser.add_argument("--out", type=Path, default=Path("runs/custom_game"))
    main(parser.parse_args().tiny, parser.parse_args().out)
