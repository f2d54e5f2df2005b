"""Hybrid learning (HL): supervised pretraining, then supervised + PINN losses with the growing tau-window."""

from __future__ import annotations

from hjgames_env.games import Game
from training.groundtruth.dataset import Dataset
from training.learning.losses import boundary_loss, hji_residual, reduce, supervised_losses
from training.learning.methods.common import SupervisedPoints, sample_collocation, supervised_weights, value_network, window
from training.learning.settings import HybridSettings
from training.learning.trainer import Trainer

NEEDS_DATA = True
SETTINGS = HybridSettings


def networks(game: Game, settings: HybridSettings) -> dict:
    """One value network."""
    return {"value": value_network(game, settings)}


def train(game: Game, settings: HybridSettings, trainer: Trainer, dataset: Dataset) -> None:
    """L_2 (supervised) alone for ``pretrain_iterations``, then L_1 + L_2 (paper: 'the hybrid method minimizes')."""
    network = trainer.modules["value"]
    points = SupervisedPoints(dataset, game)
    options = points.costate_options(settings)
    start = settings.pretrain_iterations
    weights = {**supervised_weights(settings), "boundary": settings.boundary_weight,
               "residual": settings.residual_weight}
    for iteration in trainer.iterations(start + settings.iterations):
        time_to_go, state, value, costate = points.sample(settings.batch_size, trainer.generator)
        terms = supervised_losses(network, time_to_go, state, value, costate if settings.costate_loss else None,
                                  **options)
        if iteration >= start:
            tau_max = window(iteration, start, settings.iterations, settings.growth_fraction, game.horizon)
            time_to_go, state = sample_collocation(game, settings.collocation_size, tau_max, trainer.generator,
                                                   settings.collocation_domain)
            terms["residual"] = reduce(hji_residual(game, network, time_to_go, state), "l1")
            terms["boundary"] = boundary_loss(game, network, state, settings.boundary_norm)
        trainer.step(terms, weights)
