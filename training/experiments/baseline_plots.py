"""Learning curves of RL baseline runs: rolling episode cost and collision fraction against timesteps."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np


def read_curve(path: str | os.PathLike) -> np.ndarray:
    """Rows (timesteps, wall_s, episode_cost, collided) of a run's curve.csv, ``(E, 4)``."""
    return np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2).reshape(-1, 4)


def rolling_mean(values: np.ndarray, window: int) -> np.ndarray:
    """Mean over the last ``window`` entries (fewer at the start): ``(E,) -> (E,)``."""
    cumulative = np.concatenate([[0.0], np.cumsum(values)])
    ends = np.arange(1, len(values) + 1)
    starts = np.maximum(ends - window, 0)
    return (cumulative[ends] - cumulative[starts]) / (ends - starts)


def plot_curves(runs: dict, path: str | os.PathLike, window: int = 100, title: str | None = None) -> Path:
    """Two panels (mean episode cost, log scale; collision fraction) over ``window`` episodes; saves ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, (cost_axis, collision_axis) = plt.subplots(1, 2, figsize=(10, 3.8))
    for name, csv in runs.items():
        curve = read_curve(csv)
        if not len(curve):
            continue
        cost_axis.plot(curve[:, 0], rolling_mean(curve[:, 2], window), label=name)
        collision_axis.plot(curve[:, 0], rolling_mean(curve[:, 3], window), label=name)
    cost_axis.set(xlabel="timesteps (agent transitions)", ylabel=f"episode cost, mean of last {window}",
                  yscale="log", title="cost per player episode")
    collision_axis.set(xlabel="timesteps (agent transitions)", ylabel="collided", ylim=(-0.02, 1.02),
                       title=f"collision fraction, last {window} episodes")
    cost_axis.legend(fontsize=8)
    for axis in (cost_axis, collision_axis):
        axis.ticklabel_format(axis="x", style="sci", scilimits=(3, 3))
    if title:
        figure.suptitle(title)
    figure.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return path
