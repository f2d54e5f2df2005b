"""Costate networks: an MLP over (normalised time-to-go, normalised joint state) giving both players' costates.

An open-loop Nash equilibrium's costate lambda_i is not the gradient of player i's equilibrium value where the
other player's equilibrium control depends on the state (results/intersection/README.md: for the player who yields
at the intersection the two differ several-fold). A value network's gradient cannot fit both, so a branch model may
take its controls from a separate costate field per class, fitted to the class's costates directly:

    p(tau, x) = value_scale * M(tau_hat, (x - c) / h) / h        ``(B,), (B, n) -> (B, 2, n)``

with c, h the centre and half-widths of ``game.domains["hj"]`` (the scale of a value network's gradient:
V = value_scale N((x - c) / h) has dV/dx = value_scale dN/dz / h) and M an MLP with 2 n outputs. Open-loop
equilibria are time consistent (the equilibrium from a point of an equilibrium trajectory is its continuation), so
the costates along one trajectory are samples of one field, and the feedback law u = game.optimal_control(x, p)
with the exact field replays the equilibrium.
"""

from __future__ import annotations

from typing import Sequence

import torch
from torch import nn

from hjgames_env.games import Game, state_dim

from .folded import FoldedWeights, fold_mlp
from .network import MLP, checked_inputs, time_input


class CostateNetwork(nn.Module):
    """Both players' costates p(tau, x) ``(B,), (B, n) -> (B, 2, n)`` in physical units (module docstring)."""

    def __init__(self, game: Game, hidden: Sequence[int] = (64, 64, 64), activation: str = "tanh",
                 adaptive: bool = False, input_frequency: float = 1.0, value_scale: float = 1.0) -> None:
        super().__init__()
        if not value_scale > 0:
            raise ValueError(f"value_scale must be positive, got {value_scale}")
        self.game = game
        self.architecture = {"hidden": [int(width) for width in hidden], "activation": activation,
                             "adaptive": bool(adaptive), "input_frequency": float(input_frequency),
                             "value_scale": float(value_scale)}
        self.value_scale = float(value_scale)
        n = state_dim(game)
        self.mlp = MLP(1 + n, 2 * n, hidden, activation, adaptive, input_frequency)
        box = game.domains["hj"]
        self.register_buffer("center", torch.as_tensor(box.center, dtype=torch.float32))
        self.register_buffer("half_width", torch.as_tensor(box.half_width, dtype=torch.float32))

    def forward(self, time_to_go: torch.Tensor, state: torch.Tensor) -> torch.Tensor:
        """p(tau, x): ``(B,), (B, n) -> (B, 2, n)``."""
        time_to_go, state = checked_inputs(self.game, self.center, time_to_go, state)
        inputs = torch.cat([time_input(self.game, time_to_go), (state - self.center) / self.half_width], dim=-1)
        return self.value_scale * self.mlp(inputs).reshape(state.shape[0], 2, -1) / self.half_width

    def folded(self) -> FoldedWeights:
        """The MLP folded on physical [tau, x] (float64, detached) with the output map value_scale / h folded in:
        its 2 n outputs are p (B, 2 n) = the forward's (B, 2, n) flattened."""
        with torch.no_grad():
            output_scale = self.value_scale / self.half_width.double().repeat(2)
            return fold_mlp(self.mlp, self.game.horizon, self.center, self.half_width, output_scale).numpy()
