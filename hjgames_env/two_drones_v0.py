"""Two drones (paper case 4): near-hover quadrotors on crossing paths avoid each other.

=====================  ==========================================================================
Agents                 ``player_0``, ``player_1`` (flies in a frame mirrored in x and y)
Joint state            ``(px, py, pz, vx, vy, vz)`` per drone [m, m/s], each in its own frame
Observation (float32)  ``[time_to_go, own (p, v), other (p, v)]`` (13 entries)
Action (float32)       ``[pitch, roll, thrust]`` in ``[-0.05, 0.05]^2 x [7.81, 11.81]`` (clipped)
State space            Box(12,) float64: the joint physical state within ``state_bounds(game)``
=====================  ==========================================================================

**Dynamics.** p' = v, vx' = g tan(pitch), vy' = -g tan(roll), vz' = thrust - g, g = 9.81; player 2's
global position is (5 - px2, 5 - py2, pz2). RK4 over ``dt``. A zero action is *not* hover: thrust 0 is
clipped to 7.81; hover is ``[0, 0, 9.81]``.

**Reward** of player i over a step: ``-int (100 tan^2 pitch + 100 tan^2 roll + (thrust - g)^2
+ b S(gamma (0.9 - s))) dt``, s = ||(5 - px2 - px1, 5 - py2 - py1, pz2 - pz1)||; at the horizon also
``-(-mu (px_i + py_i) + pz_i^2 + |v_i|^2)``.

**Episode end.** Both together: ``truncated`` at T = 4 s or after ``max_cycles``; ``terminated`` when
s < 0.9 m and ``terminate_on_collision``.

**Infos**: as in :mod:`hjgames_env.intersection_v0`.

**Arguments.** ``dt=0.02``, ``horizon`` (4 s), ``init_domain`` ``"gt"`` or ``"hj"``,
``terminate_on_collision=False``, ``max_cycles`` (at most the horizon's steps),
``normalize=False`` (True: observations and actions in learner units, reward scale 0.01;
:mod:`hjgames_env.scaling`); ``indicator`` (player flag; default on in asymmetric games); ``reward_scale``;
``render_mode``, game parameters (``threshold``, ...).

**Version history.** v0: first release; finite observation bounds, reset infos with the step keys,
``normalize`` and ``indicator``.
"""

from .env import versioned_constructors

ParallelEnv, parallel_env, env, raw_env = versioned_constructors("two_drones", __name__)
