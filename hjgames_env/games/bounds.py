"""Finite state bounds of a game: the hull of its sampling boxes widened by a margin and by the game's reach.

The env's observation spaces and its validity check of reset states both read :func:`state_bounds`, so the
bounds are declared once per game (by its ``domains`` and its ``reach``). A game's ``reach(box) -> Box`` bounds
every state its dynamics reach within the horizon from ``box`` under admissible controls (the four games declare
it from their vehicles' reach, :mod:`.vehicles`), so every episode started in a sampling box stays in the bounds.
A game without ``reach`` (a custom game) gets the widened hull alone, which its dynamics may leave.
"""

from __future__ import annotations

import numpy as np

from .core import Box, Game

#: Widening of the hull of a game's sampling boxes, in units of the hull's width, on each side: room for reset
#: states beyond the sampling boxes, and the bounds of a game that declares no ``reach``.
STATE_MARGIN = 5.0
#: Relative padding of a game's reach in the bounds: a simulated state at a reach's exact extreme (full thrust held
#: from a corner) carries the integrator's rounding.
ROUNDING = 1e-9


def domain_hull(game: Game) -> Box:
    """Smallest box holding every sampling box of ``game.domains``."""
    boxes = list(game.domains.values())
    low = np.min([box.low for box in boxes], axis=0)
    high = np.max([box.high for box in boxes], axis=0)
    return Box(tuple(low.tolist()), tuple(high.tolist()))


def state_bounds(game: Game, margin: float = STATE_MARGIN) -> Box:
    """The sampling boxes' hull H widened by ``margin`` of its width w per side, joined with the game's reach from H:
    [min(low - margin w, reach low), max(high + margin w, reach high)] (the widened hull alone without ``reach``);
    the reach is padded by ROUNDING relative to its size, since simulated states attain its exact extremes."""
    hull = domain_hull(game)
    low, high = np.asarray(hull.low), np.asarray(hull.high)
    width = high - low
    low, high = low - margin * width, high + margin * width
    reach = getattr(game, "reach", None)
    if reach is not None:
        reached = reach(hull)
        reached_low, reached_high = np.asarray(reached.low), np.asarray(reached.high)
        low = np.minimum(low, reached_low - ROUNDING * np.maximum(1.0, np.abs(reached_low)))
        high = np.maximum(high, reached_high + ROUNDING * np.maximum(1.0, np.abs(reached_high)))
    return Box(tuple(low.tolist()), tuple(high.tolist()))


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
