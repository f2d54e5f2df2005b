"""PettingZoo parallel environments for two-player general-sum differential games with state constraints.

>>> from hjgames_env import intersection_v0
>>> env = intersection_v0.parallel_env(types=("a", "na"))
"""

from . import games, intersection_v0, lane_change_v0, narrow_road_v0, two_drones_v0
from . import registration  # noqa: F401  (registers hjgames/<Game>-v0 with Gymnasium)
from .env import GameEnv
from .games import AGENTS, GAMES, make_game
from .simulator import BatchedSimulator, Rollout, rollout
from .vector import GameVectorEnv

__version__ = "0.1.0"

#: game name -> its versioned env module
ENVS = {"intersection": intersection_v0, "narrow_road": narrow_road_v0, "lane_change": lane_change_v0,
        "two_drones": two_drones_v0}

__all__ = [
    "AGENTS", "ENVS", "GAMES", "BatchedSimulator", "GameEnv", "GameVectorEnv", "Rollout", "games",
    "intersection_v0", "lane_change_v0", "make_game", "narrow_road_v0", "rollout", "two_drones_v0", "__version__",
]
