"""Epigraphical learning (EL): A/B networks, V_hat_i(x, z, tau) = max(A_i, B_i - z_i), z sampled in a range.

The game's value is recovered as the least z with V_hat <= 0 (:mod:`controllers.epigraph`). With
``costate_loss`` and a dataset, B is also supervised on BVP values and costates (the paper's §V-B variant).
"""

from __future__ import annotations


import torch

from controllers.network import ValueNetwork
from hjgames_env.games import Game
from training.losses import epigraph_boundary_loss, epigraph_residual, reduce, supervised_losses
from training.methods.common import SupervisedPoints, sample_collocation, sample_states, value_network, window
from training.settings import EpigraphSettings
from training.trainer import Trainer

NEEDS_DATA = False

#: A predicts the worst future constraint value c (metres), so it gets a smaller output scale than B.
CONSTRAINT_SCALE = 10.0


def networks(game: Game, settings: EpigraphSettings) -> dict:
    """A (worst future constraint violation) and B (the unconstrained cost-to-go) networks."""
    a = ValueNetwork(game, hidden=settings.hidden, activation=settings.activation, adaptive=settings.adaptive,
                     value_scale=CONSTRAINT_SCALE, input_frequency=settings.input_frequency,
                     structure=settings.structure)
    return {"a": a, "b": value_network(game, settings)}


def sample_levels(count: int, settings: EpigraphSettings, generator: torch.Generator) -> torch.Tensor:
    """z_i uniform in [level_low, level_high] for each player: ``(count, 2)``."""
    return settings.level_low + torch.rand(count, 2, generator=generator) * (settings.level_high - settings.level_low)


def train(game: Game, settings: EpigraphSettings, trainer: Trainer, dataset=None) -> None:
    """Augmented boundary loss alone, then L1 augmented residual + C3 boundary loss with the growing tau-window."""
    a, b = trainer.modules["a"], trainer.modules["b"]
    points = SupervisedPoints(dataset, game) if (dataset is not None and settings.costate_loss) else None
    start = settings.pretrain_iterations
    weights = {"boundary": settings.boundary_weight, "residual": settings.residual_weight,
               "value": settings.value_weight, "costate": settings.costate_weight}
    count = settings.collocation_size
    for iteration in trainer.iterations(start + settings.iterations):
        levels = sample_levels(count, settings, trainer.generator)
        if iteration < start:
            state = sample_states(game, count, trainer.generator, settings.collocation_domain)
            trainer.step({"boundary": epigraph_boundary_loss(game, a, b, state, levels, settings.boundary_norm)},
                         weights)
            continue
        tau_max = window(iteration, start, settings.iterations, settings.growth_fraction, game.horizon)
        time_to_go, state = sample_collocation(game, count, tau_max, trainer.generator, settings.collocation_domain)
        terms = {
            "residual": reduce(epigraph_residual(game, a, b, time_to_go, state, levels), "l1"),
            "boundary": epigraph_boundary_loss(game, a, b, state, levels, settings.boundary_norm),
        }
        if points is not None:
            batch = points.sample(settings.batch_size, trainer.generator)
            terms.update(supervised_losses(b, *batch))
        trainer.step(terms, weights)


