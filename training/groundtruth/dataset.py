"""A BVP ground-truth dataset: N equilibrium trajectories on a K-point time grid, as one frozen dataclass.

>>> dataset = Dataset.load("data/intersection_a_a_test")      # verified shards (training.groundtruth.data)
>>> dataset.collision_free().swapped()                          # the (a,a) equilibria seen from the swapped game

Every array's first axis is the state (N). Beside the required arrays, ``extras`` carries optional named per-state
arrays (first axis N, any trailing shape, e.g. per-class equilibria ``(N, C, K, ...)``): :meth:`Dataset.take`,
:meth:`Dataset.concatenate` and :meth:`Dataset.swapped` handle them along the first axis, and
:meth:`Dataset.load` keeps every array of the shards that is not a required or optional field. The players'
exchange of an extra follows its name's last word (:data:`PLAYER_SWAPS`): ``branch_value`` is swapped as a
``value``, ``branch_converged`` is kept as it is; an extra named otherwise cannot be swapped. Per-class extras
(named ``branch_*``, class axis 1) and the ``interaction_class`` labels are also re-indexed by the game's
``swapped_classes`` (who passes first, or on which side, flips when the players trade places).
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Callable, Mapping

import numpy as np

REQUIRED = ("t", "x", "value", "costate", "control", "collision", "converged", "x0")
OPTIONAL = ("index", "reason", "guesses_tried", "seconds", "cpu_seconds")


def _kept(array: np.ndarray) -> np.ndarray:
    return array


def _state(array: np.ndarray) -> np.ndarray:
    """swap_players on the last axis: x = (x_1, x_2) -> (x_2, x_1), ``(..., n)``."""
    half = array.shape[-1] // 2
    return np.concatenate([array[..., half:], array[..., :half]], axis=-1)


def _per_player(array: np.ndarray) -> np.ndarray:
    """(V_1, V_2) -> (V_2, V_1) on the last axis, ``(..., 2)``."""
    return array[..., ::-1].copy()


def _per_player_vector(array: np.ndarray) -> np.ndarray:
    """(u_1, u_2) -> (u_2, u_1) on the player axis, ``(..., 2, m)``."""
    return array[..., ::-1, :].copy()


def _per_player_costate(array: np.ndarray) -> np.ndarray:
    """lambda'_i = swap_players(lambda_{1-i}), ``(..., 2, n)``."""
    return _state(array[..., ::-1, :])


#: How exchanging the players maps an array holding a quantity (by the field's name); extras by their last word.
PLAYER_SWAPS: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "t": _kept, "x": _state, "x0": _state, "value": _per_player, "costate": _per_player_costate,
    "control": _per_player_vector, "collision": _kept, "converged": _kept, "index": _kept, "reason": _kept,
    "guesses_tried": _kept, "seconds": _kept, "cpu_seconds": _kept,
}


CLASS_PREFIX = "branch_"  # extras (N, C, ...) with one entry per interaction class on axis 1
CLASS_LABELS = "interaction_class"  # the extra (N,) of class indices (-1: none)


def _player_swap(name: str) -> Callable[[np.ndarray], np.ndarray]:
    """The exchange rule of an array named ``name``: its own, else that of its last underscore-separated word."""
    rule = PLAYER_SWAPS.get(name) or PLAYER_SWAPS.get(name.rsplit("_", 1)[-1])
    if rule is None:
        raise ValueError(f"the extra array {name!r} cannot be swapped: name it after the quantity it holds, ending "
                         f"in one of {sorted(PLAYER_SWAPS)}")
    return rule


@dataclasses.dataclass(frozen=True, eq=False)
class Dataset:
    """Equilibrium trajectories of N initial states ``x0`` on K times (n states, m controls per player)."""

    t: np.ndarray  # (N, K) times of each trajectory's grid
    x: np.ndarray  # (N, K, n) states
    value: np.ndarray  # (N, K, 2) cost-to-go (V_1, V_2)
    costate: np.ndarray  # (N, K, 2, n) (dV_1/dx, dV_2/dx)
    control: np.ndarray  # (N, K, 2, m) equilibrium controls
    collision: np.ndarray  # (N,) bool: the equilibrium enters the collision set (1 ms grid)
    converged: np.ndarray  # (N,) bool: the BVP converged (a failed row is NaN-filled)
    x0: np.ndarray  # (N, n) initial states
    metadata: Mapping = dataclasses.field(default_factory=dict)  # the manifest's (training.groundtruth.data)
    index: np.ndarray | None = None  # (N,) each state's position in the full dataset; None: 0 .. N-1
    reason: np.ndarray | None = None  # (N,) str: why a state failed (empty when converged)
    guesses_tried: np.ndarray | None = None  # (N,) BVP solves per state
    seconds: np.ndarray | None = None  # (N,) solver seconds per state (wall)
    cpu_seconds: np.ndarray | None = None  # (N,) solver CPU seconds per state (None in older datasets)
    extras: Mapping[str, np.ndarray] = dataclasses.field(default_factory=dict)  # optional (N, ...) arrays

    def __post_init__(self) -> None:
        if self.index is None:
            object.__setattr__(self, "index", np.arange(len(self.x0)))
        clashing = sorted(set(self.extras) & {field.name for field in dataclasses.fields(self)})
        if clashing:
            raise ValueError(f"extras may not take the names of fields: {clashing}")
        count = len(self.x0)
        wrong = {name: np.shape(array) for name, array in self.per_state().items() if len(array) != count}
        if wrong:
            raise ValueError(f"every per-state array needs {count} rows (as x0), got the shapes {wrong}")

    def __len__(self) -> int:
        return len(self.x0)

    def per_state(self) -> dict[str, np.ndarray]:
        """Every per-state array present (first axis N), by name: required, optional, then extras."""
        present = {name: getattr(self, name) for name in REQUIRED + OPTIONAL if getattr(self, name) is not None}
        return {**present, **self.extras}

    @classmethod
    def from_arrays(cls, arrays: Mapping[str, np.ndarray], metadata: Mapping | None = None) -> "Dataset":
        """A dataset of named per-state arrays: the fields by name, every other array into ``extras``."""
        missing = [name for name in REQUIRED if name not in arrays]
        if missing:
            raise ValueError(f"a dataset needs the arrays {missing} (has {sorted(arrays)})")
        fields = {name: np.asarray(arrays[name]) for name in REQUIRED + OPTIONAL if name in arrays}
        extras = {name: np.asarray(array) for name, array in arrays.items() if name not in fields}
        return cls(**fields, metadata=dict(metadata or {}), extras=extras)

    @classmethod
    def load(cls, path: str | os.PathLike, allow_partial: bool = False) -> "Dataset":
        """The verified shards of the dataset folder ``path`` (:func:`training.groundtruth.data.read_shards`)."""
        from training.groundtruth.data import read_shards

        arrays, metadata = read_shards(path, allow_partial)
        return cls.from_arrays(arrays, metadata)

    def _replaced(self, arrays: Mapping[str, np.ndarray], metadata: Mapping) -> "Dataset":
        """A dataset of the same optional fields with new per-state arrays and metadata."""
        fields = {name: arrays.get(name) for name in REQUIRED + OPTIONAL}
        extras = {name: arrays[name] for name in self.extras}
        return Dataset(**fields, metadata=metadata, extras=extras)

    def take(self, rows) -> "Dataset":
        """The states ``rows`` (a slice, a boolean mask ``(N,)`` or indices) of every per-state array."""
        return self._replaced({name: array[rows] for name, array in self.per_state().items()}, self.metadata)

    def annotated(self, **entries) -> "Dataset":
        """The same arrays with ``entries`` added to the metadata."""
        return dataclasses.replace(self, metadata={**self.metadata, **entries})

    def first(self, count: int) -> "Dataset":
        """The first ``count`` states in dataset order (``index`` 0 .. count-1) of a possibly partial dataset."""
        if len(self) < count or not np.array_equal(self.index[:count], np.arange(count)):
            raise ValueError(f"the dataset does not yet hold its first {count} trajectories ({len(self)} present)")
        return self.take(slice(0, count)).annotated(trajectories_used=count)

    def collision_free(self) -> "Dataset":
        """Only the states whose equilibrium stays outside the collision set (``collision`` False)."""
        colliding = np.asarray(self.collision, dtype=bool)
        return self.take(~colliding).annotated(collision_free_only=True,
                                               trajectories_dropped_colliding=int(colliding.sum()))

    def swapped(self) -> "Dataset":
        """The same equilibria seen from the swapped game, exact since V'_i(x') = V_{1-i}(x).

        x' = swap(x); V'_i = V_{1-i}; lambda'_i = swap(lambda_{1-i}); u'_i = u_{1-i}; extras by
        :data:`PLAYER_SWAPS`, per-class extras and class labels re-indexed by the game's ``swapped_classes``. The
        metadata's game is swapped and ``swapped_players`` recorded.
        """
        from hjgames_env.games import game_from_parameters, game_parameters

        per_state = self.per_state()
        arrays = {name: _player_swap(name)(np.asarray(array)) for name, array in per_state.items()
                  if name != CLASS_LABELS}
        if CLASS_LABELS in per_state or any(name.startswith(CLASS_PREFIX) for name in per_state):
            moved = self._swapped_classes()  # class k -> moved[k]
            for name in arrays:
                if name.startswith(CLASS_PREFIX):
                    arrays[name] = arrays[name][:, np.argsort(moved)]
            if CLASS_LABELS in per_state:
                labels = np.asarray(per_state[CLASS_LABELS])
                arrays[CLASS_LABELS] = np.where(labels >= 0, moved[np.maximum(labels, 0)], labels)
        metadata = dict(self.metadata)
        if "game" in metadata:
            metadata["game"] = game_parameters(game_from_parameters(metadata["game"]).swapped())
        metadata["swapped_players"] = True
        return self._replaced(arrays, metadata)

    def _swapped_classes(self) -> np.ndarray:
        """The game's ``swapped_classes`` (C,) int, from the metadata's game; raises where it cannot be known."""
        from hjgames_env.games import game_from_parameters

        if "game" not in self.metadata:
            raise ValueError("swapping per-class arrays needs the dataset's game in its metadata (to re-index the "
                             "interaction classes)")
        game = game_from_parameters(self.metadata["game"])
        moved = getattr(game, "swapped_classes", None)
        if moved is None:
            raise ValueError(f"{game.name} declares no swapped_classes: its per-class arrays cannot be swapped")
        return np.asarray(moved)

    @staticmethod
    def concatenate(datasets: list["Dataset"]) -> "Dataset":
        """One dataset from several of the same game and time grid (trajectories in order).

        ``index`` is offset by the earlier parts' counts (so a partial last part keeps its gaps); ``metadata`` is the
        first's, with the total count and every part's metadata under ``parts``; an optional array or extra is kept
        where every part has it. Raises if the games or time grids differ. A single dataset is returned as it is.
        """
        from hjgames_env.games import canonical_parameters

        if not datasets:
            raise ValueError("no datasets to concatenate")
        if len(datasets) == 1:
            return datasets[0]
        first = datasets[0]
        for other in datasets[1:]:
            games = [dataset.metadata.get("game") for dataset in (first, other)]
            if None not in games and canonical_parameters(games[0]) != canonical_parameters(games[1]):
                raise ValueError(f"cannot concatenate datasets of different games: {games[0]} and {games[1]}")
            if other.t.shape[1:] != first.t.shape[1:] or not np.allclose(other.t[0], first.t[0]):
                raise ValueError("cannot concatenate datasets on different time grids (time_step or horizon differ)")
        names = [name for name in first.per_state() if all(name in other.per_state() for other in datasets)]
        arrays = {name: np.concatenate([dataset.per_state()[name] for dataset in datasets]) for name in names}
        counts = [dataset.metadata.get("count", len(dataset)) for dataset in datasets]
        offsets = np.cumsum([0] + counts[:-1])
        arrays["index"] = np.concatenate([dataset.index + offset for dataset, offset in zip(datasets, offsets)])
        metadata = {**first.metadata, "count": int(offsets[-1] + counts[-1]),
                    "parts": [dataset.metadata for dataset in datasets]}
        extras = {name: arrays[name] for name in first.extras if name in arrays}
        fields = {name: arrays.get(name) for name in REQUIRED + OPTIONAL}
        return Dataset(**fields, metadata=metadata, extras=extras)
