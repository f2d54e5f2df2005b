"""The two players' names and their ego-first view of a joint state, shared by every env, policy and controller."""

from __future__ import annotations

import functools

import numpy as np

from .core import Array, Game, namespace

#: PettingZoo agent names, in player order (players 1 and 2 of the paper's math).
AGENTS = ("player_0", "player_1")


@functools.lru_cache(maxsize=16)
def _permutation(player_dim: int) -> np.ndarray:
    own = np.arange(1, 1 + player_dim)
    return np.stack([np.concatenate([[0], own, own + player_dim]), np.concatenate([[0], own + player_dim, own])])


def ego_permutation(game: Game) -> np.ndarray:
    """Index ``(2, 1 + n)`` into ``[time_to_go, x]`` giving each player's ego-first observation."""
    return _permutation(len(game.player_state_names)).copy()


def ego_observations(time_to_go: Array, state: Array, dtype=None) -> Array:
    """Both players' ego-first observations [tau, own block, other block]: ``(...), (..., n) -> (..., 2, 1 + n)``.

    ``dtype`` (numpy or torch, default the state's) is the observations' type; numpy or torch as ``state``.
    """
    xp = namespace(state)
    shape = tuple(state.shape[:-1]) + (state.shape[-1] + 1,)
    if xp is np:
        extended = np.empty(shape, dtype=state.dtype if dtype is None else dtype)
    else:
        extended = xp.empty(shape, dtype=state.dtype if dtype is None else dtype, device=state.device)
    extended[..., 0] = time_to_go
    extended[..., 1:] = state
    return extended[..., _permutation(state.shape[-1] // 2)]
