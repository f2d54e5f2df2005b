"""Learning curves of RL baseline runs: episode cost and collision fraction against timesteps or wall-clock time."""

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
    return save_figure(figure, path, dpi=110)


def save_figure(figure, path: str | os.PathLike, dpi: int) -> Path:
    """Lay ``figure`` out, write it to ``path`` (folders made) and close it."""
    import matplotlib.pyplot as plt

    figure.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=dpi)
    plt.close(figure)
    return path


def episode_means(curve: np.ndarray, x: str = "timesteps") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per logged timestep: (x, mean episode cost, collision fraction) of the episodes that ended there."""
    ends, index = np.unique(curve[:, 0], return_inverse=True)
    counts = np.bincount(index)
    column = {"timesteps": 0, "wall_s": 1}[x]
    position = np.bincount(index, curve[:, column]) / counts
    return position, np.bincount(index, curve[:, 2]) / counts, np.bincount(index, curve[:, 3]) / counts


def plot_campaign(cases: dict, path: str | os.PathLike, x: str = "timesteps") -> Path:
    """One column per case (cost on top, log scale; collision fraction below), one line per seed of every group,
    against ``x`` (``"timesteps"`` or ``"wall_s"``, shown in minutes); saves a small PNG at ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(2, len(cases), figsize=(2.9 * len(cases), 4.6), squeeze=False, sharex="col")
    colours = {}
    for column, (case, groups) in enumerate(cases.items()):
        for group in groups:
            colour = colours.setdefault(group.name, f"C{len(colours) % 10}")
            for seed, csv in enumerate(group.curves):
                curve = read_curve(csv)
                if not len(curve):
                    continue
                position, cost, collided = episode_means(curve, x)
                position = position / 60 if x == "wall_s" else position
                label = group.name if seed == 0 else None
                axes[0, column].plot(position, cost, color=colour, linewidth=0.8, label=label)
                axes[1, column].plot(position, collided, color=colour, linewidth=0.8)
        axes[0, column].set(title=case, yscale="log")
        axes[1, column].set(ylim=(-0.02, 1.02), xlabel="timesteps" if x == "timesteps" else "training wall min")
        axes[0, column].legend(fontsize=6)
    axes[0, 0].set_ylabel("episode cost")
    axes[1, 0].set_ylabel("collision fraction")
    for axis in axes.ravel():
        axis.tick_params(labelsize=7)
        if x == "timesteps":
            axis.ticklabel_format(axis="x", style="sci", scilimits=(6, 6))
    return save_figure(figure, path, dpi=72)
