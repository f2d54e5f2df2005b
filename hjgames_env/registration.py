"""Gymnasium registration of the single-agent views: ``gymnasium.make("hjgames/Intersection-v0", ...)``.

>>> import gymnasium, hjgames_env.registration
>>> env = gymnasium.make("hjgames/Intersection-v0", opponent="idle", types=("a", "na"))

Keyword arguments of ``gymnasium.make`` go to :class:`hjgames_env.single_agent.SingleAgentEnv`.
"""

from __future__ import annotations

import gymnasium

NAMESPACE = "hjgames"
ENTRY_POINT = "hjgames_env.single_agent:SingleAgentEnv"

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
            # The env truncates itself at the horizon, so no TimeLimit wrapper (max_episode_steps=None).
            gymnasium.register(id=env_id, entry_point=ENTRY_POINT, kwargs={"game": game})
    return list(ENV_IDS)


register_envs()

__all__ = ["ENV_IDS", "NAMESPACE", "register_envs"]
