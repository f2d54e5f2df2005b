"""Per-player models shared between games: the double integrator, the unicycle car and the near-hover drone.

Each function acts on one player's block: state ``(..., n/2)``, control ``(..., m)``, own costate block
``(..., n/2)`` (the part of dV_i/dx over player i's own state, the only part its control enters).
"""

from __future__ import annotations

import numpy as np

from .core import Array, namespace, stack_last

GRAVITY = 9.81


def double_integrator_dynamics(state: Array, control: Array) -> Array:
    """(d, v), (a,) -> (v, a)."""
    return namespace(state).concatenate([state[..., 1:2], control[..., 0:1]], axis=-1)


def acceleration_effort(control: Array) -> Array:
    """a^2: ``(..., 1) -> (...)``."""
    return control[..., 0] ** 2


def acceleration_control(own_costate: Array, low: float, high: float) -> Array:
    """argmin_a a^2 + p_v a = clip(-p_v / 2, low, high): ``(..., 2) -> (..., 1)``."""
    return namespace(own_costate).clip(-0.5 * own_costate[..., 1:2], low, high)


def unicycle_dynamics(state: Array, control: Array) -> Array:
    """(px, py, psi, v), (a, omega) -> (v cos psi, v sin psi, omega, a)."""
    xp = namespace(state)
    heading, speed = state[..., 2], state[..., 3]
    return stack_last([speed * xp.cos(heading), speed * xp.sin(heading), control[..., 1], control[..., 0]])


def unicycle_effort(control: Array, turn_weight: float) -> Array:
    """a^2 + k omega^2: ``(..., 2) -> (...)``."""
    return control[..., 0] ** 2 + turn_weight * control[..., 1] ** 2


def unicycle_control(own_costate: Array, turn_weight: float, low: tuple, high: tuple) -> Array:
    """argmin a^2 + k omega^2 + p_v a + p_psi omega = (clip(-p_v/2), clip(-p_psi/(2k))): ``(..., 4) -> (..., 2)``."""
    xp = namespace(own_costate)
    acceleration = xp.clip(-0.5 * own_costate[..., 3], low[0], high[0])
    turn_rate = xp.clip(-own_costate[..., 2] / (2.0 * turn_weight), low[1], high[1])
    return stack_last([acceleration, turn_rate])


def drone_dynamics(state: Array, control: Array) -> Array:
    """(p, v), (theta, phi, thrust) -> (v, g tan theta, -g tan phi, thrust - g)."""
    xp = namespace(state)
    return namespace(state).concatenate(
        [state[..., 3:6], stack_last([GRAVITY * xp.tan(control[..., 0]), -GRAVITY * xp.tan(control[..., 1]),
                                      control[..., 2] - GRAVITY])],
        axis=-1,
    )


def drone_effort(control: Array, tilt_weight: float) -> Array:
    """k tan^2 theta + k tan^2 phi + (thrust - g)^2: ``(..., 3) -> (...)``."""
    xp = namespace(control)
    return (
        tilt_weight * xp.tan(control[..., 0]) ** 2
        + tilt_weight * xp.tan(control[..., 1]) ** 2
        + (control[..., 2] - GRAVITY) ** 2
    )


def drone_control(own_costate: Array, tilt_weight: float, low: tuple, high: tuple) -> Array:
    """argmin H: theta = atan(-g p_vx / 2k), phi = atan(g p_vy / 2k), thrust = g - p_vz / 2, each clipped.

    H is convex in tan(theta), tan(phi) and thrust, and atan is monotone, so clipping the angle is exact.
    """
    xp = namespace(own_costate)
    pitch = xp.clip(xp.atan(-GRAVITY * own_costate[..., 3] / (2.0 * tilt_weight)), low[0], high[0])
    roll = xp.clip(xp.atan(GRAVITY * own_costate[..., 4] / (2.0 * tilt_weight)), low[1], high[1])
    thrust = xp.clip(GRAVITY - 0.5 * own_costate[..., 5], low[2], high[2])
    return stack_last([pitch, roll, thrust])


def unicycle_optimal_control(game, x: Array, costate: Array) -> Array:
    """Both players' :func:`unicycle_control` with the game's ``turn_weight`` and bounds: ``-> (..., 2, 2)``."""
    return both_players(lambda p: unicycle_control(p, game.turn_weight, game.control_low, game.control_high), costate)


def drone_optimal_control(game, x: Array, costate: Array) -> Array:
    """Both players' :func:`drone_control` with the game's ``tilt_weight`` and bounds: ``-> (..., 2, 3)``."""
    return both_players(lambda p: drone_control(p, game.tilt_weight, game.control_low, game.control_high), costate)


def own_blocks(costate: Array) -> tuple[Array, Array]:
    """Costates ``(..., 2, n)`` -> (dV_1/dx_1, dV_2/dx_2), each ``(..., n/2)``."""
    half = costate.shape[-1] // 2
    return costate[..., 0, :half], costate[..., 1, half:]


def both_players(player_control, costate: Array) -> Array:
    """Stack one player's control law applied to each player's own costate block: ``-> (..., 2, m)``."""
    first, second = own_blocks(costate)
    return namespace(costate).stack([player_control(first), player_control(second)], axis=-2)


def integrator_reach(position: tuple, velocity: tuple, acceleration: tuple, horizon: float) -> tuple[tuple, tuple]:
    """Bounds over t in [0, T] of p(t) = p + v t + int_0^t (t - s) a(s) ds and v(t) = v + int_0^t a(s) ds.

    p, v and each a(s) lie in intervals, given as ``(low, high)`` pairs of numpy arrays (batched, broadcast). The
    integral's kernel t - s is nonnegative, so the lowest p(t) is the constant lowest acceleration's,
    p + v t + a t^2 / 2 at the interval's low ends, and its minimum over [0, T] lies at an end or at the vertex
    t = -v / a; likewise the highest. Returns ``((p_low, p_high), (v_low, v_high))``.
    """

    def extreme(p, v, a, pick):  # pick (np.minimum or np.maximum) over t in {0, T, clip(-v / a)} of the quadratic
        v, a = np.asarray(v, dtype=float), np.asarray(a, dtype=float)
        vertex = np.clip(np.divide(-v, a, out=np.zeros(np.broadcast(v, a).shape), where=a != 0), 0.0, horizon)
        return pick(pick(p, p + v * horizon + 0.5 * a * horizon**2), p + v * vertex + 0.5 * a * vertex**2)

    (p_low, p_high), (v_low, v_high), (a_low, a_high) = position, velocity, acceleration
    positions = extreme(p_low, v_low, a_low, np.minimum), extreme(p_high, v_high, a_high, np.maximum)
    velocities = np.minimum(v_low, v_low + a_low * horizon), np.maximum(v_high, v_high + a_high * horizon)
    return positions, velocities


def _rate_bounds(player_dynamics, state_size: int, control_low, control_high) -> tuple[np.ndarray, np.ndarray]:
    """Bounds of a player's state derivative at rest over the control box, where each derivative entry is monotone
    in one control entry (so the box's two corners bound it): ``player_dynamics`` at zero state, min and max."""
    at_low = np.asarray(player_dynamics(np.zeros(state_size), np.asarray(control_low, dtype=float)))
    at_high = np.asarray(player_dynamics(np.zeros(state_size), np.asarray(control_high, dtype=float)))
    return np.minimum(at_low, at_high), np.maximum(at_low, at_high)


def double_integrator_reach(low, high, control_low, control_high, horizon: float) -> tuple:
    """A box holding every (d, v) reached within T from [low, high] under a in [a_low, a_high]: ``(..., 2)`` bounds."""
    rate_low, rate_high = _rate_bounds(double_integrator_dynamics, 2, control_low, control_high)
    (d_low, d_high), (v_low, v_high) = integrator_reach((low[..., 0], high[..., 0]), (low[..., 1], high[..., 1]),
                                                        (rate_low[1], rate_high[1]), horizon)
    return np.stack([d_low, v_low], axis=-1), np.stack([d_high, v_high], axis=-1)


def unicycle_reach(low, high, control_low, control_high, horizon: float) -> tuple:
    """A box holding every (px, py, psi, v) reached within T from [low, high] under (a, omega) in their bounds.

    v(t) stays in the integrator's velocity bounds, so each position moves by at most max |v| T; psi moves by
    omega's bounds times T. ``(..., 4)`` bounds in and out."""
    rate_low, rate_high = _rate_bounds(unicycle_dynamics, 4, control_low, control_high)  # (0, 0, omega, a) bounds
    _, (v_low, v_high) = integrator_reach((0.0, 0.0), (low[..., 3], high[..., 3]), (rate_low[3], rate_high[3]),
                                          horizon)
    distance = np.maximum(np.abs(v_low), np.abs(v_high)) * horizon
    heading_low = np.minimum(low[..., 2], low[..., 2] + rate_low[2] * horizon)
    heading_high = np.maximum(high[..., 2], high[..., 2] + rate_high[2] * horizon)
    return (np.stack([low[..., 0] - distance, low[..., 1] - distance, heading_low, v_low], axis=-1),
            np.stack([high[..., 0] + distance, high[..., 1] + distance, heading_high, v_high], axis=-1))


def drone_reach(low, high, control_low, control_high, horizon: float) -> tuple:
    """A box holding every (p, v) reached within T from [low, high]: each axis a double integrator whose
    acceleration (g tan(theta), -g tan(phi), thrust - g) is bounded at the control box's corners. ``(..., 6)``."""
    rate_low, rate_high = _rate_bounds(drone_dynamics, 6, control_low, control_high)
    (p_low, p_high), (v_low, v_high) = integrator_reach(
        (low[..., 0:3], high[..., 0:3]), (low[..., 3:6], high[..., 3:6]), (rate_low[3:6], rate_high[3:6]), horizon)
    return np.concatenate([p_low, v_low], axis=-1), np.concatenate([p_high, v_high], axis=-1)
