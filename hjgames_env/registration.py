"""Gymnasium registration of the single-agent views: ``gymnasium.make("hjgames/Intersection-v0", ...)``.

>>> import gymnasium, hjgames_env.registration
>>> env = gymnasium.make("hjgames/Intersection-v0", opponent="idle", types=("a", "na"))

Keyword arguments of ``gymnasium.make`` go to :class:`hjgames_env.single_agent.SingleAgentEnv`. Each spec's
``max_episode_steps`` is the game's horizon in steps of the default dt, where the env truncates itself; with
another ``dt`` or ``horizon`` pass ``max_episode_steps`` to ``gymnasium.make`` too (or -1 for no TimeLimit).
"""

from __future__ import annotations

import inspect

import gymnasium

from .env import GameEnv, steps_to_horizon
from .games import make_game

NAMESPACE = "hjgames"
ENTRY_POINT = "hjgames_env.single_agent:SingleAgentEnv"

#: The env's default control period, which the registered max_episode_steps count in.
DEFAULT_DT = inspect.signature(GameEnv).parameters["dt"].default

#: Gymnasium id -> game name
ENV_IDS = {
    f"{NAMESPACE}/Intersection-v0": "intersection",
    f"{NAMESPACE}/NarrowRoad-v0": "narrow_road",
    f"{NAMESPACE}/LaneChange-v0": "lane_change",
    f"{NAMESPACE}/TwoDrones-v0": "two_drones",
}


def register_envs() -> list[str]:
    """Register every single-agent view with Gymnasium (idempotent); returns the ids."""
    for env_id, game in ENV_IDS.items():
        if env_id not in gymnasium.registry:
            steps = steps_to_horizon(make_game(game).horizon, DEFAULT_DT)
            gymnasium.register(id=env_id, entry_point=ENTRY_POINT, kwargs={"game": game}, max_episode_steps=steps)
    return list(ENV_IDS)


register_envs()

__all__ = ["ENV_IDS", "NAMESPACE", "register_envs"]
