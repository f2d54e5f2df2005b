"""A value network's weights as data, and the one chain rule that turns them into values and gradients.

The input normalisation (time-to-go and hj box) and the ego-first player swap are folded into each pass's
first-layer weights, so pass i's pre-activation is A_i [tau, x] + c_i on the *physical* inputs:

    h_0 = phi(s_0 (A_i [tau, x] + c_i)),  h_k = phi(s_k (W_k h_{k-1} + b_k)),  N_i = w . h_L + b
    dN_i/d[tau, x] = A_i^T D_0 W_1^T D_1 ... W_L^T D_L w,  D_k = diag(s_k phi'(s_k z_k)).

A shared or player_input network makes two passes (player 2's on swap_players(x)) of one output; a joint network
one pass of two outputs. :func:`fold` keeps the graph to the network's parameters (training); numpy copies of the
folded weights drive :class:`controllers.fast.FastValueFunction` and the compiled kernel. :func:`fold_mlp` folds
any MLP on [tau_hat, (x - c) / h] (one pass of O outputs, each scaled), for :func:`network_values` alone.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np
import torch
from scipy.special import erf

from hjgames_env.games import state_dim
from hjgames_env.games.core import Array

if TYPE_CHECKING:
    from .network import ValueNetwork


def activation_and_derivative(name: str, scale, z):
    """(phi(s z), s phi'(s z)) elementwise, numpy or torch (differentiable in torch, s a float or a tensor)."""
    xp = np if isinstance(z, np.ndarray) else torch
    scaled = isinstance(scale, torch.Tensor) or scale != 1.0  # a tensor (adaptive slope) stays in the graph even at 1
    if scaled:
        z = scale * z
    if name == "tanh":
        h = xp.tanh(z)
        derivative = 1.0 - h * h
    elif name == "relu":
        positive = z > 0
        h = z * positive
        derivative = positive.astype(z.dtype) if xp is np else positive.to(z.dtype)
    elif name == "sin":
        h = xp.sin(z)
        derivative = xp.cos(z)
    else:
        cdf = 0.5 * (1.0 + (erf if xp is np else xp.special.erf)(z * (1.0 / math.sqrt(2.0))))
        h = z * cdf
        derivative = cdf + z * xp.exp(-0.5 * z * z) * (1.0 / math.sqrt(2.0 * math.pi))
    if scaled:
        derivative = scale * derivative
    return h, derivative


@dataclasses.dataclass(frozen=True)
class FoldedWeights:
    """An MLP on physical inputs [tau, x]: R passes x O outputs (R O = 2 for a value network), numpy or torch
    arrays of one dtype."""

    activation: str  # tanh, relu, sin or gelu
    scales: tuple  # s_k of each hidden layer (floats; tensors while an adaptive slope trains)
    first: Array  # (R, H_0, n + 1): A_i
    first_bias: Array  # (R, H_0): c_i
    hidden: tuple  # ((W_k (H_k, H_{k-1}), b_k (H_k,)), ...) for k = 1 .. L
    output: Array  # (O, H_L): w
    output_bias: Array  # (O,): b

    @property
    def passes(self) -> int:
        """R: 2 ego-first passes (shared, player_input) or 1 joint pass."""
        return self.first.shape[0]

    def converted(self, convert: Callable[[Array], Array]) -> "FoldedWeights":
        """The same weights with ``convert`` applied to every array (slopes as floats)."""
        return FoldedWeights(self.activation, tuple(float(scale) for scale in self.scales), convert(self.first),
                             convert(self.first_bias), tuple((convert(w), convert(b)) for w, b in self.hidden),
                             convert(self.output), convert(self.output_bias))

    def numpy(self) -> "FoldedWeights":
        """float64 numpy copies (C-contiguous)."""
        return self.converted(lambda a: np.ascontiguousarray(torch.as_tensor(a).detach().cpu().double().numpy()))

    def torch(self, dtype: torch.dtype, device: str | torch.device = "cpu") -> "FoldedWeights":
        """Detached tensors of ``dtype`` on ``device``."""
        return self.converted(lambda a: torch.as_tensor(a).detach().to(device, dtype))

    @functools.cached_property
    def plain_tanh(self) -> bool:
        """phi = tanh with every s_k = 1 (the fused fast path)."""
        return self.activation == "tanh" and all(isinstance(s, float) and s == 1.0 for s in self.scales)


def fold(network: "ValueNetwork", dtype: torch.dtype | None = None) -> FoldedWeights:
    """The folded weights of ``network`` as tensors of ``dtype`` (default its own), differentiable in its
    parameters: A_i = [2 W_tau / T, W_x / w (columns swapped for pass 2)], c_i = b - W_tau - W_x (m / w) (+-W_role)."""
    dtype = network.center_first.dtype if dtype is None else dtype
    layers = network.mlp.layers
    weight, bias = layers[0].weight.to(dtype), layers[0].bias.to(dtype)
    n, horizon = state_dim(network.game), float(network.game.horizon)
    swap = torch.as_tensor(np.r_[n // 2:n, 0:n // 2], device=weight.device)  # x[swap] is swap_players(x)
    matrices, biases = [], []
    for player in range(1 if network.structure == "joint" else 2):
        name = "first" if player == 0 else "second"
        center = getattr(network, f"center_{name}").to(dtype)
        half_width = getattr(network, f"half_width_{name}").to(dtype)
        state_weight = weight[:, 1:1 + n] / half_width  # (H_0, n) on z = x or swap_players(x)
        on_state = state_weight if player == 0 else state_weight[:, swap]  # the swap is its own inverse
        matrices.append(torch.cat([weight[:, :1] * (2.0 / horizon), on_state], dim=1))  # tau_hat = 2 tau / T - 1
        folded_bias = bias - weight[:, 0] - state_weight @ center
        if network.structure == "player_input":
            folded_bias = folded_bias + (1.0 if player == 0 else -1.0) * weight[:, 1 + n]
        biases.append(folded_bias)
    activations = network.mlp.activations
    return FoldedWeights(network.architecture["activation"], tuple(activation.scale() for activation in activations),
                         torch.stack(matrices), torch.stack(biases),
                         tuple((layer.weight.to(dtype), layer.bias.to(dtype)) for layer in layers[1:-1]),
                         layers[-1].weight.to(dtype), layers[-1].bias.to(dtype))


def fold_mlp(mlp, horizon: float, center: torch.Tensor, half_width: torch.Tensor, output_scale: torch.Tensor,
             dtype: torch.dtype = torch.float64) -> FoldedWeights:
    """One pass of an MLP on [tau_hat, (x - c) / h] (tau_hat = 2 tau / T - 1) with its O outputs times
    ``output_scale`` (O,), on physical [tau, x]: A = [2 W_tau / T, W_x / h], c = b - W_tau - W_x (c / h)."""
    layers = mlp.layers
    weight, bias = layers[0].weight.to(dtype), layers[0].bias.to(dtype)
    center, half_width = center.to(dtype), half_width.to(dtype)
    state_weight = weight[:, 1:] / half_width
    first = torch.cat([weight[:, :1] * (2.0 / horizon), state_weight], dim=1)[None]
    first_bias = (bias - weight[:, 0] - state_weight @ center)[None]
    scale = torch.as_tensor(output_scale, dtype=dtype)
    return FoldedWeights(mlp.activation_name, tuple(activation.scale() for activation in mlp.activations), first,
                         first_bias, tuple((layer.weight.to(dtype), layer.bias.to(dtype)) for layer in layers[1:-1]),
                         scale[:, None] * layers[-1].weight.to(dtype), scale * layers[-1].bias.to(dtype))


def network_values(weights: FoldedWeights, inputs: Array) -> Array:
    """The outputs N (B, R O) at inputs [tau, x] (B, n + 1) without the gradient: the forward pass of
    :func:`network_and_gradient`, numpy or torch like ``weights``."""
    batch, passes = inputs.shape[0], weights.passes
    plain = isinstance(inputs, np.ndarray) and weights.plain_tanh
    fused = not isinstance(inputs, np.ndarray) and weights.plain_tanh and not torch.is_grad_enabled()
    columns = weights.first.shape[-1]
    pre = _affine(inputs, weights.first.reshape(-1, columns).T, weights.first_bias.reshape(-1))
    hidden, _ = _activate(weights.activation, weights.scales[0], pre.reshape(batch * passes, -1), fused, plain)
    for (weight, bias), scale in zip(weights.hidden, weights.scales[1:]):
        hidden, _ = _activate(weights.activation, scale, _affine(hidden, weight.T, bias), fused, plain)
    return _affine(hidden, weights.output.T, weights.output_bias).reshape(batch, -1)


def _affine(inputs: Array, matrix_t: Array, bias: Array) -> Array:
    """inputs @ matrix_t + bias, ``(B, K), (K, H), (H,) -> (B, H)`` (a fresh array)."""
    if isinstance(inputs, np.ndarray):
        result = inputs @ matrix_t
        result += bias
        return result
    return torch.addmm(bias, inputs, matrix_t)


def _activate(activation: str, scale, z: Array, fused: bool, plain: bool) -> tuple[Array, Array]:
    """(h, what :func:`_pull` needs): fused plain tanh keeps h itself (in place), else phi'."""
    if fused:
        hidden = z.tanh_()
        return hidden, hidden
    if plain:  # numpy plain tanh: h = tanh(z) in place, phi' = 1 - h^2
        hidden = np.tanh(z, out=z)
        return hidden, 1.0 - hidden * hidden
    return activation_and_derivative(activation, scale, z)


def _pull(seed: Array, saved: Array, batch: int, fused: bool) -> Array:
    """seed (B, 2, H) times phi' of a layer, from what :func:`_activate` kept of it ((B R, H))."""
    saved = saved.reshape(batch, -1, saved.shape[-1])
    if fused:  # aten's tanh_backward: seed (1 - h^2) in one pass
        return torch.ops.aten.tanh_backward(seed, saved)
    return seed * saved


def network_and_gradient(weights: FoldedWeights, inputs: Array) -> tuple[Array, Array]:
    """(N (B, 2), dN/d[tau, x] (B, 2, n + 1)) at inputs [tau, x] (B, n + 1), or (2,), (2, n + 1) at one (n + 1,);
    numpy or torch like ``weights`` (torch: differentiable where grad is enabled)."""
    single = inputs.ndim == 1
    if single:
        inputs = inputs[None]
    batch, passes = inputs.shape[0], weights.passes
    is_numpy, plain_tanh = isinstance(inputs, np.ndarray), weights.plain_tanh
    fused = not is_numpy and plain_tanh and not torch.is_grad_enabled()
    plain, activation = is_numpy and plain_tanh, weights.activation
    columns = weights.first.shape[-1]
    # hidden activations (B R, H): row b R + i is pass i at input b
    pre = _affine(inputs, weights.first.reshape(-1, columns).T, weights.first_bias.reshape(-1))
    hidden, saved = _activate(activation, weights.scales[0], pre.reshape(batch * passes, -1), fused, plain)
    kept = [saved]
    for (weight, bias), scale in zip(weights.hidden, weights.scales[1:]):
        hidden, saved = _activate(activation, scale, _affine(hidden, weight.T, bias), fused, plain)
        kept.append(saved)
    values = _affine(hidden, weights.output.T, weights.output_bias).reshape(batch, 2)
    seed = _pull(weights.output[None], kept[-1], batch, fused)  # (B, 2, H_L): (1, O, H) against (B, R, H)
    for (weight, _), saved in zip(reversed(weights.hidden), reversed(kept[:-1])):  # W_k: (H_k, H_{k-1})
        seed = _pull((seed.reshape(-1, weight.shape[0]) @ weight).reshape(batch, 2, -1), saved, batch, fused)
    if passes == 1:
        gradient = (seed.reshape(-1, seed.shape[-1]) @ weights.first[0]).reshape(batch, 2, columns)
    else:
        gradient = (seed.swapaxes(0, 1) @ weights.first).swapaxes(0, 1)
    return (values[0], gradient[0]) if single else (values, gradient)
