"""Finite state bounds of a game: the hull of its sampling boxes widened by a documented margin.

The env's observation spaces and its validity check of reset states both read :func:`state_bounds`, so the
bounds are declared once per game (by its ``domains``). States the dynamics carry outside the bounds under
sustained extreme controls are still simulated; their observations then lie outside the declared space.
"""

from __future__ import annotations

import numpy as np

from .core import Box, Game

#: Widening of the hull of a game's sampling boxes, in units of the hull's width, on each side. Five widths hold
#: every state the intersection reaches within its horizon, and the unicycles' and drones' states under uniformly
#: random controls (tests/test_env_spaces.py); sustained extreme turns can still leave them.
STATE_MARGIN = 5.0


def domain_hull(game: Game) -> Box:
    """Smallest box holding every sampling box of ``game.domains``."""
    boxes = list(game.domains.values())
    low = np.min([box.low for box in boxes], axis=0)
    high = np.max([box.high for box in boxes], axis=0)
    return Box(tuple(low.tolist()), tuple(high.tolist()))


def state_bounds(game: Game, margin: float = STATE_MARGIN) -> Box:
    """The sampling boxes' hull widened by ``margin`` of its width w per side: [low - margin w, high + margin w]."""
    hull = domain_hull(game)
    low, high = np.asarray(hull.low), np.asarray(hull.high)
    width = high - low
    return Box(tuple((low - margin * width).tolist()), tuple((high + margin * width).tolist()))


def outside_bounds_message(game: Game, state: np.ndarray) -> str | None:
    """None if ``state (n,)`` lies in :func:`state_bounds`, else which coordinates leave it and by how much."""
    bounds = state_bounds(game)
    low, high = np.asarray(bounds.low), np.asarray(bounds.high)
    outside = np.flatnonzero((state < low) | (state > high))
    if outside.size == 0:
        return None
    names = [f"{name}{player + 1}" for player in range(2) for name in game.player_state_names]
    parts = [f"{names[i]} = {state[i]:.6g} not in [{low[i]:.6g}, {high[i]:.6g}]" for i in outside]
    return "; ".join(parts)
