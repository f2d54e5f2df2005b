"""Per-player models shared between games: the double integrator, the unicycle car and the near-hover drone.

Each function acts on one player's block: state ``(..., n/2)``, control ``(..., m)``, own costate block
``(..., n/2)`` (the part of dV_i/dx over player i's own state, the only part its control enters).
"""

from __future__ import annotations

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
