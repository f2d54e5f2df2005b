"""Epigraphical value functions: the game's value recovered from an augmented value V_hat(x, z, tau) <= 0.

Lemma 1 of the paper: V_i(x, tau) = min z s.t. V_hat_i(x, z, tau) <= 0, with V_hat non-increasing in z.
For the A/B structure V_hat_i = max(A_i, B_i - z) the least such z in [z_min, z_max] is exact:
    z_i* = clip(B_i, z_min, z_max) if max(A_i, B_i - z_max) <= 0, else infeasible (reported as z_max),
and :func:`least_level` finds it by bisection for any monotone augmented value (tests compare the two).
The costate for control is that of the augmented Hamiltonian, p~_i = dV_hat_i/dx / (-dV_hat_i/dz) at z_i*:
dB_i/dx where the constraint branch is inactive, else dA_i/dx scaled by 1/floor (bang-bang: reduce violation).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Callable

import numpy as np
import torch

from hjgames_env.games import Game, canonical_parameters, game_from_parameters, game_parameters

from .checkpoint import plain, write_atomically
from .network import ValueNetwork

FORMAT = "hjgames-epigraph/1"
FLOOR = 1e-6


def least_level(augmented: Callable[[np.ndarray], np.ndarray], low: float, high: float, shape: tuple,
                iterations: int = 60) -> np.ndarray:
    """Least z in [low, high] with augmented(z) <= 0 per entry (bisection), ``inf`` where none: ``-> shape``."""
    lower = np.full(shape, float(low))
    upper = np.full(shape, float(high))
    feasible_low = augmented(lower) <= 0
    feasible_high = augmented(upper) <= 0
    for _ in range(iterations):
        middle = 0.5 * (lower + upper)
        ok = augmented(middle) <= 0
        upper = np.where(ok, middle, upper)
        lower = np.where(ok, lower, middle)
    return np.where(feasible_low, float(low), np.where(feasible_high, upper, np.inf))


class EpigraphValue:
    """Value-function interface (``game``, ``value_and_costate``) over trained A and B networks."""

    def __init__(self, a: ValueNetwork, b: ValueNetwork, level_low: float, level_high: float,
                 metadata: dict | None = None) -> None:
        if not level_low < level_high:
            raise ValueError(f"need level_low < level_high, got {level_low}, {level_high}")
        self.a, self.b = a.eval(), b.eval()
        self.game = b.game
        self.level_low, self.level_high = float(level_low), float(level_high)
        self.metadata = dict(metadata or {})

    def augmented(self, time_to_go: np.ndarray, state: np.ndarray, level: np.ndarray) -> np.ndarray:
        """V_hat(x, z, tau) = max(A, B - z): ``(B,), (B, n), (B, 2) -> (B, 2)``."""
        with torch.no_grad():
            a = self.a(time_to_go, state).double().numpy()
            b = self.b(time_to_go, state).double().numpy()
        return np.maximum(a, b - level)

    def value_and_costate(self, time_to_go, state) -> tuple[np.ndarray, np.ndarray]:
        """(V (B, 2), p (B, 2, n)) float64: V = least feasible z (z_max where infeasible), p = p~ at z*."""
        time_to_go = np.asarray(time_to_go, dtype=np.float64)
        state = np.asarray(state, dtype=np.float64)
        a, a_costate = self.a.value_and_costate_torch(time_to_go, state)
        b, b_costate = self.b.value_and_costate_torch(time_to_go, state)
        a, b = a.double().numpy(), b.double().numpy()
        feasible = np.maximum(a, b - self.level_high) <= 0
        values = np.where(feasible, np.clip(b, self.level_low, self.level_high), self.level_high)
        costate = np.where(feasible[..., None], b_costate.double().numpy(), a_costate.double().numpy() / FLOOR)
        return values, costate


def _payload(network: ValueNetwork) -> dict:
    return {"architecture": dict(network.architecture), "normalisation": network.normalisation,
            "state_dict": {key: value.detach().cpu().clone() for key, value in network.state_dict().items()}}


def save(path: str | os.PathLike, a: ValueNetwork, b: ValueNetwork, metadata: dict | None = None) -> Path:
    """Write both networks and ``metadata`` (which holds ``settings.level_low/high``) atomically to ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = {"format": FORMAT, "game": game_parameters(b.game), "a": _payload(a), "b": _payload(b),
               "metadata": plain(dict(metadata or {}))}
    return write_atomically(payload, path)


def is_epigraph(path: str | os.PathLike) -> bool:
    """Whether ``path`` is an epigraphical (EL) checkpoint."""
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception:
        return False
    return isinstance(payload, dict) and payload.get("format") == FORMAT


def load(path: str | os.PathLike, game: Game | None = None) -> EpigraphValue:
    """The :class:`EpigraphValue` of an EL checkpoint (``game``, if given, must match exactly)."""
    payload = torch.load(path, map_location="cpu", weights_only=True)
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise ValueError(f"{path} is not an epigraphical checkpoint (want format {FORMAT!r})")
    if game is not None and game_parameters(game) != canonical_parameters(payload["game"]):
        raise ValueError(f"checkpoint {path} is for another game: {payload['game']} vs {game_parameters(game)}")
    stored_game = game_from_parameters(payload["game"])
    networks = []
    for name in ("a", "b"):
        network = ValueNetwork(stored_game, **payload[name]["architecture"])
        network.load_state_dict(payload[name]["state_dict"])
        networks.append(network)
    settings = payload["metadata"].get("settings", {})
    return EpigraphValue(*networks, settings.get("level_low", -1.05e-4), settings.get("level_high", 300.0),
                         payload["metadata"])
