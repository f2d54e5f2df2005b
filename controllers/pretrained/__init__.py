"""Checkpoints trained by ``hjgames train`` and shipped as package data.

File names: ``<game>_<type1>_<type2>_<method>.pt`` (intersection) or ``<game>_<method>.pt``; each file's
metadata names the command, seed, data and training time that produced it.

>>> from controllers.pretrained import path
>>> path("intersection", types=("a", "na"), method="hl")
"""

from __future__ import annotations

import pathlib

from hjgames_env.games import GAMES, parameter_names

FOLDER = pathlib.Path(__file__).resolve().parent


def file_name(game: str, types: tuple[str, str] | None = None, method: str = "hl") -> str:
    """The shipped file name of (game, types, method)."""
    middle = f"_{types[0]}_{types[1]}" if types else ""
    return f"{game}{middle}_{method}.pt"


def available() -> list[str]:
    """Names of every shipped checkpoint."""
    return sorted(p.name for p in FOLDER.glob("*.pt"))


def path(game, types=None, method: str = "hl") -> pathlib.Path:
    """Path of the shipped checkpoint for ``game`` (a name or game object), ``types`` and ``method``."""
    name = game if isinstance(game, str) else game.name
    if types is None and not isinstance(game, str):
        types = getattr(game, "types", None)
    if isinstance(types, str):
        types = tuple(types.split(","))
    if types is None and name in GAMES and "types" in parameter_names(name):
        raise ValueError(f"the {name} checkpoints are per type pair: pass types=('a', 'a') or similar")
    candidate = FOLDER / file_name(name, tuple(types) if types else None, method)
    if not candidate.is_file():
        shipped = ", ".join(available()) or "none"
        raise FileNotFoundError(f"no shipped checkpoint {candidate.name} for game={name!r}, types={types!r}, "
                                f"method={method!r}; shipped: {shipped}")
    return candidate
