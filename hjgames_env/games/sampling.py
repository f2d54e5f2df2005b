"""Seeded draws of initial joint states from a game's sampling boxes."""

from __future__ import annotations

import numpy as np

from .core import Game


def sample_states(game: Game, domain: str, count: int, rng: np.random.Generator | int | None = None,
                  method: str = "uniform") -> np.ndarray:
    """``count`` joint states ``(count, n)`` drawn from ``game.domains[domain]``, uniformly or by Latin hypercube."""
    if domain not in game.domains:
        raise ValueError(f"game {game.name!r} has no domain {domain!r}; choose one of {sorted(game.domains)}")
    box = game.domains[domain]
    rng = np.random.default_rng(rng)
    low, high = np.asarray(box.low), np.asarray(box.high)
    if method == "uniform":
        unit = rng.random((count, box.dim))
    elif method == "lhs":
        from scipy.stats import qmc

        unit = qmc.LatinHypercube(d=box.dim, seed=rng).random(count)
    else:
        raise ValueError(f"unknown sampling method {method!r}; choose 'uniform' or 'lhs'")
    return low + unit * (high - low)
