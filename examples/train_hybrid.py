"""Hybrid learning on the intersection in about a minute: BVP data -> HL training -> closed-loop evaluation.

    python examples/train_hybrid.py          # writes runs/example_hybrid/

A tiny budget (40 trajectories, ~1 minute of training) to show the steps; `hjgames pipeline` is the full story and
`controllers.pretrained` ships properly trained checkpoints.
"""

import dataclasses
import pathlib

import torch

from controllers.policy import ValuePolicy
from hjgames_env.games import make_game
from training.groundtruth.dataset import Dataset
from training.cli import main as hjgames
from training.experiments.evaluation import evaluate
from training.learning.methods import fit
from training.learning.settings import HybridSettings


def main() -> None:
    torch.set_num_threads(1)
    out = pathlib.Path("runs/example_hybrid")
    game = make_game("intersection", types=("a", "a"))

    # 1. Ground truth: open-loop Nash equilibria from initial states in X_GT (Pontryagin BVPs).
    hjgames(["data", "--game", "intersection", "--types", "a,a", "--n", "40", "--domain", "gt", "--seed", "0",
             "--out", str(out / "train")])
    hjgames(["data", "--game", "intersection", "--types", "a,a", "--n", "20", "--domain", "gt", "--seed", "1",
             "--out", str(out / "test")])

    # 2. Hybrid learning: supervised pretraining, then supervised + HJI residual with a growing time window.
    settings = dataclasses.replace(HybridSettings.preset("intersection"), pretrain_iterations=1000, iterations=500)
    trainer = fit(game, "hl", settings, out / "hl.pt", Dataset.load(out / "train"), seed=0, minutes=1.0)
    print(f"trained {trainer.iteration} iterations in {trainer.elapsed:.0f} s; last losses {trainer.last_terms}")

    # 3. Both players act from the value network; score against the BVP test set.
    metrics = evaluate(ValuePolicy.load(out / "hl.pt", game=game), Dataset.load(out / "test")).metrics
    print({key: metrics[key] for key in ("collision_rate", "value_mae", "control_mae", "n_states")})


if __name__ == "__main__":  # the BVP data step spawns worker processes, which re-import this file
    main()
