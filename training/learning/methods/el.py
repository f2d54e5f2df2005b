"""Epigraphical learning (EL): A/B networks, V_hat_i(x, z, tau) = max(A_i, B_i - z_i), z sampled in a range.

The game's value is recovered as the least z with V_hat <= 0 (:mod:`controllers.epigraph`). Given a dataset of
BVP trajectories (those that meet EL's hard constraint are used), EL is also supervised, as in the paper's §V-B
variant and the authors' code: B on the BVP values (and costates with ``costate_loss``), A on the worst future
constraint value max_{s >= t} c(x(s)) of each trajectory point; first alone for ``pretrain_iterations`` (with the
boundary pins), then beside the residual.
"""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import torch

from controllers.network import ValueNetwork
from hjgames_env.games import Game
from training.groundtruth.dataset import Dataset
from training.learning.losses import (constraint_supervision_loss, epigraph_boundary_loss, epigraph_residual, reduce,
                                      supervised_losses)
from training.learning.methods.common import (SupervisedPoints, future_constraint, sample_collocation, sample_states,
                                              value_network, window)
from training.learning.settings import EpigraphSettings
from training.learning.trainer import Trainer

NEEDS_DATA = False
SETTINGS = EpigraphSettings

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


def supervised_points(game: Game, dataset: Dataset) -> tuple[SupervisedPoints, dict]:
    """The dataset's points with constraint labels, keeping only trajectories feasible for EL's hard constraint.

    B is the cost-to-go without the soft penalty, so a trajectory is kept only if its equilibrium is collision-free
    (``collision``, checked on a 1 ms grid) and c_i <= 0 at every point of its time grid for both players (c_i uses
    the player's own type box, larger than the collision box for a non-aggressive player, whose equilibria often
    graze it and pay the penalty; a graze between grid points is not seen). Returns the points and the counts.
    """
    converged = np.asarray(dataset.converged, dtype=bool)
    colliding = np.asarray(dataset.collision, dtype=bool) & converged
    violating = (future_constraint(game, np.asarray(dataset.x))[:, 0].max(-1) > 0) & converged
    keep = converged & ~colliding & ~violating
    counts = {"trajectories": int(converged.sum()), "kept": int(keep.sum()), "colliding": int(colliding.sum()),
              "violating_constraint": int((violating & ~colliding).sum())}
    if not keep.any():
        raise ValueError(f"EL's supervision needs trajectories that meet its hard constraint c <= 0, but none of the "
                         f"dataset's {counts['trajectories']} converged equilibria does ({counts['colliding']} "
                         f"collide, {counts['violating_constraint']} more enter a player's own type box while the "
                         "other is in the collision box); train EL without --data, or on other data")
    if not keep[converged].all():
        warnings.warn(f"EL supervision keeps {counts['kept']} of {counts['trajectories']} trajectories: "
                      f"{counts['colliding']} collide and {counts['violating_constraint']} more violate EL's "
                      "constraint c (a player's own type box) on the data's time grid", RuntimeWarning, stacklevel=3)
    return SupervisedPoints(dataclasses.replace(dataset, converged=keep), game, constraint_labels=True), counts


def train(game: Game, settings: EpigraphSettings, trainer: Trainer, dataset: Dataset | None = None) -> None:
    """Pretraining (boundary pins, plus the supervised terms given data), then L1 augmented residual + C3 boundary
    (+ supervised terms) with the growing tau-window."""
    if settings.costate_loss and dataset is None:
        raise ValueError("EL's costate loss needs BVP data (--data); without data EL is the plain residual method")
    a, b = trainer.modules["a"], trainer.modules["b"]
    points = None
    if dataset is not None:
        points, counts = supervised_points(game, dataset)
        trainer.metadata["el_supervision"] = counts
    start = settings.pretrain_iterations
    weights = {"boundary": settings.boundary_weight, "residual": settings.residual_weight,
               "value": settings.value_weight, "costate": settings.costate_weight,
               "constraint": settings.constraint_weight}
    count = settings.collocation_size

    def supervised_terms() -> dict:
        if points is None:
            return {}
        time_to_go, state, value, costate, constraint = points.sample_with_constraint(settings.batch_size,
                                                                                      trainer.generator)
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
