"""Vanilla PINN with the DeepReach curriculum: boundary pretraining at tau = 0, then a tau-window growing to T."""

from __future__ import annotations

from hjgames_env.games import Game
from training.groundtruth.dataset import Dataset
from training.learning.losses import boundary_loss, hji_residual, reduce
from training.learning.methods.common import sample_collocation, sample_states, value_network, window
from training.learning.settings import PinnSettings
from training.learning.trainer import Trainer

NEEDS_DATA = False
SETTINGS = PinnSettings


def networks(game: Game, settings: PinnSettings) -> dict:
    """One value network."""
    return {"value": value_network(game, settings)}


def train(game: Game, settings: PinnSettings, trainer: Trainer, dataset: Dataset | None = None) -> None:
    """Boundary loss alone, then L1 HJI residual + C1 boundary loss on uniform samples of X_HJ x [0, window]."""
    network = trainer.modules["value"]
    start = settings.pretrain_iterations
    weights = {"boundary": settings.boundary_weight, "residual": settings.residual_weight}
    for iteration in trainer.iterations(start + settings.iterations):
        if iteration < start:
            state = sample_states(game, settings.collocation_size, trainer.generator, settings.collocation_domain)
            trainer.step({"boundary": boundary_loss(game, network, state, settings.boundary_norm)}, weights)
            continue
        tau_max = window(iteration, start, settings.iterations, settings.growth_fraction, game.horizon)
        time_to_go, state = sample_collocation(game, settings.collocation_size, tau_max, trainer.generator,
                                               settings.collocation_domain)
        terms = {
            "residual": reduce(hji_residual(game, network, time_to_go, state), "l1"),
            "boundary": boundary_loss(game, network, state, settings.boundary_norm),
        }
        trainer.step(terms, weights)
