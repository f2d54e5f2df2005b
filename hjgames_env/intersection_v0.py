"""Uncontrolled intersection (paper case 1): two cars on crossing roads choose their accelerations.

=====================  ==========================================================================
Agents                 ``player_0`` (drives east), ``player_1`` (drives north)
Joint state            ``(d1, v1, d2, v2)``: front-bumper distance to the start [m], speed [m/s]
Observation (float32)  ``[time_to_go, d_own, v_own, d_other, v_other]``, finite Box
Action (float32)       ``[acceleration]`` in ``[-5, 10]`` m/s^2 (out-of-range values are clipped)
State space            Box(4,) float64: the joint physical state within ``state_bounds(game)``
=====================  ==========================================================================

**Dynamics.** d_i' = v_i, v_i' = u_i, held for ``dt`` (exact RK4, :func:`hjgames_env.games.step`).

**Reward** of player i over a step: ``-int (u_i^2 + b sigma(d_i, theta_i) sigma(d_j, 1)) dt`` with
b = 1e4 and the smooth box sigma of DESIGN §4 (theta = 1 aggressive ``a``, 5 non-aggressive ``na``);
at the horizon also ``-(-mu d_i + (v_i - 18)^2)``, mu = 1e-6.

**Episode end.** Both players together: ``truncated`` at the horizon T (3 s, 150 steps at dt = 0.02) or
after ``max_cycles`` steps; ``terminated`` on a collision (both fronts in [34.25, 38.75] m at once, checked
on 9 points per step) when ``terminate_on_collision``.

**Infos** (each player): ``collision``, ``collision_margin`` (least over the step; < 0 inside),
``running_cost``, ``control_cost``, ``penalty_cost``, ``terminal_cost``, ``action`` (applied, clipped),
``state`` (joint, after the step), ``time_to_go``;
the reset infos have the same keys, zero-filled; arrays are writable copies.

**Arguments.** ``types=("a", "a")`` player types; ``dt=0.02`` control period [s]; ``horizon`` (default 3 s);
``init_domain`` ``"gt"`` (d in [15, 20], v in [18, 25]), ``"xp"`` (d in [15, 30]) or ``"hj"``;
``terminate_on_collision=False``; ``max_cycles`` (default and at most the horizon's steps);
``normalize=False`` (True: observations and actions in learner units, reward scale 0.01;
:mod:`hjgames_env.scaling`); ``indicator`` (player flag; default on in asymmetric games); ``reward_scale``;
``render_mode``
``"rgb_array"`` or ``"human"``; other game parameters (``road_length``, ``penalty_weight``, ...).
``reset(seed=..., options={"state": x0})`` starts from the physical joint state ``x0``.

**Version history.** v0: first release; finite observation bounds, reset infos with the step keys,
``normalize`` and ``indicator``.

>>> from hjgames_env import intersection_v0
>>> env = intersection_v0.parallel_env(types=("a", "na"))
>>> observations, infos = env.reset(seed=0)
"""

from .env import versioned_constructors

ParallelEnv, parallel_env, env, raw_env = versioned_constructors("intersection", __name__)
