"""The paper's four games, each declared once, and the functions shared by all of them.

>>> from hjgames_env.games import make_game
>>> game = make_game("intersection", types=("a", "na"))
"""

from __future__ import annotations

from .core import (
    Array,
    Box,
    Game,
    Step,
    both,
    clip_control,
    collided,
    control_dim,
    control_hamiltonian,
    hamiltonian,
    held_margin,
    namespace,
    norm,
    per_player,
    per_player_reach,
    running_cost,
    sigmoid,
    split_players,
    stack_last,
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
from .separation import separation_collision_margin, separation_constraint, separation_penalty
from .two_drones import TwoDrones
from .vehicles import both_players

GAMES: dict[str, type] = {
    Intersection.name: Intersection,
    NarrowRoad.name: NarrowRoad,
    LaneChange.name: LaneChange,
    TwoDrones.name: TwoDrones,
}


def register_game(game_class: type) -> type:
    """Make ``game_class`` (a frozen dataclass following :class:`Game`) known by its ``name`` to :func:`make_game`,
    datasets, checkpoints and the envs; returns it, so it can decorate the class. Registering it again is a no-op."""
    import dataclasses

    if not (isinstance(game_class, type) and dataclasses.is_dataclass(game_class)):
        raise ValueError(f"a game is a frozen dataclass, got {game_class!r}")
    name = getattr(game_class, "name", None)
    if not isinstance(name, str) or not name:
        raise ValueError(f"{game_class.__name__} needs a class attribute name (a non-empty string)")
    known = GAMES.get(name)
    if known is not None and known.__qualname__ != game_class.__qualname__:
        raise ValueError(f"a game called {name!r} is registered already ({known.__qualname__})")
    GAMES[name] = game_class
    return game_class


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
    "AGENTS", "GAMES", "STATE_MARGIN", "TYPE_FACTORS", "TYPE_PAIRS", "Array", "Box", "Game", "Intersection",
    "LaneChange", "NarrowRoad", "SolverPreset", "Step", "TwoDrones", "both", "both_players", "canonical_parameters",
    "clip_control", "collided", "control_dim", "domain_hull", "ego_observations", "ego_permutation",
    "game_from_parameters", "game_parameters", "control_hamiltonian", "hamiltonian", "make_game", "namespace", "norm",
    "outside_bounds_message", "parameter_names", "per_player", "per_player_reach", "register_game", "running_cost",
    "sample_states", "separation_collision_margin", "separation_constraint", "separation_penalty", "sigmoid",
    "solver_preset", "split_players", "stack_last", "state_bounds", "state_dim", "step", "swap_players",
]
