"""Checks of a game's parameters, called from each game's ``__post_init__`` (finite numbers, physical signs)."""

from __future__ import annotations

import dataclasses
import math
from numbers import Real


def _numbers(value) -> list:
    """Every entry of a parameter (tuples flattened)."""
    if isinstance(value, (tuple, list)):
        return [number for item in value for number in _numbers(item)]
    return [value]


def check_parameters(game, positive: tuple[str, ...] = (), nonnegative: tuple[str, ...] = ()) -> None:
    """ValueError unless every numeric field of ``game`` is finite and real, ``positive`` fields and the horizon > 0,
    ``nonnegative`` fields >= 0, and ``control_low < control_high`` with one bound per control name."""
    for field in dataclasses.fields(game):
        value = getattr(game, field.name)
        if all(isinstance(item, str) for item in _numbers(field.default)):  # a named option such as types
            continue
        for number in _numbers(value):
            if isinstance(number, bool) or not isinstance(number, Real) or not math.isfinite(number):
                raise ValueError(f"{game.name}: {field.name} must be finite real numbers, got {value!r}")
    for name in ("horizon", *positive):
        if not all(number > 0 for number in _numbers(getattr(game, name))):
            raise ValueError(f"{game.name}: {name} must be positive, got {getattr(game, name)!r}")
    for name in nonnegative:
        if not all(number >= 0 for number in _numbers(getattr(game, name))):
            raise ValueError(f"{game.name}: {name} must be >= 0, got {getattr(game, name)!r}")
    low, high, names = game.control_low, game.control_high, game.control_names
    if len(low) != len(names) or len(high) != len(names):
        raise ValueError(f"{game.name}: control_low and control_high need one bound per control {names}, "
                         f"got {low!r} and {high!r}")
    if not all(lo < hi for lo, hi in zip(low, high)):
        raise ValueError(f"{game.name}: control_low must be below control_high, got {low!r} and {high!r}")
