"""Epigraphical learning (EL): A/B networks, V_hat_i(x, z, tau) = max(A_i, B_i - z_i), z sampled in a range.

The game's value is recovered as the least z with V_hat <= 0 (:mod:`controllers.epigraph`). Given a dataset of
collision-free BVP trajectories, EL is also supervised (the paper's §V-B variant, as in the authors' code): B on the
BVP values (and costates with ``costate_loss``), A on the worst future constraint value max_{s >= t} c(x(s)) of each
trajectory point, first alone for ``pretrain_iterations`` (with the boundary pins), then beside the residual.
"""

from __future__ import annotations

import numpy as np
import torch

from controllers.network import ValueNetwork
from hjgames_env.games import Game
from training.losses import (constraint_supervision_loss, epigraph_boundary_loss, epigraph_residual, reduce,
                             supervised_losses)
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


def supervised_points(game: Game, dataset) -> SupervisedPoints:
    """The dataset's points with constraint labels; a clear error if any trajectory's equilibrium collides.

    B is the cost-to-go without the soft penalty, so only collision-free equilibria (whose values carry at most the
    penalty's tails) are fit for its targets, as in the authors' "safe" EL data.
    """
    converged = np.asarray(dataset["converged"] if isinstance(dataset, dict) else dataset.converged, dtype=bool)
    collision = np.asarray(dataset["collision"] if isinstance(dataset, dict) else dataset.collision, dtype=bool)
    colliding = int((collision & converged).sum())
    if colliding:
        raise ValueError(f"EL's supervision needs collision-free BVP trajectories, but {colliding} of the dataset's "
                         f"{int(converged.sum())} equilibria collide (their values include the soft penalty); "
                         "pass --collision-free-only")
    return SupervisedPoints(dataset, game, constraint_labels=True)


def train(game: Game, settings: EpigraphSettings, trainer: Trainer, dataset=None) -> None:
    """Pretraining (boundary pins, plus the supervised terms given data), then L1 augmented residual + C3 boundary
    (+ supervised terms) with the growing tau-window."""
    if settings.costate_loss and dataset is None:
        raise ValueError("EL's costate loss needs BVP data (--data); without data EL is the plain residual method")
    a, b = trainer.modules["a"], trainer.modules["b"]
    points = supervised_points(game, dataset) if dataset is not None else None
    start = settings.pretrain_iterations
    weights = {"boundary": settings.boundary_weight, "residual": settings.residual_weight,
               "value": settings.value_weight, "costate": settings.costate_weight,
               "constraint": settings.constraint_weight}
    count = settings.collocation_size

    def supervised_terms() -> dict:
        if points is None:
            return {}
        time_to_go, state, value, costate, constraint = points.sample(settings.batch_size, trainer.generator,
                                                                      constraint_labels=True)
        terms = supervised_losses(b, time_to_go, state, value, costate if settings.costate_loss else None)
        terms["constraint"] = constraint_supervision_loss(a, time_to_go, state, constraint)
        return terms

    for iteration in trainer.iterations(start + settings.iterations):
        if iteration < start:
            state = sample_states(game, count, trainer.generator, settings.collocation_domain)
            trainer.step({"boundary": epigraph_boundary_loss(game, a, b, state, settings.boundary_norm),
                          **supervised_terms()}, weights)
            continue
        tau_max = window(iteration, start, settings.iterations, settings.growth_fraction, game.horizon)
        time_to_go, state = sample_collocation(game, count, tau_max, trainer.generator, settings.collocation_domain)
        levels = sample_levels(count, settings, trainer.generator)
        terms = {
            "residual": reduce(epigraph_residual(game, a, b, time_to_go, state, levels), "l1"),
            "boundary": epigraph_boundary_loss(game, a, b, state, settings.boundary_norm),
            **supervised_terms(),
        }
        trainer.step(terms, weights)
