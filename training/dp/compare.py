"""The paper's DP-vs-BVP check (SV-B): values on the slice v1 = v2 = 18 m/s, t = 0, d in [15, 40]^2.

BVP values come from :func:`training.groundtruth.bvp.solve_equilibrium` (lowest-total-cost open-loop Nash equilibrium),
computed once per lattice point and cached in an npz (resumable); in a symmetric game only d1 <= d2 is solved
and the rest mirrored (V_1(d1, d2) = V_2(d2, d1)).
"""

from __future__ import annotations

import os

import numpy as np

from training.dp.value import DPValue, atomic_save_npz


def slice_states(positions: np.ndarray, speed: float) -> np.ndarray:
    """States (P, P, 4) with x[a, b] = (positions[a], speed, positions[b], speed)."""
    first, second = np.meshgrid(positions, positions, indexing="ij")
    return np.stack([first, np.full_like(first, speed), second, np.full_like(first, speed)], -1)


def bvp_slice(game, positions: np.ndarray, speed: float = 18.0, cache: str | None = None,
              progress: bool = True) -> dict[str, np.ndarray]:
    """BVP values ``value (P, P, 2)``, ``converged``, ``collision`` (P, P) on the slice lattice; cached."""
    from tqdm import tqdm

    from training.groundtruth.bvp import solve_equilibrium

    count = len(positions)
    result = {"positions": np.asarray(positions, float), "value": np.full((count, count, 2), np.nan),
              "converged": np.zeros((count, count), bool), "collision": np.zeros((count, count), bool),
              "done": np.zeros((count, count), bool)}
    if cache and os.path.exists(cache):
        with np.load(cache) as saved:
            if np.array_equal(saved["positions"], result["positions"]):
                result = {key: saved[key].copy() for key in result}
    states = slice_states(positions, speed)
    todo = [(a, b) for a in range(count) for b in range(count)
            if not result["done"][a, b] and (not game.symmetric or a <= b)]
    for k, (a, b) in enumerate(tqdm(todo, disable=not progress, desc="BVP slice")):
        equilibrium = solve_equilibrium(game, states[a, b])
        pairs = [(a, b, False)] + ([(b, a, True)] if game.symmetric else [])
        for row, column, mirrored in pairs:
            result["done"][row, column] = True
            result["converged"][row, column] = equilibrium.converged
            if equilibrium.converged:
                value = equilibrium.value0
                result["value"][row, column] = value[::-1] if mirrored else value
                result["collision"][row, column] = equilibrium.collision
        if cache and (k % 5 == 4 or k == len(todo) - 1):
            atomic_save_npz(cache, **result)
    return result


def dp_slice(value: DPValue, positions: np.ndarray, speed: float = 18.0) -> np.ndarray:
    """DP values at t = 0 on the slice lattice: ``(P, P, 2)``."""
    states = slice_states(positions, speed).reshape(-1, 4)
    values, _ = value.value_and_costate(np.full(len(states), value.game.horizon), states)
    return values.reshape(len(positions), len(positions), 2)


def differences(dp: np.ndarray, bvp: dict[str, np.ndarray]) -> dict[str, float]:
    """Mean and max |V_BVP - V_DP| over converged lattice points, all of them and those whose BVP equilibrium
    is collision-free and stays clear of the diagonal tie d1 = d2 (where the symmetric DP cannot pick a side)."""
    error = np.abs(bvp["value"] - dp)  # (P, P, 2)
    positions = bvp["positions"]
    off_diagonal = np.abs(positions[:, None] - positions[None, :]) > 1e-9
    masks = {"all": bvp["converged"], "collision_free": bvp["converged"] & ~bvp["collision"],
             "collision_free_off_diagonal": bvp["converged"] & ~bvp["collision"] & off_diagonal}
    summary = {}
    for name, mask in masks.items():
        chosen = error[mask]
        summary[f"mean_{name}"] = float(chosen.mean()) if chosen.size else float("nan")
        summary[f"max_{name}"] = float(chosen.max()) if chosen.size else float("nan")
        summary[f"points_{name}"] = int(mask.sum())
    return summary


def heat_maps(path: str, positions: np.ndarray, bvp: np.ndarray, grids: list[tuple[str, np.ndarray]],
              player: int = 0) -> None:
    """Row 1: player ``player``'s BVP value and each DP value ``(P, P, 2)`` over (d1, d2), one colour scale;
    row 2: |V_BVP - V_DP| per grid, one colour scale."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    columns = len(grids) + 1
    figure, axes = plt.subplots(2, columns, figsize=(3.3 * columns, 6.2), squeeze=False)
    extent = (positions[0], positions[-1], positions[0], positions[-1])
    top = max([np.nanmax(bvp[:, :, player])] + [np.nanmax(values[:, :, player]) for _, values in grids])
    errors = [np.abs(bvp[:, :, player] - values[:, :, player]) for _, values in grids]
    worst = max(np.nanmax(error) for error in errors)

    def draw(axis, image, title, vmax, cmap):
        shown = axis.imshow(image, origin="lower", extent=extent, aspect="equal", cmap=cmap, vmin=0, vmax=vmax)
        axis.set_xlabel("d2 (m)")
        if axis in (axes[0, 0], axes[1, 1]):  # the leftmost panel of each row
            axis.set_ylabel("d1 (m)")
        axis.set_title(title, fontsize=9)
        return shown

    shown = draw(axes[0, 0], bvp[:, :, player], f"BVP $V_{player + 1}$", top, "viridis")
    for column, ((label, values), error) in enumerate(zip(grids, errors), start=1):
        draw(axes[0, column], values[:, :, player], f"DP $V_{player + 1}$, {label}", top, "viridis")
        difference = draw(axes[1, column], error, f"|BVP - DP|, {label}", worst, "magma")
    figure.colorbar(shown, ax=list(axes[0]), fraction=0.02)
    figure.colorbar(difference, ax=list(axes[1]), fraction=0.02)
    axes[1, 0].axis("off")
    axes[1, 0].text(0.5, 0.5, f"slice v1 = v2 = 18 m/s, t = 0\nBVP lattice {positions[1] - positions[0]:g} m",
                    ha="center", va="center", transform=axes[1, 0].transAxes, fontsize=9)
    figure.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(figure)
