"""A solved DP grid as a value function: multilinear values and costates at any (time-to-go, state); npz I/O."""

from __future__ import annotations

import json
import os
import tempfile

import numpy as np

from hjgames_env.games import game_from_parameters


def atomic_save_npz(path: str, **arrays) -> None:
    """np.savez to a temporary file in the same folder, then rename over ``path`` (never a half-written file)."""
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    handle, temporary = tempfile.mkstemp(dir=folder, suffix=".npz.tmp")
    try:
        with os.fdopen(handle, "wb") as stream:
            np.savez(stream, **arrays)
        os.replace(temporary, path)
    except BaseException:
        if os.path.exists(temporary):
            os.remove(temporary)
        raise


class DPValue:
    """V_i(tau, x) from value grids ``(K, 2, N1, M1, N2, M2)`` at times-to-go ``times (K,)`` on ``axes``.

    Values are multilinear in x and linear in tau; costates are the multilinear interpolants of the grid's
    central differences (one-sided at the edges). States outside the grid are clamped onto its box.
    """

    def __init__(self, game, axes, times: np.ndarray, grids: np.ndarray, metadata: dict | None = None):
        self.game = game
        self.axes = tuple(np.asarray(a, dtype=np.float64) for a in axes)
        self.times = np.asarray(times, dtype=np.float64)
        self.grids = np.asarray(grids)
        self.metadata = dict(metadata or {})
        expected = (len(self.times), 2) + tuple(len(a) for a in self.axes)
        if self.grids.shape != expected:
            raise ValueError(f"grids have shape {self.grids.shape}, expected {expected}")
        if np.any(np.diff(self.times) <= 0):
            raise ValueError("snapshot times must increase")

    def value_grid(self, time_to_go: float) -> np.ndarray:
        """Both values on the grid at ``time_to_go`` (linear in tau between snapshots): ``(2, N1, M1, N2, M2)``."""
        k, weight = self._bracket(np.array([time_to_go]))
        return (1 - weight[0]) * self.grids[k[0]] + weight[0] * self.grids[k[0] + 1]

    def value_and_costate(self, time_to_go: np.ndarray, state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(values (B, 2), costate (B, 2, 4)) at ``time_to_go (B,)``, ``state (B, 4)``; float64."""
        time_to_go = np.asarray(time_to_go, dtype=np.float64).reshape(-1)
        state = np.asarray(state, dtype=np.float64)
        if state.ndim != 2 or state.shape[1] != 4 or state.shape[0] != time_to_go.shape[0]:
            raise ValueError(f"need time_to_go (B,) and state (B, 4), got {time_to_go.shape} and {state.shape}")
        k, weight = self._bracket(time_to_go)
        low_value, low_costate = self._spatial(k, state)
        high_value, high_costate = self._spatial(k + 1, state)
        values = (1 - weight)[:, None] * low_value + weight[:, None] * high_value
        costate = (1 - weight)[:, None, None] * low_costate + weight[:, None, None] * high_costate
        return values, costate

    def _bracket(self, time_to_go: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if len(self.times) == 1:
            raise ValueError("a single snapshot cannot be interpolated in time")
        tau = np.clip(time_to_go, self.times[0], self.times[-1])
        k = np.clip(np.searchsorted(self.times, tau, side="right") - 1, 0, len(self.times) - 2)
        weight = (tau - self.times[k]) / (self.times[k + 1] - self.times[k])
        return k, weight

    def _spatial(self, snapshot: np.ndarray, state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Multilinear value and costate from the 4^4 node block around each state (B queries)."""
        count = state.shape[0]
        index, fraction, spacing = [], [], []
        for a, axis in enumerate(self.axes):
            h = axis[1] - axis[0]
            q = np.clip((state[:, a] - axis[0]) / h, 0.0, len(axis) - 1.0)
            base = np.clip(np.floor(q).astype(int), 0, len(axis) - 2)
            fraction.append(q - base)
            index.append(np.clip(base[:, None] + np.arange(-1, 3), 0, len(axis) - 1))  # (B, 4)
            spacing.append(h)
        shaped = [index[a].reshape((count,) + tuple(4 if b == a else 1 for b in range(4))) for a in range(4)]
        blocks = np.stack(
            [self.grids[snapshot.reshape(-1, 1, 1, 1, 1), i, shaped[0], shaped[1], shaped[2], shaped[3]]
             for i in range(2)], axis=1).astype(np.float64)  # (B, 2, 4, 4, 4, 4)
        weights = [np.stack([1 - f, f], axis=1) for f in fraction]  # (B, 2) per axis
        corner = np.einsum("bi,bj,bk,bl->bijkl", *weights)  # (B, 2, 2, 2, 2)
        inner = blocks[:, :, 1:3, 1:3, 1:3, 1:3]
        values = np.einsum("bpijkl,bijkl->bp", inner, corner)
        costate = np.empty((count, 2, 4))
        for a in range(4):
            upper = np.take(blocks, [2, 3], axis=2 + a)
            lower = np.take(blocks, [0, 1], axis=2 + a)
            gap = (np.take(index[a], [2, 3], axis=1) - np.take(index[a], [0, 1], axis=1)) * spacing[a]  # (B, 2)
            gap = gap.reshape((count, 1) + tuple(2 if b == a else 1 for b in range(4)))
            central = (upper - lower) / gap
            others = [slice(1, 3) if b != a else slice(None) for b in range(4)]
            central = central[(slice(None), slice(None), *others)]
            costate[:, :, a] = np.einsum("bpijkl,bijkl->bp", central, corner)
        return values, costate

    def save(self, path: str) -> None:
        """Write the grids, axes, times and metadata (game parameters included) atomically to ``path`` (npz)."""
        arrays = {f"axis{a}": axis for a, axis in enumerate(self.axes)}
        atomic_save_npz(path, times=self.times, grids=self.grids, metadata=json.dumps(self.metadata), **arrays)

    @classmethod
    def load(cls, path: str, game=None) -> "DPValue":
        """Read a grid saved by :meth:`save`; ``game`` (optional) must match the saved game parameters."""
        with np.load(path) as saved:
            metadata = json.loads(str(saved["metadata"]))
            stored = game_from_parameters(metadata["game"])
            if game is not None and game != stored:
                raise ValueError(f"{path} was solved for {stored}, not {game}")
            axes = [saved[f"axis{a}"] for a in range(4)]
            return cls(stored if game is None else game, axes, saved["times"], saved["grids"], metadata)
