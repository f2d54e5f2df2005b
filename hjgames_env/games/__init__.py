"""The paper's four games, each declared once, and the functions shared by all of them.

>>> from hjgames_env.games import make_game
>>> game = make_game("intersection", types=("a", "na"))
"""

from __future__ import annotations

from .core import (
    Box,
    Game,
    Step,
    both,
    clip_control,
    collided,
    control_dim,
    hamiltonian,
    namespace,
    running_cost,
    sigmoid,
    split_players,
    state_dim,
    step,
    swap_players,
)
from .bounds import STATE_MARGIN, domain_hull, outside_bounds_message, state_bounds
from .intersection import TYPE_FACTORS, TYPE_PAIRS, Intersection
from .lane_change import LaneChange
from .narrow_road import NarrowRoad
from .players import AGENTS, ego_observations, ego_permutation
from .presets import SolverPreset, solver_preset
from .sampling import sample_states
from .two_drones import TwoDrones

GAMES: dict[str, type] = {
    Intersection.name: Intersection,
    NarrowRoad.name: NarrowRoad,
    LaneChange.name: LaneChange,
    TwoDrones.name: TwoDrones,
}


def make_game(name: str, **parameters) -> Game:
    """The game called ``name`` (one of :data:`GAMES`) with its default parameters overridden by ``parameters``."""
    if name not in GAMES:
        raise ValueError(f"unknown game {name!r}; choose one of {sorted(GAMES)}")
    try:
        return GAMES[name](**parameters)
    except TypeError as error:
        raise ValueError(f"bad parameters for game {name!r}: {error}") from None


def parameter_names(name: str) -> tuple[str, ...]:
    """The parameters the game called ``name`` accepts (``"types"`` where its players have types)."""
    import dataclasses

    if name not in GAMES:
        raise ValueError(f"unknown game {name!r}; choose one of {sorted(GAMES)}")
    return tuple(field.name for field in dataclasses.fields(GAMES[name]))


def game_parameters(game: Game) -> dict:
    """JSON-ready description of a game: its name and every parameter (for metadata and checkpoints)."""
    import dataclasses

    return {"name": game.name, **{f.name: _plain(getattr(game, f.name)) for f in dataclasses.fields(game)}}


def game_from_parameters(description: dict) -> Game:
    """Inverse of :func:`game_parameters`."""
    description = dict(description)
    name = description.pop("name")
    return make_game(name, **{key: _tuples(value) for key, value in description.items()})


def canonical_parameters(description: dict) -> dict:
    """A stored game description with the parameters added since it was written at their defaults."""
    return game_parameters(game_from_parameters(description))


def _plain(value):
    return [_plain(item) for item in value] if isinstance(value, (tuple, list)) else value


def _tuples(value):
    return tuple(_tuples(item) for item in value) if isinstance(value, list) else value


__all__ = [
    "AGENTS", "GAMES", "STATE_MARGIN", "TYPE_FACTORS", "TYPE_PAIRS", "Box", "Game", "Intersection", "LaneChange",
    "NarrowRoad", "SolverPreset", "Step", "TwoDrones", "both", "canonical_parameters", "clip_control", "collided",
    "control_dim", "domain_hull", "ego_observations", "ego_permutation", "game_from_parameters", "game_parameters",
    "hamiltonian", "make_game", "namespace", "outside_bounds_message", "parameter_names", "running_cost", "sample_states", "sigmoid",
    "solver_preset", "split_players", "state_bounds", "state_dim", "step", "swap_players",
]
