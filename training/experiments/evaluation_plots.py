"""Figures of a closed-loop evaluation (matplotlib, Agg backend): one PNG per figure."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from hjgames_env.games import Intersection

from .evaluation import Evaluation, rollout_values


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def intersection_plane(policy, evaluation: Evaluation, path: Path, limit: int = 150) -> Path:
    """Closed-loop trajectories in the (d1, d2) plane, coloured by each player's predicted value, with the box."""
    plt = _pyplot()
    from matplotlib.collections import LineCollection
    from matplotlib.patches import Rectangle

    game = policy.game
    states, values = evaluation.rollout.states[:limit], rollout_values(policy, evaluation, limit)
    collided = evaluation.rollout.collision[:limit]
    lower, upper = game.box_edges(1.0)
    figure, axes = plt.subplots(1, 2, figsize=(11, 5), constrained_layout=True)
    for player, axis in enumerate(axes):
        segments = np.stack([states[:, :-1][..., [0, 2]], states[:, 1:][..., [0, 2]]], axis=2).reshape(-1, 2, 2)
        colours = 0.5 * (values[:, :-1, player] + values[:, 1:, player]).reshape(-1)
        lines = LineCollection(segments, array=colours, cmap="viridis", linewidths=1.0)
        axis.add_collection(lines)
        for index in np.flatnonzero(collided):
            axis.plot(states[index, :, 0], states[index, :, 2], color="red", linewidth=0.5, linestyle=":",
                      alpha=0.7)
        axis.add_patch(Rectangle((lower, lower), upper - lower, upper - lower, facecolor=(0.5, 0.5, 0.5, 0.35),
                                 edgecolor="black", linewidth=1.5, zorder=5, label="collision box"))
        axis.legend(loc="upper left")
        axis.set_xlim(states[..., 0].min() - 1, states[..., 0].max() + 1)
        axis.set_ylim(states[..., 2].min() - 1, states[..., 2].max() + 1)
        axis.set_xlabel("d1 (m)")
        axis.set_ylabel("d2 (m)")
        axis.set_title(f"closed loop, colour = predicted V{player + 1} (red dotted: collided)")
        figure.colorbar(lines, ax=axis, label=f"V{player + 1} (cost)")
    figure.suptitle(f"{game.name} {getattr(game, 'types', '')}: {len(states)} closed-loop rollouts")
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return path


def separation_against_time(policy, evaluation: Evaluation, path: Path, limit: int = 150) -> Path:
    """Distance between the players against time for the closed-loop rollouts, with the collision threshold.

    Red: avoidable collisions (the BVP equilibrium from that state is collision-free; what the collision rate
    counts); grey: collisions the equilibrium has too (excluded from the rate); blue: no collision.
    """
    plt = _pyplot()
    game, rollout = policy.game, evaluation.rollout
    states, times = rollout.states[:limit], rollout.times
    distance = game.separation(states)  # (B, K + 1)
    figure, axis = plt.subplots(figsize=(7, 4.5), constrained_layout=True)
    avoidable = 0
    for index in range(len(states)):
        collided, inevitable = rollout.collision[index], evaluation.bvp_collision[index]
        avoidable += bool(collided and not inevitable)
        color = "tab:blue" if not collided else ("0.6" if inevitable else "red")
        axis.plot(times, distance[index], color=color, alpha=0.9 if color == "red" else 0.3, linewidth=0.8,
                  zorder=3 if color == "red" else 2)
    axis.axhline(game.threshold, color="black", linestyle="--", label=f"collision threshold {game.threshold} m")
    axis.plot([], [], color="red", label="avoidable collision")
    axis.plot([], [], color="0.6", label="collision the BVP equilibrium has too")
    axis.set_xlabel("t (s)")
    axis.set_ylabel("distance between players (m)")
    axis.set_title(f"{game.name}: {len(states)} closed-loop rollouts, {avoidable} avoidable collisions")
    axis.legend(fontsize=8)
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return path


#: A game class -> its figure and file name; any other game gets :func:`separation_against_time`.
FIGURES: dict[type, tuple[Callable, str]] = {Intersection: (intersection_plane, "trajectories_d1_d2.png")}


def register_figure(game_class: type, figure: Callable, file_name: str) -> None:
    """Draw ``figure(policy, evaluation, path)`` into ``file_name`` for evaluations of ``game_class``."""
    FIGURES[game_class] = (figure, file_name)


def plot(policy, evaluation: Evaluation, directory: Path) -> list[Path]:
    """The evaluation's figures for the policy's game written under ``directory``."""
    figure, file_name = FIGURES.get(type(policy.game), (separation_against_time, "distance_vs_time.png"))
    return [figure(policy, evaluation, Path(directory) / file_name)]
