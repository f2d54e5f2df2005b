"""Pieces the method loops share: building networks, collocation sampling, the tau-window, supervised points."""

from __future__ import annotations

import numpy as np
import torch

from controllers.network import ValueNetwork
from hjgames_env.games import Game
from training.groundtruth.dataset import Dataset


def value_network(game: Game, settings) -> ValueNetwork:
    """The value network the settings describe (architecture fields of :class:`training.learning.settings.Common`)."""
    return ValueNetwork(game, hidden=settings.hidden, activation=settings.activation, adaptive=settings.adaptive,
                        terminal_form=settings.terminal_form, value_scale=settings.value_scale,
                        input_frequency=settings.input_frequency, structure=settings.structure)


def domain_names(game: Game, domain: str) -> list[str]:
    """The game domains named by ``domain`` (one name, or several joined by "+"); a clear error otherwise."""
    names = domain.split("+")
    if not all(names):
        raise ValueError(f"empty domain name in {domain!r}; give game domains joined by '+', e.g. 'hj+xp' "
                         f"(choose from {sorted(game.domains)})")
    unknown = [name for name in names if name not in game.domains]
    if unknown:
        raise ValueError(f"unknown domain {'+'.join(unknown)!r} for {game.name}; choose from {sorted(game.domains)}"
                         " (several joined by '+')")
    return names


def sample_states(game: Game, count: int, generator: torch.Generator, domain: str = "hj") -> torch.Tensor:
    """``count`` uniform states ``(count, n)`` (float32) in ``game.domains[domain]``; ``domain`` may join several
    domains by "+" ("hj+xp"): equal shares of the count, uniform in each box."""
    names = domain_names(game, domain)
    parts = []
    for index, name in enumerate(names):
        box = game.domains[name]
        share = count // len(names) + (1 if index < count % len(names) else 0)
        low = torch.as_tensor(box.low, dtype=torch.float32)
        high = torch.as_tensor(box.high, dtype=torch.float32)
        parts.append(low + torch.rand(share, box.dim, generator=generator) * (high - low))
    return parts[0] if len(parts) == 1 else torch.cat(parts)


def sample_collocation(game: Game, count: int, window: float, generator: torch.Generator, domain: str = "hj"
                       ) -> tuple[torch.Tensor, torch.Tensor]:
    """PINN samples: tau ``(count,)`` uniform in [0, window], states uniform in ``domain`` (default X_HJ)."""
    time_to_go = torch.rand(count, generator=generator) * window
    return time_to_go, sample_states(game, count, generator, domain)


def window(iteration: int, start: int, length: int, growth_fraction: float, horizon: float) -> float:
    """DeepReach curriculum: tau_max grows linearly from 0 at ``start`` to T after ``growth_fraction * length``."""
    growth = max(1.0, growth_fraction * length)
    return horizon * min(1.0, max(0.0, (iteration - start + 1) / growth))


#: "none": the paper's plain norm; "std": each component over its spread; "relative": beyond a reference norm, the
#: error relative to ||lambda|| (see training.learning.losses.supervised_losses).
COSTATE_NORMALISATIONS = ("none", "std", "relative")


def future_constraint(game: Game, trajectories: np.ndarray) -> np.ndarray:
    """max_{s >= t} c_i(x(s)) along each trajectory (on its time grid): ``(M, K, n) -> (M, K, 2)``."""
    constraint = np.asarray(game.constraint(np.asarray(trajectories, dtype=np.float64)))
    return np.ascontiguousarray(np.maximum.accumulate(constraint[:, ::-1], axis=1)[:, ::-1])


class SupervisedPoints:
    """BVP trajectory points flattened to (tau, x, V, lambda) tensors; only converged trajectories are kept.

    ``constraint_labels``: also the worst future constraint value max_{s >= t} c(x(s)) of each point (EL's A target).
    """

    def __init__(self, dataset: Dataset, game: Game, constraint_labels: bool = False) -> None:
        converged = np.asarray(dataset.converged, dtype=bool)
        if not converged.any():
            raise ValueError("the dataset has no converged trajectory to learn from")
        t = np.asarray(dataset.t)[converged]
        n = np.asarray(dataset.x).shape[-1]
        as_tensor = lambda a: torch.as_tensor(np.asarray(a), dtype=torch.float32)  # noqa: E731
        self.time_to_go = as_tensor(game.horizon - t).reshape(-1)
        self.state = as_tensor(np.asarray(dataset.x)[converged]).reshape(-1, n)
        self.value = as_tensor(np.asarray(dataset.value)[converged]).reshape(-1, 2)
        self.costate = as_tensor(np.asarray(dataset.costate)[converged]).reshape(-1, 2, n)
        self.trajectories = int(converged.sum())
        self.game = game
        self.future_constraint = None
        if constraint_labels:
            trajectories = np.asarray(dataset.x)[converged]
            self.future_constraint = as_tensor(future_constraint(game, trajectories)).reshape(-1, 2)

    def costate_scale(self, normalisation: str) -> torch.Tensor | None:
        """Per-component costate weights ``(2, n)``: None ("none", "relative"), or 1 / (std over the points) ("std")."""
        if normalisation not in COSTATE_NORMALISATIONS:
            raise ValueError(f"costate_normalisation must be one of {COSTATE_NORMALISATIONS}, got {normalisation!r}")
        if normalisation != "std":
            return None
        spread = self.costate.std(0)
        return 1.0 / torch.clamp(spread, min=1e-3 * float(spread.max()))

    def costate_options(self, settings) -> dict:
        """Keyword arguments of :func:`training.learning.losses.supervised_losses` for the settings' costate normalisation."""
        reference = None
        if settings.costate_normalisation == "relative":
            reference = self.game.costate_reference if settings.costate_reference is None else settings.costate_reference
        if reference is not None and not reference > 0:
            raise ValueError(f"costate_reference must be a positive costate norm, got {reference!r}")
        return {"costate_scale": self.costate_scale(settings.costate_normalisation), "costate_reference": reference}

    def __len__(self) -> int:
        return self.time_to_go.shape[0]

    def sample(self, count: int, generator: torch.Generator) -> tuple[torch.Tensor, ...]:
        """A minibatch (tau (B,), x (B, n), V (B, 2), lambda (B, 2, n)) drawn with replacement."""
        index = torch.randint(len(self), (count,), generator=generator)
        return self.time_to_go[index], self.state[index], self.value[index], self.costate[index]

    def sample_with_constraint(self, count: int, generator: torch.Generator) -> tuple[torch.Tensor, ...]:
        """As :meth:`sample`, plus each point's future constraint value ``(B, 2)`` (built with constraint_labels)."""
        if self.future_constraint is None:
            raise ValueError("these points carry no constraint labels; build them with constraint_labels=True")
        index = torch.randint(len(self), (count,), generator=generator)
        return (self.time_to_go[index], self.state[index], self.value[index], self.costate[index],
                self.future_constraint[index])


def supervised_weights(settings) -> dict[str, float]:
    """Loss weights of the supervised terms (costate dropped when the ablation switch is off)."""
    weights = {"value": settings.value_weight}
    if settings.costate_loss:
        weights["costate"] = settings.costate_weight
    return weights
