"""Argparse types for counts, sizes and steps: a value outside its range is an error naming the range."""

from __future__ import annotations

import argparse
import math
from typing import Callable


def _number(kind: type, low: float, inclusive: bool) -> Callable[[str], float]:
    bound = f">= {low:g}" if inclusive else f"> {low:g}"
    noun = "an integer" if kind is int else "a number"

    def parse(text: str):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {noun} {bound}, got {text!r}") from None
        if not math.isfinite(value) or value < low or (value == low and not inclusive):
            raise argparse.ArgumentTypeError(f"expected {noun} {bound}, got {text}")
        return value

    parse.__name__ = f"{kind.__name__} {bound}"  # argparse names the type in its messages
    return parse


#: integers >= 1 (counts, sizes, workers, steps)
positive_int = _number(int, 1, True)
#: integers >= 0 (seeds, offsets)
non_negative_int = _number(int, 0, True)
#: finite numbers > 0 (time steps, spacings, budgets)
positive_float = _number(float, 0.0, False)
#: finite numbers >= 0 (weights, smoothing)
non_negative_float = _number(float, 0.0, True)


def probability(text: str) -> float:
    """A number in [0, 1]."""
    value = non_negative_float(text)
    if value > 1:
        raise argparse.ArgumentTypeError(f"expected a number in [0, 1], got {text}")
    return value


def game_with_types(name: str, types: str | None = None):
    """The game ``name`` with its player types from ``"a,na"`` text (None: its default); ValueError for a game whose
    players have no types."""
    from hjgames_env.games import make_game, parameter_names

    if types is None:
        return make_game(name)
    if "types" not in parameter_names(name):
        raise ValueError(f"--types applies to games with player types, not {name}")
    return make_game(name, types=tuple(part.strip() for part in types.split(",")))
