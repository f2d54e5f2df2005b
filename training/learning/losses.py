"""Loss terms shared by the five methods (paper §III): HJI residual, boundary, supervised, epigraphical.

Conventions: a value network is any ``torch.nn.Module`` with ``forward(time_to_go (B,), state (B, n)) ->
values (B, 2)`` in cost units. Time-to-go tau = T - t. Values are costs-to-go, so the cost-form HJ PDE reads
    dV_i/dtau = H_i(x, dV_i/dx, u_1*, u_2*),   H_i = l_i + p_i . f,   u_j* = argmin_u H_j (closed form),
with V_i(x, 0) = g_i(x). (From V(x, tau) = min_u [l h + V(x + f h, tau - h)].)
Each loss returns a scalar tensor; ``norm`` is "l1" (mean |r|) or "l2" (mean r^2).
"""

from __future__ import annotations

from typing import NamedTuple

import torch

from controllers.network import ValueNetwork
from hjgames_env.games import Game, hamiltonian


class Derivatives(NamedTuple):
    """A value network's outputs with their autograd derivatives."""

    values: torch.Tensor  # (B, 2)
    time_derivative: torch.Tensor  # (B, 2): dV_i / dtau
    costate: torch.Tensor  # (B, 2, n): dV_i / dx


def reduce(residual: torch.Tensor, norm: str = "l1") -> torch.Tensor:
    """mean |r| (``"l1"``) or mean r^2 (``"l2"``) over every entry."""
    if norm == "l1":
        return residual.abs().mean()
    if norm == "l2":
        return (residual**2).mean()
    raise ValueError(f"unknown norm {norm!r}; choose 'l1' or 'l2'")


def derivatives(network: torch.nn.Module, time_to_go: torch.Tensor, state: torch.Tensor,
                create_graph: bool = True) -> Derivatives:
    """V (B, 2), dV/dtau (B, 2) and dV/dx (B, 2, n) (graph kept for training when asked): a ValueNetwork's explicit
    chain rule (:meth:`controllers.network.ValueNetwork.derivatives`, one backward pass in training), autograd for
    any other module."""
    if isinstance(network, ValueNetwork):
        values, time_derivative, costate = network.derivatives(time_to_go.detach(), state.detach())
        if not create_graph:
            values, time_derivative, costate = values.detach(), time_derivative.detach(), costate.detach()
        return Derivatives(values, time_derivative, costate)
    time_to_go = time_to_go.detach().requires_grad_(True)
    state = state.detach().requires_grad_(True)
    values = network(time_to_go, state)
    time_parts, state_parts = [], []
    for player in range(2):
        d_tau, d_state = torch.autograd.grad(values[:, player].sum(), (time_to_go, state), create_graph=create_graph,
                                             retain_graph=True)
        time_parts.append(d_tau)
        state_parts.append(d_state)
    if not create_graph:
        values = values.detach()
    return Derivatives(values, torch.stack(time_parts, -1), torch.stack(state_parts, -2))


def hji_residual(game: Game, network: torch.nn.Module, time_to_go: torch.Tensor, state: torch.Tensor) -> torch.Tensor:
    """r_i = dV_i/dtau - H_i(x, dV_i/dx, u*(x, dV/dx)) for both players: ``(B,), (B, n) -> (B, 2)``."""
    d = derivatives(network, time_to_go, state)
    control = game.optimal_control(state, d.costate)
    return d.time_derivative - hamiltonian(game, state, d.costate, control)


def boundary_loss(game: Game, network: torch.nn.Module, state: torch.Tensor, norm: str = "l1") -> torch.Tensor:
    """phi(V_i(x, 0) - g_i(x)) averaged over states ``(B, n)`` and players."""
    zero = torch.zeros(state.shape[0], dtype=state.dtype)
    return reduce(network(zero, state) - game.terminal_cost(state), norm)


def supervised_losses(network: torch.nn.Module, time_to_go: torch.Tensor, state: torch.Tensor, value: torch.Tensor,
                      costate: torch.Tensor | None, costate_scale: torch.Tensor | None = None,
                      costate_reference: float | None = None) -> dict[str, torch.Tensor]:
    """Paper eq. (supervised): mean |V_hat - V| and mean ||s * (dV_hat/dx - lambda)|| (omitted when costate is None).

    ``costate_scale`` s ``(2, n)`` weighs each player's costate components (None: 1, the paper's plain norm).
    ``costate_reference`` r: each point's error is divided by max(1, ||lambda_i|| / r), so costates of norm beyond
    r count by their relative error (None: plain).
    """
    if costate is None:
        return {"value": (network(time_to_go, state) - value).abs().mean()}
    d = derivatives(network, time_to_go, state)
    error = torch.linalg.vector_norm((d.costate - costate) * (1.0 if costate_scale is None else costate_scale),
                                     dim=-1)
    if costate_reference is not None:
        error = error / torch.clamp(torch.linalg.vector_norm(costate, dim=-1) / costate_reference, min=1.0)
    return {"value": (d.values - value).abs().mean(), "costate": error.mean()}


# --- Epigraphical learning: augmented value V_i(x, z_i, tau) = max(A_i(x, tau), B_i(x, tau) - z_i) ---------------


def augmented_value(a_values: torch.Tensor, b_values: torch.Tensor, level: torch.Tensor) -> torch.Tensor:
    """V_hat_i = max(A_i, B_i - z_i): ``(B, 2) x 3 -> (B, 2)``."""
    return torch.maximum(a_values, b_values - level)


def epigraph_boundary_loss(game: Game, a_network: torch.nn.Module, b_network: torch.nn.Module, state: torch.Tensor,
                           norm: str = "l1") -> torch.Tensor:
    """phi(A_i(x, 0) - c_i(x)) + phi(B_i(x, 0) - g_i(x)): ``(B, n) -> ()``.

    V_hat_i(x, z, 0) = max(c_i, g_i - z) for every z of a range that reaches both branches holds iff A_i(x, 0) = c_i
    and B_i(x, 0) = g_i; pinning each network separately (as the authors' code does) gives both a target at every
    sample, where the loss on the max left A free wherever g - z > c (most samples, since c is tens of metres below 0).
    """
    zero = torch.zeros(state.shape[0], dtype=state.dtype)
    return (reduce(a_network(zero, state) - game.constraint(state), norm)
            + reduce(b_network(zero, state) - game.terminal_cost(state), norm))


def constraint_supervision_loss(a_network: torch.nn.Module, time_to_go: torch.Tensor, state: torch.Tensor,
                                future_constraint: torch.Tensor) -> torch.Tensor:
    """mean |A_i(x, tau) - max_{s >= t} c_i(x(s))| on BVP trajectory points (paper §V-B EL variant)."""
    return (a_network(time_to_go, state) - future_constraint).abs().mean()


def epigraph_residual(game: Game, a_network: torch.nn.Module, b_network: torch.nn.Module, time_to_go: torch.Tensor,
                      state: torch.Tensor, level: torch.Tensor, floor: float = 1e-6) -> torch.Tensor:
    """Paper Thm. 1 in cost form: r_i = max(c_i(x) - V_i, H~_i - dV_i/dtau), ``(B,), (B, n), (B, 2) -> (B, 2)``.

    With z' = -l_i, the augmented Hamiltonian is H~_i = min_u [dV_i/dx . f - dV_i/dz_i l_i]
    = (-dV_i/dz_i) * H_i(x, p~_i, u*) where p~_i = (dV_i/dx) / (-dV_i/dz_i) (floored at ``floor``), so the game's
    closed-form controls apply; l_i is the control effort only (EL uses the hard constraint c, not the penalty).
    For value networks the derivatives come from their explicit chain rule; at an exact tie A_i = B_i - z_i that
    path takes A's branch where autograd's maximum would split the gradient in halves (a set of measure zero).
    """
    if isinstance(a_network, ValueNetwork) and isinstance(b_network, ValueNetwork):  # explicit chain rule
        state, level = state.detach(), level.detach()
        a, b = a_network.derivatives(time_to_go.detach(), state), b_network.derivatives(time_to_go.detach(), state)
        values = augmented_value(a[0], b[0], level)
        a_side = a[0] >= b[0] - level  # V_hat = A there (dV/dz = 0), else B - z (dV/dz = -1)
        time_derivative = torch.where(a_side, a[1], b[1])
        gradient = torch.where(a_side[..., None], a[2], b[2])  # (B, 2, n)
        weight = (~a_side).to(values.dtype)  # (B, 2): -dV_i/dz_i
    else:
        time_to_go = time_to_go.detach().requires_grad_(True)
        state = state.detach().requires_grad_(True)
        level = level.detach().requires_grad_(True)
        values = augmented_value(a_network(time_to_go, state), b_network(time_to_go, state), level)
        time_parts, state_parts, level_parts = [], [], []
        for player in range(2):
            d_tau, d_state, d_level = torch.autograd.grad(values[:, player].sum(), (time_to_go, state, level),
                                                          create_graph=True)
            time_parts.append(d_tau)
            state_parts.append(d_state)
            level_parts.append(d_level[:, player])
        time_derivative = torch.stack(time_parts, -1)
        gradient = torch.stack(state_parts, -2)  # (B, 2, n)
        weight = -torch.stack(level_parts, -1)  # (B, 2): -dV_i/dz_i in {0, 1} for the max structure
    costate = gradient / weight.clamp_min(floor)[..., None]
    control = game.optimal_control(state, costate)
    flow = (gradient * game.dynamics(state, control)[..., None, :]).sum(-1)
    augmented_hamiltonian = flow + weight * game.control_cost(control)
    return torch.maximum(game.constraint(state) - values, augmented_hamiltonian - time_derivative)
