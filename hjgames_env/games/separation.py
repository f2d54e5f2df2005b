"""The state constraint of games whose players must keep a distance: penalty, hard constraint, collision margin.

A separation game declares its geometry, ``separation(x) (..., n) -> (...)`` (the players' distance), and the
parameters ``threshold`` (eta), ``penalty_weight`` (b) and ``penalty_slope`` (gamma); these functions, bound as its
methods (``penalty = separation_penalty``), give both players the same constraint c(x) = eta - s(x). Their
interaction classes (the side of passage) need ``relative_position(x) (..., n) -> (..., d)`` and
``interaction_axis``.
"""

from __future__ import annotations

import numpy as np

from .core import Array, both, sigmoid


def separation_penalty(game, x: Array) -> Array:
    """b S(gamma (eta - s(x))) for both players, S the logistic function: ``(..., n) -> (..., 2)``."""
    return both(game.penalty_weight * sigmoid(game.penalty_slope * (game.threshold - game.separation(x))))


def separation_constraint(game, x: Array) -> Array:
    """c(x) = eta - s(x) for both players (c > 0 is a violation): ``(..., n) -> (..., 2)``."""
    return both(game.threshold - game.separation(x))


def separation_collision_margin(game, x: Array) -> Array:
    """s(x) - eta, negative inside the collision set: ``(..., n) -> (...)``."""
    return game.separation(x) - game.threshold


def separation_interaction_class(game, times: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Side of passage along trajectories ``(K,), (..., K, n) -> (...)`` int: 0 where component
    ``game.interaction_axis`` of the relative position (second - first, ``game.relative_position``) is >= 0 at the
    closest approach (least separation), else 1."""
    closest = np.argmin(np.asarray(game.separation(x)), axis=-1)
    relative = np.asarray(game.relative_position(x))[..., game.interaction_axis]
    return (np.take_along_axis(relative, closest[..., None], -1)[..., 0] < 0).astype(int)
