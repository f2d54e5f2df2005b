"""Learner units shared by every view of a game: observation and action maps, finite spaces, the reward scale.

Observation of player i: ego-first ``[time_to_go, own state, other state]`` (physical units) or, with ``normalize``,
its affine image under the game's ``hj`` box (time to go: 2 tau / T - 1), so states in the sampling boxes map
into [-1, 1]; with ``indicator`` a player flag (-1 player_0, +1 player_1) is appended in either unit.
The observation space is the image of [0, T] x :func:`~hjgames_env.games.state_bounds` (the hull of the
sampling boxes widened by ``STATE_MARGIN`` of its width on each side and by the game's reach within the horizon),
one Box for both players.
Action: physical controls in the game's bounds or, with ``normalize``, [-1, 1] mapped affinely onto them.
"""

from __future__ import annotations

import dataclasses
import functools

import gymnasium
import numpy as np

from .games import Game, ego_permutation, state_bounds, state_dim

#: Default reward scale of normalised views: reward = -0.01 cost, so a collision (b = 1e4 per second) costs
#: about 2 per 20 ms step instead of 200.
REWARD_SCALE = 0.01

#: Player flag values (player_0, player_1) appended to observations when ``indicator`` is on.
FLAGS = (-1.0, 1.0)


def default_reward_scale(normalize: bool) -> float:
    """REWARD_SCALE in normalised units, 1 (reward = -cost) in physical units."""
    return REWARD_SCALE if normalize else 1.0


def check_flag(name: str, value, allow_none: bool = False) -> bool | None:
    """``value`` as a bool; ValueError unless it is a bool (or None where allowed)."""
    if value is None and allow_none:
        return None
    if not isinstance(value, (bool, np.bool_)):
        allowed = "True, False or None" if allow_none else "True or False"
        raise ValueError(f"{name} must be {allowed}, got {value!r}")
    return bool(value)


def real_array(value, what: str) -> np.ndarray:
    """``value`` as a float64 array; ValueError for strings, bytes, bools, datetimes, complex or objects."""
    array = None
    if type(value) is np.ndarray:
        array = value
    elif not isinstance(value, (str, bytes)):
        try:
            array = np.asarray(value)
        except (TypeError, ValueError):
            array = None
    if array is None or array.dtype.kind not in "iuf":
        kind = type(value).__name__ if array is None else f"{array.dtype} array"
        raise ValueError(f"{what} must be a real numeric array (ints or floats), got {kind}: {value!r}")
    return array.astype(np.float64, copy=False)


@dataclasses.dataclass(frozen=True)
class Scaling:
    """Maps between physical and learner units (see the module docstring) and the spaces they define."""

    game: Game
    indicator: bool = False  # append a player flag (-1 player_0, +1 player_1) to the observation
    normalize: bool = True  # observations by the hj box, actions in [-1, 1]

    @property
    def observation_size(self) -> int:
        return 1 + state_dim(self.game) + int(self.indicator)

    @functools.cached_property
    def _observation_affines(self) -> tuple[np.ndarray, np.ndarray]:
        """(centers, half widths) ``(2, 1 + n)``: row i is player i's ego-first observation's affine map."""
        box = self.game.domains["hj"]
        center = np.concatenate([[0.5 * self.game.horizon], box.center])
        half = np.concatenate([[0.5 * self.game.horizon], box.half_width])
        permutations = ego_permutation(self.game)
        return (np.stack([center[permutation] for permutation in permutations]),
                np.stack([half[permutation] for permutation in permutations]))

    def _observation_affine(self, agent_index: int) -> tuple[np.ndarray, np.ndarray]:
        """(center, half width) of player ``agent_index``'s ego-first observation ``(1 + n,)``."""
        centers, halves = self._observation_affines
        return centers[agent_index], halves[agent_index]

    def observation(self, observation: np.ndarray, agent_index: int) -> np.ndarray:
        """Ego-first physical observation ``(..., 1 + n)`` -> output units ``(..., 1 + n [+ 1])`` float32."""
        values = np.asarray(observation, dtype=np.float64)
        if self.normalize:
            center, half = self._observation_affine(agent_index)
            values = (values - center) / half
        if self.indicator:
            flag = np.full(values.shape[:-1] + (1,), FLAGS[agent_index])
            values = np.concatenate([values, flag], axis=-1)
        return values.astype(np.float32)

    def observations(self, observations: np.ndarray) -> np.ndarray:
        """Both players' physical observations ``(..., 2, 1 + n)`` -> output units ``(..., 2, size)`` float32:
        :meth:`observation` of row i as player i."""
        values = np.asarray(observations, dtype=np.float64)
        output = np.empty(values.shape[:-1] + (self.observation_size,), dtype=np.float32)
        if self.normalize:
            centers, halves = self._observation_affines
            values = (values - centers) / halves
        output[..., : values.shape[-1]] = values
        if self.indicator:
            output[..., -1] = FLAGS
        return output

    def physical_observation(self, observation: np.ndarray, agent_index: int) -> np.ndarray:
        """Inverse of :meth:`observation`: ``(..., 1 + n [+ 1])`` -> ego-first physical ``(..., 1 + n)`` float64."""
        values = np.asarray(observation, dtype=np.float64)
        if values.shape[-1] != self.observation_size:
            raise ValueError(f"observations of {self.game.name} in these units have {self.observation_size} "
                             f"entries, got shape {values.shape}")
        values = values[..., : 1 + state_dim(self.game)]
        if self.normalize:
            center, half = self._observation_affine(agent_index)
            values = values * half + center
        return values

    def agent_indices(self, observations: np.ndarray, default: int = 0) -> np.ndarray:
        """Player index of each observation ``(..., size) -> (...)``: read off the flag, else ``default``."""
        observations = np.asarray(observations)
        if not self.indicator:
            return np.full(observations.shape[:-1], default, dtype=int)
        flag = observations[..., -1]
        if not np.all(np.isin(flag, FLAGS)):
            raise ValueError(f"the player flag (last entry) must be -1 (player_0) or +1 (player_1), got {flag}")
        return (flag > 0).astype(int)

    def observation_space(self) -> gymnasium.spaces.Box:
        """One Box for both players: the image of [0, T] x state_bounds, the flag in [-1, 1]."""
        bounds = state_bounds(self.game)
        corners = [np.concatenate([[edge], np.asarray(side)]) for edge, side in
                   ((0.0, bounds.low), (self.game.horizon, bounds.high))]
        images = np.stack([self.observation(corner[permutation], index)
                           for index, permutation in enumerate(ego_permutation(self.game)) for corner in corners])
        low, high = images.min(0), images.max(0)
        return gymnasium.spaces.Box(low.astype(np.float32), high.astype(np.float32), dtype=np.float32)

    def action_space(self) -> gymnasium.spaces.Box:
        """[-1, 1]^m with ``normalize``, else the game's control box."""
        if self.normalize:
            return gymnasium.spaces.Box(-1.0, 1.0, (len(self.game.control_names),), dtype=np.float32)
        low = np.asarray(self.game.control_low, dtype=np.float32)
        return gymnasium.spaces.Box(low, np.asarray(self.game.control_high, dtype=np.float32), dtype=np.float32)

    def action(self, unit_action: np.ndarray) -> np.ndarray:
        """Learner action in [-1, 1] ``(..., m)`` -> physical control, low + (a + 1) (high - low) / 2 (clipped)."""
        low, high = np.asarray(self.game.control_low), np.asarray(self.game.control_high)
        unit = np.clip(np.asarray(unit_action, dtype=np.float64), -1.0, 1.0)
        return low + 0.5 * (unit + 1.0) * (high - low)

    def unit_action(self, control: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`action` on the control box ``(..., m)``."""
        low, high = np.asarray(self.game.control_low), np.asarray(self.game.control_high)
        return 2.0 * (np.asarray(control, dtype=np.float64) - low) / (high - low) - 1.0

    def control(self, action: np.ndarray) -> np.ndarray:
        """An action in this view's units ``(..., m)`` -> physical control (:meth:`action` when normalised)."""
        return self.action(action) if self.normalize else np.asarray(action, dtype=np.float64)


__all__ = ["FLAGS", "REWARD_SCALE", "Scaling", "check_flag", "default_reward_scale", "real_array"]
