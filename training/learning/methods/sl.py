"""Supervised learning (SL): |V_hat - V| + C2 ||dV_hat/dx - lambda|| on BVP trajectory points."""

from __future__ import annotations

from hjgames_env.games import Game
from training.groundtruth.dataset import Dataset
from training.learning.losses import supervised_losses
from training.learning.methods.common import SupervisedPoints, supervised_weights, value_network
from training.learning.settings import SupervisedSettings
from training.learning.trainer import Trainer

NEEDS_DATA = True
SETTINGS = SupervisedSettings


def networks(game: Game, settings: SupervisedSettings) -> dict:
    """One value network."""
    return {"value": value_network(game, settings)}


def train(game: Game, settings: SupervisedSettings, trainer: Trainer, dataset: Dataset) -> None:
    """Minibatch Adam on the supervised loss for ``settings.iterations`` steps."""
    network = trainer.modules["value"]
    points = SupervisedPoints(dataset, game)
    options = points.costate_options(settings)
    weights = supervised_weights(settings)
    for _ in trainer.iterations(settings.iterations):
        time_to_go, state, value, costate = points.sample(settings.batch_size, trainer.generator)
        terms = supervised_losses(network, time_to_go, state, value, costate if settings.costate_loss else None,
                                  **options)
        trainer.step(terms, weights)
