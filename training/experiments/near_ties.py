"""Where a policy's closed-loop intersection collisions are: by the players' arrival-time gap at the collision box.

    python -m training.experiments.near_ties CHECKPOINT TEST_SET [CHECKPOINT ...]
    python -m training.experiments.near_ties --states OUT.npy [--types na,na --count 1000 --gap 0.05 --seed 2]

For each collision-free BVP test state, gap = |t_1 - t_2| with t_i = (box entry - d_i) / v_i the constant-speed
time to the aggressive box. Near gap 0 the two mirror equilibria (who passes first) cost nearly the same and the
lowest-cost one switches sharply: the value networks must resolve that switch. Prints the collision rate, the
share of colliding states whose order of passage differs from the BVP's, and collisions per gap band.
``--states`` writes ``count`` X_GT states with a gap under ``gap`` (the first of 20 x count seeded uniform draws that
qualify), for ``hjgames data --states`` (extra training data near the ties).
"""

from __future__ import annotations

import os
import sys

import numpy as np

from controllers import ValuePolicy
from training.experiments.evaluation import evaluate
from training.groundtruth.dataset import Dataset

BANDS = (0.0, 0.005, 0.01, 0.02, 0.05, np.inf)


def exit_order(game, x: np.ndarray) -> np.ndarray:
    """1 where player 2 leaves the aggressive box first along ``x (B, K, 4)``, else 0."""
    past = x[..., [0, 2]] > game.box_edges(1.0)[1]
    first = np.where(past.any(1), past.argmax(1), x.shape[1])
    return (first[:, 1] < first[:, 0]).astype(int)


def arrival_times(game, x0: np.ndarray) -> np.ndarray:
    """Constant-speed times t_i = (box entry - d_i) / v_i to the aggressive box: ``(B, 4) -> (B, 2)``."""
    return (game.box_edges(1.0)[0] - x0[:, [0, 2]]) / x0[:, [1, 3]]


def arrival_gap(game, x0: np.ndarray) -> np.ndarray:
    """|t_1 - t_2| of the constant-speed times to the aggressive box entry: ``(B, 4) -> (B,)``."""
    times = arrival_times(game, x0)
    return np.abs(times[:, 0] - times[:, 1])


def near_tie_states(game, count: int, gap: float, seed: int) -> np.ndarray:
    """The first ``count`` of 20 x ``count`` seeded uniform X_GT states whose arrival gap is under ``gap``: (count, 4)."""
    from hjgames_env.games import sample_states

    states = sample_states(game, "gt", 20 * count, np.random.default_rng(seed))
    near = states[arrival_gap(game, states) < gap][:count]
    if len(near) < count:
        raise ValueError(f"only {len(near)} of {20 * count} draws have a gap under {gap} s; raise gap")
    return near


def report(checkpoint: str, test: Dataset) -> str:
    """Collision rate of ``checkpoint`` on ``test``, orders of passage against the BVP's, collisions per gap band."""
    policy = ValuePolicy.load(checkpoint)
    evaluation = evaluate(policy, test)
    game = policy.game
    x0 = np.asarray(test.x0)[evaluation.used]
    free = ~evaluation.bvp_collision
    hit = evaluation.rollout.collision & free
    differs = exit_order(game, np.asarray(test.x)[evaluation.used]) != exit_order(game, evaluation.rollout.states)
    gap = arrival_gap(game, x0)
    lines = [f"{checkpoint}: collision rate {100 * hit.sum() / free.sum():.2f} % ({hit.sum()} of {free.sum()}); "
             f"order of passage differs from the BVP's on {100 * differs[hit].mean() if hit.any() else 0:.0f} % "
             f"of the colliding states, {100 * differs[free & ~hit].mean():.0f} % of the others"]
    for low, high in zip(BANDS, BANDS[1:]):
        band = free & (gap >= low) & (gap < high)
        lines.append(f"  gap [{low:.3f}, {high:.3f}) s: {band.sum()} states, {(band & hit).sum()} collide")
    return "\n".join(lines)


def main() -> None:
    """The command line of the module docstring."""
    if len(sys.argv) > 1 and sys.argv[1] == "--states":
        import argparse

        from hjgames_env.games import make_game

        parser = argparse.ArgumentParser(description="X_GT states near the arrival tie")
        parser.add_argument("--states", required=True)
        parser.add_argument("--types", default="na,na")
        parser.add_argument("--count", type=int, default=1000)
        parser.add_argument("--gap", type=float, default=0.05)
        parser.add_argument("--seed", type=int, default=2)
        args = parser.parse_args()
        game = make_game("intersection", types=tuple(args.types.split(",")))
        states = near_tie_states(game, args.count, args.gap, args.seed)
        partial = f"{args.states}.partial.npy"
        np.save(partial, states)
        os.replace(partial, args.states)  # atomic: a reader sees all the states or none
        return
    if len(sys.argv) < 3:
        raise SystemExit(__doc__)
    test = Dataset.load(sys.argv[2])
    for checkpoint in [sys.argv[1], *sys.argv[3:]]:
        print(report(checkpoint, test))


if __name__ == "__main__":
    main()
