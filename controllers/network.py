"""Value networks: an MLP over (normalised time-to-go, normalised state) giving both players' values.

Structures (how one network serves two players; recorded in checkpoints as ``architecture["structure"]``):
- ``"shared"``: one ego-first scalar network N; V_1(x) = N(x), V_2(x) = N evaluated on swap_players(x) with the
  swapped game's normalisation (V_2^game(x) = V_1^{game.swapped()}(swap_players(x))). Symmetric games only.
- ``"player_input"``: as shared, plus a role input (+1 for player 1, -1 for player 2), so one ego-first network
  serves asymmetric games (mixed intersection types, lane change).
- ``"joint"``: one network on the joint state with two outputs (V_1, V_2); works for every game.
Default: ``"shared"`` for symmetric games, ``"player_input"`` otherwise.

Inputs: tau_hat = 2 tau / T - 1 in [-1, 1] and the state mapped to [-1, 1] by game.domains["hj"]. The first layer
is phi(w0 (W z + b)) with w0 = ``input_frequency`` (1 by default): the hj box spans about 95 m of road while the
players interact over a few metres, and a larger w0 lets tanh resolve that detail (SIREN's sin has w0 = 30).
Output: V_i = value_scale * N_i (cost units), or with ``terminal_form`` V_i = g_i(x) + (tau / T) value_scale N_i,
which meets the terminal condition V(x, tau = 0) = g(x) exactly.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np
import torch
from torch import nn

from hjgames_env.games import Game, state_dim, swap_players

from .folded import fold, network_and_gradient

ACTIVATIONS = ("tanh", "relu", "sin", "gelu")
STRUCTURES = ("shared", "player_input", "joint")
SIREN_FREQUENCY = 30.0  # omega_0 of SIREN (Sitzmann et al. 2020): sin(omega_0 z)
ADAPTIVE_FACTOR = 10.0  # Jagtap et al.: phi(n a z) with n = 10, a initialised to 1 / n


class Activation(nn.Module):
    """phi(s z) with phi in tanh/relu/sin/gelu; s = omega_0 for sin; adaptive: s *= n a with learnable a (Jagtap)."""

    def __init__(self, name: str, adaptive: bool = False) -> None:
        super().__init__()
        if name not in ACTIVATIONS:
            raise ValueError(f"unknown activation {name!r}; choose one of {ACTIVATIONS}")
        self.name = name
        self.adaptive = adaptive
        self.base_scale = SIREN_FREQUENCY if name == "sin" else 1.0
        self.slope = nn.Parameter(torch.tensor(1.0 / ADAPTIVE_FACTOR)) if adaptive else None

    def scale(self) -> torch.Tensor | float:
        """The factor s multiplying the pre-activation."""
        return self.base_scale * (ADAPTIVE_FACTOR * self.slope if self.adaptive else 1.0)

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        if self.adaptive or self.base_scale != 1.0:
            z = self.scale() * z
        if self.name == "tanh":
            return torch.tanh(z)
        if self.name == "relu":
            return torch.relu(z)
        if self.name == "sin":
            return torch.sin(z)
        return nn.functional.gelu(z)


class MLP(nn.Module):
    """Fully connected network in -> hidden... -> out with a linear output layer: ``(B, in) -> (B, out)``."""

    def __init__(
        self,
        in_features: int,
        out_features: int,
        hidden: Sequence[int] = (64, 64, 64),
        activation: str = "tanh",
        adaptive: bool = False,
        input_frequency: float = 1.0,
    ) -> None:
        super().__init__()
        if not hidden or any(int(width) < 1 for width in hidden):
            raise ValueError(f"hidden must be a non-empty sequence of positive widths, got {hidden!r}")
        widths = [int(in_features), *[int(width) for width in hidden], int(out_features)]
        self.activation_name = activation
        self.layers = nn.ModuleList(nn.Linear(a, b) for a, b in zip(widths[:-1], widths[1:]))
        self.activations = nn.ModuleList(Activation(activation, adaptive) for _ in hidden)
        if not (math.isfinite(input_frequency) and input_frequency > 0):
            raise ValueError(f"input_frequency must be a positive number, got {input_frequency!r}")
        self.activations[0].base_scale *= float(input_frequency)  # first layer phi(w0 (W z + b)): finer input detail
        self.reset_parameters()

    def reset_parameters(self) -> None:
        """Xavier (tanh, gelu), Kaiming (relu) or SIREN (sin) weights; zero biases (SIREN: uniform)."""
        for index, layer in enumerate(self.layers):
            fan_in = layer.in_features
            if self.activation_name == "sin":
                bound = 1.0 / fan_in if index == 0 else math.sqrt(6.0 / fan_in) / SIREN_FREQUENCY
                nn.init.uniform_(layer.weight, -bound, bound)
                nn.init.uniform_(layer.bias, -1.0 / math.sqrt(fan_in), 1.0 / math.sqrt(fan_in))
                continue
            if self.activation_name == "relu" and index < len(self.layers) - 1:
                nn.init.kaiming_normal_(layer.weight, nonlinearity="relu")
            else:
                nn.init.xavier_normal_(layer.weight)
            nn.init.zeros_(layer.bias)

    def forward(self, inputs: torch.Tensor) -> torch.Tensor:
        hidden = inputs
        for layer, activation in zip(self.layers[:-1], self.activations):
            hidden = activation(layer(hidden))
        return self.layers[-1](hidden)


class ValueNetwork(nn.Module):
    """Both players' values V(tau, x) ``(B,), (B, n) -> (B, 2)`` in cost units (see the module docstring)."""

    def __init__(
        self,
        game: Game,
        hidden: Sequence[int] = (64, 64, 64),
        activation: str = "tanh",
        adaptive: bool = False,
        structure: str | None = None,
        terminal_form: bool = False,
        value_scale: float = 1.0,
        input_frequency: float = 1.0,
    ) -> None:
        super().__init__()
        structure = structure or ("shared" if game.symmetric else "player_input")
        if structure not in STRUCTURES:
            raise ValueError(f"unknown structure {structure!r}; choose one of {STRUCTURES}")
        if structure == "shared" and not game.symmetric:
            raise ValueError(f"structure 'shared' needs a symmetric game; {game.name} {game_label(game)} is not")
        if not value_scale > 0:
            raise ValueError(f"value_scale must be positive, got {value_scale}")
        self.game = game
        self.architecture = {
            "hidden": [int(width) for width in hidden],
            "activation": activation,
            "adaptive": bool(adaptive),
            "structure": structure,
            "terminal_form": bool(terminal_form),
            "value_scale": float(value_scale),
            "input_frequency": float(input_frequency),
        }
        self.structure = structure
        self.terminal_form = bool(terminal_form)
        self.value_scale = float(value_scale)
        n = state_dim(game)
        in_features = 1 + n + (1 if structure == "player_input" else 0)
        self.mlp = MLP(in_features, 2 if structure == "joint" else 1, hidden, activation, adaptive, input_frequency)
        boxes = [game.domains["hj"], game.swapped().domains["hj"]]
        for name, box in (("first", boxes[0]), ("second", boxes[1])):
            self.register_buffer(f"center_{name}", torch.as_tensor(box.center, dtype=torch.float32))
            self.register_buffer(f"half_width_{name}", torch.as_tensor(box.half_width, dtype=torch.float32))

    @property
    def normalisation(self) -> dict:
        """The input normalisation: hj box of the game (and of the swapped game) and the horizon."""
        box, swapped = self.game.domains["hj"], self.game.swapped().domains["hj"]
        return {"box_low": list(box.low), "box_high": list(box.high), "swapped_box_low": list(swapped.low),
                "swapped_box_high": list(swapped.high), "horizon": float(self.game.horizon)}

    def player_inputs(self, time_to_go: torch.Tensor, state: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Each player's physical network input z_i (B, n): x, or swap_players(x) for player 2 (ego-first)."""
        if self.structure == "joint":
            return state, state
        return state, swap_players(state)

    def _mlp_inputs(self, time_to_go: torch.Tensor, inputs: torch.Tensor, player: int) -> torch.Tensor:
        """Player ``player``'s MLP input [tau_hat, normalised z_i, (role)] from physical ``(B,), (B, n)``."""
        name = "first" if (player == 0 or self.structure == "joint") else "second"
        normalised = (inputs - getattr(self, f"center_{name}")) / getattr(self, f"half_width_{name}")
        tau_hat = time_input(self.game, time_to_go)
        columns = [tau_hat, normalised]
        if self.structure == "player_input":
            columns.append(torch.full_like(tau_hat, 1.0 if player == 0 else -1.0))
        return torch.cat(columns, dim=-1)

    def _network(self, time_to_go: torch.Tensor, inputs: torch.Tensor, player: int) -> torch.Tensor:
        """Player ``player``'s network output N_i on physical inputs ``(B,), (B, n) -> (B,)``."""
        output = self.mlp(self._mlp_inputs(time_to_go, inputs, player))
        return output[:, player] if self.structure == "joint" else output[:, 0]

    def _value(self, time_to_go: torch.Tensor, state: torch.Tensor, inputs: tuple) -> torch.Tensor:
        if self.structure == "joint":  # one pass gives both players' outputs
            values = self.mlp(self._mlp_inputs(time_to_go, inputs[0], 0))
        else:
            values = torch.stack([self._network(time_to_go, inputs[i], i) for i in (0, 1)], dim=-1)
        values = self.value_scale * values
        if self.terminal_form:
            values = self.game.terminal_cost(state) + (time_to_go[:, None] / self.game.horizon) * values
        return values

    def forward(self, time_to_go: torch.Tensor, state: torch.Tensor) -> torch.Tensor:
        """V(tau, x): ``(B,), (B, n) -> (B, 2)``."""
        time_to_go, state = self._check(time_to_go, state)
        return self._value(time_to_go, state, self.player_inputs(time_to_go, state))

    def derivatives(self, time_to_go: torch.Tensor, state: torch.Tensor
                    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(V (B, 2), dV/dtau (B, 2), dV/dx (B, 2, n)) by the explicit chain rule of :mod:`controllers.folded` on
        the folded weights, in one graph differentiable in the parameters.

        A training loss on these needs one backward pass instead of autograd's double backward (equal to autograd,
        tested). With ``terminal_form`` the terminal cost's gradient is taken by autograd (differentiable in x
        where the state requires grad).
        """
        time_to_go, state = self._check(time_to_go, state)
        horizon = self.game.horizon
        network_values, gradient = network_and_gradient(fold(self), torch.cat([time_to_go[:, None], state], dim=1))
        values = self.value_scale * network_values
        time_derivative = self.value_scale * gradient[..., 0]
        costate = self.value_scale * gradient[..., 1:]
        if self.terminal_form:
            weight = (time_to_go / horizon)[:, None]
            with torch.enable_grad():  # grad g: kept differentiable in x only where the state requires grad
                tracked = state.requires_grad
                leaf = state if tracked else state.detach().requires_grad_(True)
                terminal = self.game.terminal_cost(leaf)
                terminal_gradient = torch.stack([torch.autograd.grad(terminal[:, i].sum(), leaf, create_graph=tracked,
                                                                     retain_graph=tracked or i == 0)[0]
                                                 for i in (0, 1)], dim=1)
            terminal = terminal if tracked else terminal.detach()
            time_derivative = values / horizon + weight * time_derivative
            costate = terminal_gradient + weight[..., None] * costate
            values = terminal + weight * values
        return values, time_derivative, costate

    def value_and_costate_torch(
        self, time_to_go: torch.Tensor, state: torch.Tensor, create_graph: bool = False
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """(V (B, 2), p (B, 2, n)) tensors with p[:, i] = dV_i/dx in physical units, by autograd through the
        normalisation (the numpy ``value_and_costate`` is :class:`~controllers.policy.AutogradValueFunction`'s).

        With ``create_graph`` the costate is differentiable (for costate losses and HJI residuals); gradients
        also flow back into ``state`` and ``time_to_go`` when they require grad.
        """
        time_to_go, state = self._check(time_to_go, state)
        with torch.enable_grad():
            if not state.requires_grad:
                state = state.detach().requires_grad_(True)
            values = self.forward(time_to_go, state)
            first = torch.autograd.grad(values[:, 0].sum(), state, create_graph=create_graph, retain_graph=True)[0]
            second = torch.autograd.grad(values[:, 1].sum(), state, create_graph=create_graph,
                                         retain_graph=create_graph)[0]
        costate = torch.stack([first, second], dim=1)
        if not create_graph:
            values, costate = values.detach(), costate.detach()
        return values, costate

    def _check(self, time_to_go: torch.Tensor, state: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return checked_inputs(self.game, self.center_first, time_to_go, state)


def time_input(game: Game, time_to_go: torch.Tensor) -> torch.Tensor:
    """tau_hat = 2 tau / T - 1 in [-1, 1]: ``(B,) -> (B, 1)``."""
    return (2.0 / game.horizon) * time_to_go[:, None] - 1.0


def checked_inputs(game: Game, like: torch.Tensor, time_to_go, state) -> tuple[torch.Tensor, torch.Tensor]:
    """(tau (B,), x (B, n)) as tensors of ``like``'s dtype and device; ValueError on other shapes."""
    time_to_go = torch.as_tensor(time_to_go, dtype=like.dtype, device=like.device)
    state = torch.as_tensor(state, dtype=like.dtype, device=like.device)
    n = state_dim(game)
    if state.ndim != 2 or state.shape[1] != n:
        raise ValueError(f"state must have shape (B, {n}), got {tuple(state.shape)}")
    if time_to_go.shape != state.shape[:1]:
        raise ValueError(f"time_to_go must have shape ({state.shape[0]},), got {tuple(time_to_go.shape)}")
    return time_to_go, state


def game_label(game: Game) -> str:
    """Short description of a game's variant (its types if it has any)."""
    types = getattr(game, "types", None)
    return f"types={tuple(types)}" if types is not None else ""
