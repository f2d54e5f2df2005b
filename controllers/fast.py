"""A ValueNetwork's folded weights (:mod:`controllers.folded`) run without autograd: values and costates.

The chain rule of :func:`controllers.folded.network_and_gradient` runs on numpy float64 copies (batch 1), on
tensors of any dtype and device (batched), or as the compiled kernel of :mod:`controllers.native`. With
``terminal_form`` the network is V = g(x) + (tau / T) value_scale N; grad g is taken by central differences of
``game.terminal_cost`` (exact up to rounding for the four games' quadratic terminal costs; tests check it against
autograd).
"""

from __future__ import annotations

import contextlib
import os
import threading
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import torch

from hjgames_env.games import namespace, state_dim
from hjgames_env.games.core import Array

from . import native as native_kernel
from .folded import FoldedWeights, fold, network_and_gradient, network_values
from .native import calibration
from .network import ValueNetwork


MARGIN = 0.05  # the kernel is kept where it beats the torch path by this fraction (a near tie keeps torch)


@contextlib.contextmanager
def single_threaded_inference(one_thread: bool = True):
    """torch's inference mode, on one thread where ``one_thread`` (the thread count is restored after): small
    matrices gain nothing from more, and torch's spinning threads lose many-fold on a shared CPU."""
    threads = torch.get_num_threads()
    if one_thread:
        torch.set_num_threads(1)
    try:
        with torch.inference_mode():
            yield
    finally:
        torch.set_num_threads(threads)


class FastValueFunction:
    """Value and costate of a :class:`ValueNetwork` without autograd (value-function interface of ValuePolicy).

    Batched calls (:meth:`value_and_costate`) run in ``dtype`` (the network's dtype by default) either in torch
    (vectorised activations, BLAS, any device) or, for tanh networks in float32 on a CPU, by the compiled kernel
    of :mod:`controllers.native` (fused, cache-blocked). Batch-1 calls (:meth:`costate_single`,
    :meth:`controls_single`) run the torch path's formulas in numpy float64, or the kernel. ``native=True``
    requires the kernel for both, False never uses it; None (default) takes, for each of the two, whichever is
    faster on this machine (:func:`controllers.native.calibration.choose`: timed once per CPU, installation and
    layout, cached; ``HJGAMES_BACKEND=native`` or ``torch`` overrides). ``backend`` and ``single_backend`` say
    which. On a CPU a batch is cut into chunks of 4,096 rows (8,192 for the kernel) that
    ``threads`` Python threads share, torch running single-threaded in each (default: all cores; torch's own
    OpenMP threads gain little on chunks this small and, spinning, slow down many-fold on a shared CPU).
    Results do not depend on ``threads``.
    """

    def __init__(self, network: ValueNetwork, dtype: torch.dtype | None = None, device: str = "cpu",
                 threads: int | None = None, native: bool | None = None) -> None:
        game = network.game
        self.game = game
        self.activation = network.architecture["activation"]
        self.structure = network.structure
        self.terminal_form = network.terminal_form
        self.value_scale = network.value_scale
        self.horizon = float(game.horizon)
        dtype = network.center_first.dtype if dtype is None else dtype
        self.dtype, self.device = dtype, torch.device(device)
        n = state_dim(game)
        self.state_dim = n
        with torch.no_grad():
            self.numpy_weights = fold(network, torch.float64).numpy()  # folded in float64
        self.torch_weights = self.numpy_weights.torch(dtype, device)
        self.threads = (os.cpu_count() or 1) if threads is None else int(threads)
        if self.threads < 1:
            raise ValueError(f"threads must be >= 1, got {threads}")
        self._pool: ThreadPoolExecutor | None = None
        self._pool_lock = threading.Lock()
        self.native = native
        low, high = np.asarray(game.domains["hj"].low), np.asarray(game.domains["hj"].high)
        self.difference_steps = 1e-3 * np.where(high > low, high - low, 1.0)
        layout = self._native_kernel(native, self.numpy_weights)
        self.kernel = self.single_kernel = layout  # the kernel of the batched and of the batch-1 path, or None
        self.chunk = 8192
        if layout is not None and native is None:
            self._calibrate(layout)
        self._use_backends()

    def _use_backends(self) -> None:
        """Names and chunk size for the chosen paths (states per chunk: the torch path keeps the (chunk R, H)
        activations in cache; the kernel blocks by 32 states itself, and larger chunks spread the per-chunk
        Python work thinner)."""
        self.backend = "torch" if self.kernel is None else "native"
        self.single_backend = "torch" if self.single_kernel is None else "native"
        self.chunk = 4096 if self.kernel is None else 8192

    def _calibrate(self, layout: native_kernel.TanhKernel) -> None:
        """Keep the kernel for the batched and for the batch-1 path only where it is faster by :data:`MARGIN`:
        :meth:`controls` on ``threads`` x 8,192 states (the thread pool, and the work around the kernel, included)
        and 100 :meth:`costate_single` calls, on states of the hj box, once per machine and layout."""
        rng = np.random.default_rng(0)
        box = self.game.domains["hj"]
        count = 8192 * self.threads
        state = rng.uniform(np.asarray(box.low), np.asarray(box.high), (count, self.state_dim))
        time_to_go = rng.uniform(0.0, self.horizon, count)
        layout_key = (native_kernel.library_name(), layout.widths.tolist(), layout.units.tolist(), layout.passes,
                      layout.outputs, layout.inputs, self.threads)

        def batched_with(kernel: native_kernel.TanhKernel | None) -> None:
            self.kernel = kernel
            self._use_backends()
            self.controls(time_to_go, state)

        batched = calibration.choose(calibration.machine_key("batched", *layout_key),
                                     {"torch": lambda: batched_with(None), "native": lambda: batched_with(layout)},
                                     margin=MARGIN)
        self.single_kernel = None
        singles = list(zip(time_to_go[:100], state[:100]))
        numpy_single = lambda: [self.costate_single(t, x) for t, x in singles]  # noqa: E731
        native_single = lambda: [self._kernel_costate_single(layout, t, x) for t, x in singles]  # noqa: E731
        single = calibration.choose(calibration.machine_key("single", *layout_key[:-1]),
                                    {"torch": numpy_single, "native": native_single}, margin=MARGIN)
        self.kernel = layout if batched == "native" else None
        self.single_kernel = layout if single == "native" else None

    def _native_kernel(self, native: bool | None, weights: FoldedWeights) -> native_kernel.TanhKernel | None:
        """The compiled kernel over the folded weights (each layer's tanh scale s and the output's value_scale
        multiplied in), or None."""
        applicable = self.activation == "tanh" and self.device.type == "cpu" and self.dtype == torch.float32
        if native is False or (native is None and not applicable):
            return None
        if not applicable:
            raise ValueError("native=True needs a tanh network evaluated in float32 on the CPU; got "
                             f"{self.activation}, {self.dtype}, {self.device}")
        library = native_kernel.kernel()
        too_deep = len(weights.scales) > native_kernel.MAX_LAYERS
        if library is None or too_deep:
            if native:
                reason = f"more than {native_kernel.MAX_LAYERS} layers" if too_deep else "see the warning"
                raise RuntimeError(f"native=True but the compiled value kernel is unavailable ({reason})")
            return None
        return kernel_layout(library, weights, self.value_scale)

    def __getstate__(self) -> dict:
        """Picklable (e.g. for vector-env or Ray workers): the thread pool is rebuilt on first use."""
        return {**self.__dict__, "_pool": None, "_pool_lock": None}

    def __setstate__(self, state: dict) -> None:
        """A process without the compiled kernel takes the torch path (unless native=True asked for the kernel)."""
        self.__dict__.update(state)
        self._pool_lock = threading.Lock()
        for name in ("kernel", "single_kernel"):
            layout = getattr(self, name)
            if layout is not None and layout.library is None:
                if self.native:
                    raise RuntimeError("native=True but the compiled value kernel is unavailable in this process")
                setattr(self, name, None)
        self._use_backends()

    def _map_chunks(self, function, *arrays: torch.Tensor) -> list:
        """``function`` over row chunks of ``arrays`` (shared by the thread pool on a CPU), in order: at most
        :attr:`chunk` rows each, as many chunks as a multiple of the thread count, of equal size (no thread idles
        while another finishes a last chunk)."""
        count = arrays[0].shape[0]
        if count <= self.chunk:
            return [function(*arrays)]
        pooled = self.threads > 1 and self.device.type == "cpu"
        parts = -(-count // self.chunk)
        if pooled:
            parts = -(-parts // self.threads) * self.threads
        size = -(-count // parts)
        part = lambda i: function(*(array[i:i + size] for array in arrays))  # noqa: E731
        starts = range(0, count, size)
        if pooled:
            with self._pool_lock:  # threads making their first call together share one pool
                if self._pool is None:
                    self._pool = ThreadPoolExecutor(self.threads, thread_name_prefix="hjgames-value")
            return list(self._pool.map(part, starts))
        return [part(i) for i in starts]

    def network_and_gradient(self, time_to_go: torch.Tensor, state: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(N (B, 2), dN/d[tau, x] (B, 2, n + 1)) of the raw network outputs, batched in torch, in chunks."""
        parts = self._map_chunks(self._network_and_gradient, time_to_go, state)
        return torch.cat([part[0] for part in parts]), torch.cat([part[1] for part in parts])

    def _network_and_gradient(self, time_to_go: torch.Tensor, state: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """One chunk of :meth:`network_and_gradient`: the folded weights' chain rule on [tau, x]."""
        return network_and_gradient(self.torch_weights, torch.cat([time_to_go[:, None], state], dim=1))

    def terminal_gradient(self, state: Array) -> Array:
        """dg_i/dx by central differences of the terminal cost: ``(B, n) -> (B, 2, n)`` (numpy or torch)."""
        xp = namespace(state)
        steps = np.diag(self.difference_steps)
        if xp is not np:
            steps = torch.as_tensor(steps, dtype=state.dtype, device=state.device)
        points = xp.concatenate([state[:, None] + steps, state[:, None] - steps], axis=1)  # (B, 2n, n)
        costs = self.game.terminal_cost(points)  # (B, 2n, 2)
        n = self.state_dim
        denominator = (2.0 * self.difference_steps[:, None]).tolist()
        denominator = np.asarray(denominator) if xp is np else torch.as_tensor(denominator, dtype=state.dtype,
                                                                                 device=state.device)
        return xp.swapaxes((costs[:, :n] - costs[:, n:]) / denominator, 1, 2)

    def _single_threaded(self, function, *arrays):
        """Run ``function`` with torch on one thread on a CPU (the chunks are shared by this object's threads)."""
        with single_threaded_inference(self.device.type == "cpu"):
            return function(*arrays)

    def _chunk_value_and_costate(self, time_to_go: torch.Tensor, state: torch.Tensor) -> tuple:
        """One chunk: float64 (C,), (C, n) in -> (V (C, 2), p (C, 2, n)) in ``dtype`` on ``device``."""
        time_to_go = time_to_go.to(self.device, self.dtype)
        values, gradient = self._network_and_gradient(time_to_go, state.to(self.device, self.dtype))
        values = self.value_scale * values
        costate = self.value_scale * gradient[..., 1:]
        if self.terminal_form:
            weight = (time_to_go / self.horizon)[:, None]
            exact = state.to(self.device, torch.float64)  # differences in float64 whatever the network's dtype
            values = self.game.terminal_cost(exact).to(self.dtype) + weight * values
            costate = self.terminal_gradient(exact).to(self.dtype) + weight[..., None] * costate
        return values, costate

    def _kernel_outputs(self, time_to_go: np.ndarray, state: np.ndarray,
                        layout: native_kernel.TanhKernel) -> tuple[np.ndarray, np.ndarray]:
        """The kernel on [tau, x]: (C,), (C, n) -> float32 (N (C, 2), dN/d[tau, x] (C, 2, n + 1))."""
        count = state.shape[0]
        inputs = np.empty((count, 1 + self.state_dim), np.float32)
        inputs[:, 0], inputs[:, 1:] = time_to_go, state
        values, gradient = np.empty((count, 2), np.float32), np.empty((count, 2, 1 + self.state_dim), np.float32)
        layout.into(inputs, values, gradient)
        return values, gradient

    def _native_chunk(self, time_to_go: np.ndarray, state: np.ndarray,
                      layout: native_kernel.TanhKernel | None = None) -> tuple[np.ndarray, np.ndarray]:
        """One chunk through the compiled kernel (``layout``, default :attr:`kernel`): float64 (C,), (C, n) ->
        float64 (V (C, 2), p (C, 2, n)); the network in float32 (value_scale folded in), the terminal form's g and
        grad g in float64."""
        values, gradient = self._kernel_outputs(time_to_go, state, self.kernel if layout is None else layout)
        values, costate = values.astype(np.float64), gradient[..., 1:].astype(np.float64)
        if self.terminal_form:
            weight = time_to_go / self.horizon
            values = self.game.terminal_cost(state) + weight[:, None] * values
            costate = self.terminal_gradient(state) + weight[:, None, None] * costate
        return values, costate

    def _native_chunk_values(self, time_to_go: np.ndarray, state: np.ndarray) -> np.ndarray:
        """One chunk of :meth:`values` through the kernel (a forward pass, no gradient): float64 V (C, 2)."""
        inputs = np.empty((state.shape[0], 1 + self.state_dim), np.float32)
        inputs[:, 0], inputs[:, 1:] = time_to_go, state
        values = np.empty((state.shape[0], 2), np.float32)
        self.kernel.into(inputs, values, None)
        values = values.astype(np.float64)
        if self.terminal_form:
            values = self.game.terminal_cost(state) + (time_to_go / self.horizon)[:, None] * values
        return values

    def _chunk_values(self, time_to_go: torch.Tensor, state: torch.Tensor) -> torch.Tensor:
        """One chunk of :meth:`values` in torch: float64 (C,), (C, n) in -> V (C, 2) in ``dtype``."""
        time_to_go = time_to_go.to(self.device, self.dtype)
        inputs = torch.cat([time_to_go[:, None], state.to(self.device, self.dtype)], dim=1)
        values = self.value_scale * network_values(self.torch_weights, inputs)
        if self.terminal_form:
            exact = state.to(self.device, torch.float64)
            values = self.game.terminal_cost(exact).to(self.dtype) + (time_to_go / self.horizon)[:, None] * values
        return values

    def values(self, time_to_go: np.ndarray, state: np.ndarray) -> np.ndarray:
        """V (B, 2) in cost units, numpy float64 in and out, without the costates (a forward pass alone)."""
        time_to_go, state = self._checked_numpy(time_to_go, state)
        if self.kernel is not None:
            return np.concatenate(self._map_chunks(self._native_chunk_values, time_to_go, state))
        parts = self._single_threaded(self._map_chunks, self._chunk_values, torch.from_numpy(time_to_go),
                                      torch.from_numpy(state))
        return torch.cat(parts).cpu().double().numpy()

    def _native_chunk_controls(self, time_to_go: np.ndarray, state: np.ndarray) -> np.ndarray:
        """One chunk: both players' optimal controls (C, 2, m) from the kernel's costates, in numpy float64."""
        return self.game.optimal_control(state, self._native_chunk(time_to_go, state)[1])

    def _chunk_controls(self, time_to_go: torch.Tensor, state: torch.Tensor) -> torch.Tensor:
        """One chunk: float64 (C,), (C, n) in -> both players' optimal controls (C, 2, m) in float64 (clipped to
        the float64 control bounds)."""
        _, costate = self._chunk_value_and_costate(time_to_go, state)
        return self.game.optimal_control(state.to(self.device), costate.to(torch.float64))

    def value_and_costate_torch(self, time_to_go: torch.Tensor, state: torch.Tensor) -> tuple:
        """(V (B, 2), p (B, 2, n)) as torch tensors of ``dtype`` on ``device`` (inputs: any float tensors)."""
        if self.kernel is not None and not (torch.is_tensor(state) and state.device.type != "cpu"):
            as_numpy = lambda a: torch.as_tensor(a).detach().cpu().numpy()  # noqa: E731
            values, costate = self._native_value_and_costate(*self._checked_numpy(as_numpy(time_to_go),
                                                                                  as_numpy(state)))
            return torch.from_numpy(values).to(self.dtype), torch.from_numpy(costate).to(self.dtype)
        time_to_go, state = torch.as_tensor(time_to_go).double(), torch.as_tensor(state).double()
        parts = self._single_threaded(self._map_chunks, self._chunk_value_and_costate, time_to_go, state)
        return torch.cat([part[0] for part in parts]), torch.cat([part[1] for part in parts])

    def _checked(self, time_to_go: np.ndarray, state: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
        """numpy (B,), (B, n) -> float64 tensors sharing memory where possible; a clear error on bad shapes."""
        time_to_go, state = self._checked_numpy(time_to_go, state)
        return torch.from_numpy(time_to_go), torch.from_numpy(state)

    def _checked_numpy(self, time_to_go: np.ndarray, state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """numpy (B,), (B, n) -> float64 arrays (copies only where needed); a clear error on bad shapes."""
        time_to_go = np.array(time_to_go, dtype=np.float64).reshape(-1)
        state = np.asarray(state, dtype=np.float64)
        if state.ndim != 2 or state.shape[1] != self.state_dim or time_to_go.shape[0] != state.shape[0]:
            raise ValueError(f"need time_to_go (B,) and state (B, {self.state_dim}); got "
                             f"{time_to_go.shape} and {state.shape}")
        if not state.flags.writeable:
            state = state.copy()
        return time_to_go, state

    def _native_value_and_costate(self, time_to_go: np.ndarray, state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The kernel's (V (B, 2), p (B, 2, n)) in float64, chunks shared by the thread pool."""
        parts = self._map_chunks(self._native_chunk, time_to_go, state)
        return np.concatenate([part[0] for part in parts]), np.concatenate([part[1] for part in parts])

    def value_and_costate(self, time_to_go: np.ndarray, state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(V (B, 2), p (B, 2, n)) in cost units, numpy float64 in and out."""
        if self.kernel is not None:
            return self._native_value_and_costate(*self._checked_numpy(time_to_go, state))
        values, costate = self.value_and_costate_torch(*self._checked(time_to_go, state))
        return values.cpu().double().numpy(), costate.cpu().double().numpy()

    def controls(self, time_to_go: np.ndarray, state: np.ndarray) -> np.ndarray:
        """Both players' optimal controls ``(B,), (B, n) -> (B, 2, m)`` (numpy float64), chunk by chunk: only the
        controls leave the thread pool (game.optimal_control of the float64 costates, as ValuePolicy.controls)."""
        if self.kernel is not None:
            arrays = self._checked_numpy(time_to_go, state)
            return np.concatenate(self._map_chunks(self._native_chunk_controls, *arrays))
        parts = self._single_threaded(self._map_chunks, self._chunk_controls, *self._checked(time_to_go, state))
        return torch.cat(parts).cpu().double().numpy()

    def controls_torch(self, time_to_go: torch.Tensor, state: torch.Tensor) -> torch.Tensor:
        """Both players' optimal controls ``(B,), (B, n) -> (B, 2, m)`` as float64 tensors on ``device`` (the torch
        path, chunk by chunk: a rollout that stays on the GPU)."""
        time_to_go = torch.as_tensor(time_to_go, device=self.device).double()
        state = torch.as_tensor(state, device=self.device).double()
        return torch.cat(self._single_threaded(self._map_chunks, self._chunk_controls, time_to_go, state))

    def costate_single(self, time_to_go: float, state: np.ndarray) -> np.ndarray:
        """p (2, n) for one state ``(n,)`` as float64 (batch-1 fast path; no checks, no value output): the compiled
        kernel in float32 where :attr:`single_backend` is native, else numpy in float64."""
        if self.single_kernel is not None:
            return self._kernel_costate_single(self.single_kernel, time_to_go, state)
        inputs = np.empty(1 + self.state_dim)
        inputs[0], inputs[1:] = time_to_go, state
        costate = self.value_scale * network_and_gradient(self.numpy_weights, inputs)[1][:, 1:]
        if self.terminal_form:
            state = np.asarray(state, dtype=np.float64)[None]
            costate = self.terminal_gradient(state)[0] + (time_to_go / self.horizon) * costate
        return costate

    def _kernel_costate_single(self, layout: native_kernel.TanhKernel, time_to_go: float,
                               state: np.ndarray) -> np.ndarray:
        """:meth:`_native_chunk`'s costate for one state, without its batch conversions (a hot path)."""
        costate = layout.single(time_to_go, state)[:, 1:].astype(np.float64)
        if self.terminal_form:
            exact = np.asarray(state, dtype=np.float64)[None]
            costate = self.terminal_gradient(exact)[0] + (time_to_go / self.horizon) * costate
        return costate

    def controls_single(self, time_to_go: float, state: np.ndarray) -> np.ndarray:
        """Both players' optimal controls (2, m) at one state through game.optimal_control."""
        return self.game.optimal_control(state, self.costate_single(time_to_go, state))


def kernel_layout(library, weights: FoldedWeights, output_scale=1.0) -> native_kernel.TanhKernel:
    """The compiled kernel's layout of plain-tanh-shaped folded weights: each layer's tanh scale s multiplied into
    its weights, the outputs times ``output_scale`` (a float or (O,))."""
    scales = weights.scales
    hidden = [(scale * weight, scale * bias) for (weight, bias), scale in zip(weights.hidden, scales[1:])]
    scale = np.asarray(output_scale, dtype=np.float64)
    return native_kernel.TanhKernel(library, scales[0] * weights.first, scales[0] * weights.first_bias, hidden,
                                    (scale[..., None] if scale.ndim else scale) * weights.output,
                                    scale * weights.output_bias)


class FastMLP:
    """Forward passes of folded weights (:func:`controllers.folded.fold_mlp`): ``(B,), (B, n) -> (B, O)`` numpy
    float64, by the compiled kernel in float32 where ``native`` (tanh, the kernel available; the caller's choice,
    e.g. a value head's calibrated backend) or in torch (``dtype``, one thread), without autograd."""

    def __init__(self, weights: FoldedWeights, native: bool = False, dtype: torch.dtype = torch.float32,
                 chunk: int = 4096) -> None:
        self.torch_weights = weights.torch(dtype)
        self.outputs = weights.passes * weights.output.shape[0]
        self.chunk = int(chunk)
        library = native_kernel.kernel() if native and weights.activation == "tanh" else None
        too_deep = len(weights.scales) > native_kernel.MAX_LAYERS
        numpy_weights = weights.numpy()
        self.kernel = None if library is None or too_deep else kernel_layout(library, numpy_weights)
        self.backend = "torch" if self.kernel is None else "native"

    def __setstate__(self, state: dict) -> None:
        """Unpickled where the compiled kernel is unavailable, the torch path."""
        self.__dict__.update(state)
        if self.kernel is not None and self.kernel.library is None:
            self.kernel, self.backend = None, "torch"

    def __call__(self, time_to_go: np.ndarray, state: np.ndarray) -> np.ndarray:
        """The outputs at (tau (B,), x (B, n)): (B, O) float64."""
        count = state.shape[0]
        if self.kernel is not None:
            inputs = np.empty((count, 1 + state.shape[1]), np.float32)
            inputs[:, 0], inputs[:, 1:] = time_to_go, state
            outputs = np.empty((count, self.outputs), np.float32)
            self.kernel.into(inputs, outputs, None)
            return outputs.astype(np.float64)
        dtype = self.torch_weights.first.dtype
        inputs = torch.cat([torch.as_tensor(time_to_go, dtype=dtype)[:, None], torch.as_tensor(state, dtype=dtype)],
                           dim=1)
        with single_threaded_inference():
            parts = [network_values(self.torch_weights, inputs[start:start + self.chunk])
                     for start in range(0, count, self.chunk)]
        return (torch.cat(parts) if parts else inputs.new_empty((0, self.outputs))).double().numpy()
