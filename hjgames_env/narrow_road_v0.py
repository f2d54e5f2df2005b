"""Narrow road (paper case 2): two unicycle cars meet head-on and must pass each other.

=====================  ==========================================================================
Agents                 ``player_0``, ``player_1`` (drives the other way, in a frame mirrored along the road)
Joint state            ``(px1, py1, psi1, v1, px2, py2, psi2, v2)`` [m, m, rad, m/s], each in its own frame
Observation (float32)  ``[time_to_go, own (px, py, psi, v), other (px, py, psi, v)]``
Action (float32)       ``[acceleration, turn_rate]`` in ``[-5, 10] x [-1, 1]`` (clipped)
State space            Box(8,) float64: the joint physical state within ``state_bounds(game)``
=====================  ==========================================================================

**Dynamics.** px' = v cos psi, py' = v sin psi, psi' = omega, v' = a; player 2's global position is
(R - px2, py2), R = 70 m. Zero-order hold over ``dt`` with RK4 (:func:`hjgames_env.games.step`).

**Reward** of player i over a step: ``-int (a_i^2 + 100 omega_i^2 + b S(gamma (1.5 - s))) dt``,
s = ||(R - px2 - px1, py2 - py1)||, b = 1e4, gamma = 5; at the horizon also
``-(-mu px_i + (v_i - 18)^2 + (py_i - 3)^2)``.

**Episode end.** Both together: ``truncated`` at T = 3 s or after ``max_cycles``; ``terminated`` when
s < 1.5 m on a step's sample points and ``terminate_on_collision``.

**Infos**: as in :mod:`hjgames_env.intersection_v0`.

**Arguments.** ``dt=0.02``, ``horizon`` (3 s), ``init_domain`` ``"gt"`` or ``"hj"``,
``terminate_on_collision=False``, ``max_cycles`` (at most the horizon's steps),
``normalize=False`` (True: observations and actions in learner units, reward scale 0.01;
:mod:`hjgames_env.scaling`); ``indicator`` (player flag; default on in asymmetric games); ``reward_scale``;
``render_mode``, game parameters (``threshold``, ...).

**Version history.** v0: first release; finite observation bounds, reset infos with the step keys,
``normalize`` and ``indicator``.
"""

from .env import versioned_constructors

ParallelEnv, parallel_env, env, raw_env = versioned_constructors("narrow_road", __name__)
