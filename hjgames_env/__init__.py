"""PettingZoo parallel environments for two-player general-sum differential games with state constraints."""

from . import games
from .games import GAMES, make_game

__version__ = "0.1.0"

__all__ = ["GAMES", "games", "make_game", "__version__"]
