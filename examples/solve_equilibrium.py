"""Solve one intersection equilibrium by Pontryagin's principle and print what every guess did.

    python examples/solve_equilibrium.py
"""

import numpy as np

from hjgames_env.games import make_game
from training.groundtruth.bvp import solve_equilibrium

game = make_game("intersection", types=("a", "a"))
x0 = np.array([18.0, 20.0, 17.0, 22.0])  # (d1, v1, d2, v2)
equilibrium = solve_equilibrium(game, x0)

for record in equilibrium.guesses:  # the screened multi-start: one guess per interaction class, then refinement
    print(f"guess {record.index:2d} u={record.control} {record.stage:7s} status={record.status} "
          f"nodes={record.nodes:4d} residual={record.max_residual:.1e} J1+J2={record.total_cost:.2f}")
print(f"converged={equilibrium.converged} in {equilibrium.seconds:.2f} s, guesses tried {equilibrium.guesses_tried}")
print("costs-to-go (J1, J2) at t=0:", np.round(equilibrium.value0, 3))
print("costates at t=0:", np.round(equilibrium.costate0, 3))
print("collision (1 ms grid):", equilibrium.collision)
trajectory = equilibrium.trajectory(0.5)
for t, x, u in zip(trajectory["t"], trajectory["x"], trajectory["control"][..., 0]):
    print(f"t={t:.1f}  d=({x[0]:6.2f}, {x[2]:6.2f})  v=({x[1]:5.2f}, {x[3]:5.2f})  u=({u[0]:5.2f}, {u[1]:5.2f})")
