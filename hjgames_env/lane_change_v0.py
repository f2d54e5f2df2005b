"""Double lane change (paper case 3): two unicycle cars driving the same way swap lanes.

=====================  ==========================================================================
Agents                 ``player_0`` (starts in the lower lane, targets py = 6 m), ``player_1`` (targets 2 m)
Joint state            ``(px1, py1, psi1, v1, px2, py2, psi2, v2)`` [m, m, rad, m/s], one common frame
Observation (float32)  ``[time_to_go, own (px, py, psi, v), other (px, py, psi, v)]``
Action (float32)       ``[acceleration, turn_rate]`` in ``[-5, 10] x [-1, 1]`` (clipped)
State space            Box(8,) float64: the joint physical state within ``state_bounds(game)``
=====================  ==========================================================================

**Dynamics.** px' = v cos psi, py' = v sin psi, psi' = omega, v' = a, RK4 over ``dt``.

**Reward** of player i over a step: ``-int (a_i^2 + 100 omega_i^2 + b S(gamma (2.5 - s))) dt``,
s = ||(px2 - px1, py2 - py1)||; at the horizon also
``-(-mu px_i + (py_i - target_i)^2 + (v_i - 18)^2 + 100 psi_i^2)``. Asymmetric (different targets).

**Episode end.** Both together: ``truncated`` at T = 4 s (200 steps) or after ``max_cycles``;
``terminated`` when s < 2.5 m and ``terminate_on_collision``.

**Infos**: as in :mod:`hjgames_env.intersection_v0`.

**Arguments.** ``dt=0.02``, ``horizon`` (4 s), ``init_domain`` ``"gt"`` or ``"hj"``,
``terminate_on_collision=False``, ``max_cycles`` (at most the horizon's steps),
``normalize=False`` (True: observations and actions in learner units, reward scale 0.01;
:mod:`hjgames_env.scaling`); ``indicator`` (player flag; default on in asymmetric games); ``reward_scale``;
``render_mode``, game parameters (``target_lanes``, ...).

**Version history.** v0: first release; finite observation bounds, reset infos with the step keys,
``normalize`` and ``indicator``.
"""

from .env import versioned_constructors

ParallelEnv, parallel_env, env, raw_env = versioned_constructors("lane_change", __name__)
