"""Value hardening (VH): the PINN curriculum solved for a rising penalty slope gamma, each stage warm-started."""

from __future__ import annotations

import dataclasses

from hjgames_env.games import Game
from training.groundtruth.dataset import Dataset
from training.learning.losses import boundary_loss, hji_residual, reduce
from training.learning.methods.common import sample_collocation, sample_states, value_network, window
from training.learning.settings import HardeningSettings
from training.learning.trainer import Trainer

NEEDS_DATA = False
SETTINGS = HardeningSettings


def networks(game: Game, settings: HardeningSettings) -> dict:
    """One value network."""
    return {"value": value_network(game, settings)}


def slope(stage: int, settings: HardeningSettings, final: float) -> float:
    """gamma_k = gamma_0 (gamma_final / gamma_0)^(k / (K - 1)): geometric from ``initial_slope`` to the game's."""
    if settings.stages <= 1:
        return final
    return settings.initial_slope * (final / settings.initial_slope) ** (stage / (settings.stages - 1))


def train(game: Game, settings: HardeningSettings, trainer: Trainer, dataset: Dataset | None = None) -> None:
    """Boundary pretraining, then ``stages`` equal stages of PINN training on dataclasses.replace(game, gamma_k).

    The tau-window grows to T during the first stage only; later stages refine the whole horizon.
    """
    network = trainer.modules["value"]
    start = settings.pretrain_iterations
    per_stage = max(1, settings.iterations // settings.stages)
    weights = {"boundary": settings.boundary_weight, "residual": settings.residual_weight}
    for iteration in trainer.iterations(start + per_stage * settings.stages):
        if iteration < start:
            state = sample_states(game, settings.collocation_size, trainer.generator, settings.collocation_domain)
            trainer.step({"boundary": boundary_loss(game, network, state, settings.boundary_norm)}, weights)
            continue
        stage = (iteration - start) // per_stage
        softened = dataclasses.replace(game, penalty_slope=slope(stage, settings, game.penalty_slope))
        tau_max = window(iteration, start, per_stage, settings.growth_fraction, game.horizon)
        time_to_go, state = sample_collocation(game, settings.collocation_size, tau_max, trainer.generator,
                                               settings.collocation_domain)
        terms = {
            "residual": reduce(hji_residual(softened, network, time_to_go, state), "l1"),
            "boundary": boundary_loss(softened, network, state, settings.boundary_norm),
        }
        trainer.step(terms, weights)
