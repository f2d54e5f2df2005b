"""The compiled value kernel (``value_kernel.c``): built on first use with the system C compiler, loaded by ctypes.

The shared library is cached under ``$HJGAMES_CACHE_DIR`` (default ``$XDG_CACHE_HOME/hjgames`` or
``~/.cache/hjgames``), named by a hash of the source, the compiler, its flags and the CPU (it is built with
``-march=native``, or for the target ``HJGAMES_MARCH`` names, e.g. ``x86-64-v3`` for AVX2 without AVX-512), and
written atomically. ``HJGAMES_NATIVE=0`` disables it; ``CC`` picks the compiler. Where no compiler works,
:func:`kernel` returns None (with one warning saying why) and callers use the torch path. Whether a network uses it
is decided by :mod:`controllers.native.calibration`. ctypes releases the GIL during the call, so Python threads
run chunks in parallel.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import platform
import shlex
import subprocess
import tempfile
import threading
import time
import warnings
from pathlib import Path

import numpy as np

SOURCE = Path(__file__).with_name("value_kernel.c")
PORTABLE_FLAGS = ("-O2", "-ffp-contract=fast", "-fPIC", "-shared", "-std=c11")  # no -march: the generic code
FLAGS = ("-O3", "-march=native", "-mprefer-vector-width=512", "-ffp-contract=fast", "-fno-math-errno", "-fPIC",
         "-shared", "-std=c11")
MARCH = "HJGAMES_MARCH"  # environment variable: the -march target instead of native
BUILD_PREFIX = ".value_kernel-build-"
MAX_LAYERS = 64  # the kernel's limit on hidden layers
LANES = 16  # widths are padded to a multiple of this (the kernel's vector length in floats)

_lock = threading.Lock()
_state: dict = {}


def cache_directory() -> Path:
    """Where compiled kernels are kept."""
    if os.environ.get("HJGAMES_CACHE_DIR"):
        return Path(os.environ["HJGAMES_CACHE_DIR"])
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "hjgames"


def build_flags() -> tuple[str, ...]:
    """The build flags: :data:`FLAGS`, with ``-march=$HJGAMES_MARCH`` where that is set."""
    target = os.environ.get(MARCH)
    if not target:
        return FLAGS
    return tuple(f"-march={target}" if flag == "-march=native" else flag for flag in FLAGS)


def cpu_signature() -> str:
    """The CPU the library is built for (-march=native): model and feature flags where Linux says them."""
    try:
        lines = Path("/proc/cpuinfo").read_text().splitlines()
        wanted = [line for line in lines if line.startswith(("model name", "flags", "Features", "CPU part"))]
        return "\n".join(sorted(set(wanted)))
    except OSError:
        return platform.processor() + platform.machine()


def cpu_model() -> str:
    """The CPU's model name where Linux says it (``/proc/cpuinfo``), else the platform's processor string."""
    model = next((line.split(":", 1)[1].strip() for line in cpu_signature().splitlines()
                  if line.startswith("model name")), "")
    return model or platform.processor() or platform.machine() or "unknown CPU"


def _compiler() -> list[str]:
    """The C compiler command (``$CC``, which may carry arguments, e.g. "ccache gcc"; default ``cc``)."""
    return shlex.split(os.environ.get("CC", "cc"))


def _writable(directory: Path) -> Path:
    """``directory``, created if needed, or a private temporary one where it cannot be written."""
    try:
        directory.mkdir(parents=True, exist_ok=True)
        if os.access(directory, os.W_OK | os.X_OK):
            return directory
    except OSError:
        pass
    fallback = Path(tempfile.gettempdir()) / f"hjgames-{os.getuid() if hasattr(os, 'getuid') else 'user'}"
    fallback.mkdir(mode=0o700, exist_ok=True)
    return fallback


def _build(flags: tuple[str, ...] | None = None) -> Path:
    """Compile the kernel with ``flags`` (default :func:`build_flags`), or find it in the cache, and return the
    library's path; raises with the compiler's message on failure."""
    flags = build_flags() if flags is None else flags
    compiler = _compiler()
    version = subprocess.run([*compiler, "--version"], capture_output=True, text=True, timeout=60, check=True).stdout
    key = hashlib.sha256("\0".join([SOURCE.read_text(), " ".join(compiler), version, " ".join(flags),
                                    cpu_signature(), platform.machine()]).encode()).hexdigest()[:16]
    name = f"value_kernel-{key}.so"
    directory = _writable(cache_directory())  # the cache, or the private fallback where it cannot be written
    for place in dict.fromkeys([cache_directory(), directory]):
        if (place / name).exists() and os.access(place / name, os.R_OK):
            return place / name
    for stale in directory.glob(f"{BUILD_PREFIX}*"):  # left by a build that was killed over an hour ago
        try:
            if time.time() - stale.stat().st_mtime > 3600:
                stale.unlink()
        except OSError:
            pass
    handle, temporary = tempfile.mkstemp(prefix=BUILD_PREFIX, suffix=".so", dir=directory)
    os.close(handle)
    try:
        result = subprocess.run([*compiler, *flags, str(SOURCE), "-o", temporary], capture_output=True, text=True,
                                timeout=300)
        if result.returncode != 0:
            raise RuntimeError(f"{' '.join(compiler)} failed: {result.stderr.strip()[-2000:]}")
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(temporary, 0o755 & ~umask)  # mkstemp made it private; a shared cache must be readable
        os.replace(temporary, directory / name)  # atomic: concurrent builders leave one complete file
    finally:
        if os.path.exists(temporary):
            os.unlink(temporary)
    return directory / name


def _load(path: Path):
    library = ctypes.CDLL(str(path))
    library.hj_value_gradient.argtypes = [ctypes.c_int] * 5 + [ctypes.c_void_p] * 13  # addresses: cheapest to pass
    library.hj_value_gradient.restype = ctypes.c_int
    library.hj_tanh.argtypes = [ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p]
    library.hj_tanh.restype = None
    return library


def kernel():
    """The loaded library, or None where it is disabled or cannot be built (warned once, with the reason)."""
    if os.environ.get("HJGAMES_NATIVE", "1") == "0":
        return None
    with _lock:
        if "library" not in _state:
            try:
                _state["path"] = _build()
                _state["library"] = _load(_state["path"])
            except Exception as error:  # no compiler, failed build, unloadable library: use the torch path
                _state["library"] = None
                warnings.warn(f"hjgames: compiled value kernel unavailable ({error}); using the slower torch path. "
                              "It needs a working C compiler ($CC, default cc); set HJGAMES_NATIVE=0 to silence "
                              "this.", RuntimeWarning, stacklevel=3)
        return _state["library"]


def library_name() -> str:
    """The loaded library's file name (a hash of source, compiler, flags and CPU), or "" where there is none."""
    return _state["path"].name if kernel() is not None else ""


def padded(width: int) -> int:
    """A width rounded up to the kernel's vector length."""
    return -(-width // LANES) * LANES


class TanhKernel:
    """A plain-tanh MLP's folded weights laid out for ``hj_value_gradient`` (float32, widths padded with zero
    units): first_t (R, K, H_0) = A_i^T, first (R, H_0, K padded), first_bias (R, H_0), hidden
    [(W_l (H_l, H_{l-1}), b_l)], output (O, H)."""

    def __init__(self, library, first: np.ndarray, first_bias: np.ndarray, hidden: list, output: np.ndarray,
                 output_bias: np.ndarray) -> None:
        self.library = library
        rows, width, inputs = first.shape
        self.passes, self.outputs, self.inputs = rows, output.shape[0], inputs
        self.rows = self.passes * self.outputs  # output rows per state (2 for a value network)
        widths = [width] + [w.shape[0] for w, _ in hidden]
        if len(widths) > MAX_LAYERS:
            raise ValueError(f"the kernel takes at most {MAX_LAYERS} hidden layers, got {len(widths)}")
        self.units = np.array(widths, dtype=np.intc)
        self.widths = np.array([padded(w) for w in widths], dtype=np.intc)
        pad = self.widths
        first_t = np.zeros((rows, inputs, pad[0]), np.float32)
        first_t[:, :, :width] = np.swapaxes(first, 1, 2)
        columns = padded(inputs)
        first_padded = np.zeros((rows, pad[0], columns), np.float32)
        first_padded[:, :width, :inputs] = first
        bias = np.zeros((rows, pad[0]), np.float32)
        bias[:, :width] = first_bias
        forward, backward, biases = [], [], []
        for layer, (weight, b) in enumerate(hidden, start=1):
            full = np.zeros((pad[layer], pad[layer - 1]), np.float32)
            full[:weight.shape[0], :weight.shape[1]] = weight
            forward.append(full.T.reshape(-1))
            backward.append(full.reshape(-1))
            padded_bias = np.zeros(pad[layer], np.float32)
            padded_bias[:b.shape[0]] = b
            biases.append(padded_bias)
        empty = np.zeros(1, np.float32)
        self.first_t, self.first, self.first_bias = first_t, first_padded, bias
        self.hidden_t = np.concatenate(forward) if forward else empty
        self.hidden = np.concatenate(backward) if backward else empty
        self.hidden_bias = np.concatenate(biases) if biases else empty
        self.output = np.zeros((self.outputs, pad[-1]), np.float32)
        self.output[:, :output.shape[1]] = output
        self.output_bias = np.ascontiguousarray(output_bias, dtype=np.float32)
        self._addresses: list[int] | None = None  # of the arrays above, taken on first use
        self._scratch = threading.local()  # per thread: batch-1 input and output buffers and their addresses

    def __call__(self, inputs: np.ndarray, gradient: bool = True) -> tuple[np.ndarray, np.ndarray | None]:
        """inputs (B, K) float32 -> (N (B, M), dN/dinputs (B, M, K) or None without ``gradient``) float32, M the
        output rows per state (:attr:`rows`)."""
        inputs = np.ascontiguousarray(inputs, dtype=np.float32)
        if inputs.ndim != 2 or inputs.shape[1] != self.inputs:
            raise ValueError(f"need inputs (B, {self.inputs}), got {inputs.shape}")
        count = inputs.shape[0]
        values = np.empty((count, self.rows), np.float32)
        gradients = np.empty((count, self.rows, self.inputs), np.float32) if gradient else None
        self.into(inputs, values, gradients)
        return values, gradients

    def into(self, inputs: np.ndarray, values: np.ndarray, gradient: np.ndarray | None) -> None:
        """The kernel on C-contiguous float32 arrays inputs (B, K), writing values (B, M) and gradient (B, M, K),
        or the values alone where ``gradient`` is None (no checks: the fast paths; :meth:`__call__` checks and
        allocates)."""
        status = self.library.hj_value_gradient(inputs.shape[0], self.inputs, self.passes, self.outputs,
                                                len(self.widths), *self._weight_addresses(), inputs.ctypes.data,
                                                values.ctypes.data, None if gradient is None else gradient.ctypes.data)
        if status != 0:
            raise RuntimeError("hj_value_gradient failed (bad sizes or out of memory)")

    def _weight_addresses(self) -> list[int]:
        """The addresses of the layout's arrays, in ``hj_value_gradient``'s order (taken once)."""
        if self.library is None:
            raise RuntimeError("the compiled value kernel is unavailable in this process")
        if self._addresses is None:
            self._addresses = [array.ctypes.data for array in (
                self.widths, self.units, self.first_t, self.first, self.first_bias, self.hidden_t, self.hidden,
                self.hidden_bias, self.output, self.output_bias)]
        return self._addresses

    def single(self, time_to_go: float, state: np.ndarray) -> np.ndarray:
        """dN/d[tau, x] (2, K) float32 at one input [tau, x] (a view of this thread's buffer: copy to keep it)."""
        scratch = self._scratch
        if not hasattr(scratch, "inputs"):
            scratch.inputs = np.empty((1, self.inputs), np.float32)
            scratch.values = np.empty((1, 2), np.float32)
            scratch.gradient = np.empty((1, 2, self.inputs), np.float32)
            scratch.addresses = [array.ctypes.data for array in (scratch.inputs, scratch.values, scratch.gradient)]
        scratch.inputs[0, 0], scratch.inputs[0, 1:] = time_to_go, state
        if self.library.hj_value_gradient(1, self.inputs, self.passes, self.outputs, len(self.widths),
                                          *self._weight_addresses(), *scratch.addresses) != 0:
            raise RuntimeError("hj_value_gradient failed (out of memory)")
        return scratch.gradient[0]

    def __getstate__(self) -> dict:
        """Picklable: the library handle, the weights' addresses and the buffers are renewed in the receiver."""
        return {**self.__dict__, "library": None, "_addresses": None, "_scratch": None}

    def __setstate__(self, state: dict) -> None:
        """The library of the receiving process, or None where it has none (FastValueFunction then falls back)."""
        self.__dict__.update(state)
        self.library = kernel()
        self._scratch = threading.local()


def tanh(values: np.ndarray) -> np.ndarray:
    """The kernel's float32 tanh elementwise (for tests)."""
    library = kernel()
    if library is None:
        raise RuntimeError("the compiled value kernel is unavailable")
    values = np.ascontiguousarray(values, dtype=np.float32)
    result = np.empty_like(values)
    library.hj_tanh(values.size, values.ctypes.data, result.ctypes.data)
    return result
