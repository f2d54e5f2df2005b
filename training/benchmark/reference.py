"""A reference set: the equilibria of a BVP test set reduced to what scoring needs, no trajectories.

Per test state: the initial state x0, both players' equilibrium costs V_i(0, x0), the equilibrium's collision and
converged flags and its interaction class (``game.interaction_class`` of the selected equilibrium's path; -1 where
the BVP did not converge or the game declares no classes). :meth:`ReferenceSet.dataset` gives it back as a
one-point :class:`~training.groundtruth.dataset.Dataset`, so it is scored by the evaluation's own code.
"""

from __future__ import annotations

import dataclasses
import io

import numpy as np

from hjgames_env.games import Game, control_dim, state_dim
from training.groundtruth.dataset import Dataset
from training.runtime.atomic import reproducible_npz

#: The arrays of a reference set's file, in order.
ARRAYS = ("x0", "equilibrium_cost", "collision", "converged", "interaction_class")


@dataclasses.dataclass(frozen=True, eq=False)
class ReferenceSet:
    """N test states of ``game`` drawn from its ``domain`` box, with their selected equilibria's outcomes."""

    game: Game
    domain: str  # the sampling box the states were drawn from ("gt", "xp")
    x0: np.ndarray  # (N, n) initial states
    equilibrium_cost: np.ndarray  # (N, 2) V_i(0, x0), NaN where not converged
    collision: np.ndarray  # (N,) bool: the equilibrium enters the collision set
    converged: np.ndarray  # (N,) bool: the BVP converged
    interaction_class: np.ndarray  # (N,) int: index into game.interaction_classes, -1 where none

    def __post_init__(self) -> None:
        count, n = len(self.x0), state_dim(self.game)
        shapes = {"x0": (count, n), "equilibrium_cost": (count, 2), "collision": (count,), "converged": (count,),
                  "interaction_class": (count,)}
        wrong = {name: np.shape(getattr(self, name)) for name, shape in shapes.items()
                 if np.shape(getattr(self, name)) != shape}
        if wrong:
            raise ValueError(f"a reference set of {count} {self.game.name} states needs the shapes {shapes}, "
                             f"got {wrong}")

    def __len__(self) -> int:
        return len(self.x0)

    @property
    def class_names(self) -> tuple[str, ...]:
        """The game's interaction classes (empty where it declares none)."""
        return tuple(getattr(self.game, "interaction_classes", ()))

    @property
    def collision_free(self) -> np.ndarray:
        """``(N,)`` bool: converged equilibria outside the collision set (the states the collision rate counts)."""
        return self.converged & ~self.collision

    @classmethod
    def from_dataset(cls, dataset: Dataset, game: Game, domain: str) -> "ReferenceSet":
        """The reference set of a BVP test set; classes from the selected trajectories ``x (N, K, n)``."""
        converged = np.asarray(dataset.converged, dtype=bool)
        classes = np.full(len(dataset), -1, dtype=np.int64)
        if getattr(game, "interaction_classes", None):
            for row in np.flatnonzero(converged):
                classes[row] = int(game.interaction_class(np.asarray(dataset.t[row]), np.asarray(dataset.x[row])))
        cost = np.where(converged[:, None], np.asarray(dataset.value, dtype=np.float64)[:, 0, :], np.nan)
        return cls(game, domain, np.asarray(dataset.x0, dtype=np.float64), cost,
                   np.asarray(dataset.collision, dtype=bool), converged, classes)

    def take(self, rows) -> "ReferenceSet":
        """The states ``rows`` (a slice, a boolean mask or indices)."""
        return dataclasses.replace(self, **{name: getattr(self, name)[rows] for name in ARRAYS})

    def dataset(self) -> Dataset:
        """A one-point dataset (t = 0, x = x0, value = the equilibrium costs; costates and controls NaN)."""
        count, n, m = len(self), state_dim(self.game), control_dim(self.game)
        return Dataset(t=np.zeros((count, 1)), x=self.x0[:, None], value=self.equilibrium_cost[:, None],
                       costate=np.full((count, 1, 2, n), np.nan), control=np.full((count, 1, 2, m), np.nan),
                       collision=self.collision, converged=self.converged, x0=self.x0,
                       metadata={"kind": "reference_set", "domain": self.domain})

    def to_bytes(self) -> bytes:
        """The arrays as reproducible compressed ``.npz`` bytes (equal sets give equal bytes)."""
        return reproducible_npz({name: getattr(self, name) for name in ARRAYS})

    @classmethod
    def from_bytes(cls, content: bytes, game: Game, domain: str) -> "ReferenceSet":
        """Inverse of :meth:`to_bytes`."""
        with np.load(io.BytesIO(content), allow_pickle=False) as archive:
            missing = [name for name in ARRAYS if name not in archive.files]
            if missing:
                raise ValueError(f"a reference set file needs the arrays {missing} (has {archive.files})")
            return cls(game, domain, **{name: archive[name] for name in ARRAYS})
