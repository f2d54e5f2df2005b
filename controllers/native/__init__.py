"""The compiled value kernel (``value_kernel.c``): built on first use with the system C compiler, loaded by ctypes.

The shared library is cached under ``$HJGAMES_CACHE_DIR`` (default ``$XDG_CACHE_HOME/hjgames`` or
``~/.cache/hjgames``), named by a hash of the source, the compiler, its flags and the CPU (it is built with
``-march=native``), and written atomically. ``HJGAMES_NATIVE=0`` disables it; ``CC`` picks the compiler. Where no
compiler works, :func:`kernel` returns None (with one warning saying why) and callers use the torch path.
ctypes releases the GIL during the call, so Python threads run chunks in parallel.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import platform
import subprocess
import tempfile
import threading
import warnings
from pathlib import Path

import numpy as np

SOURCE = Path(__file__).with_name("value_kernel.c")
PORTABLE_FLAGS = ("-O2", "-ffp-contract=fast", "-fPIC", "-shared", "-std=c11")  # no -march: the generic code
FLAGS = ("-O3", "-march=native", "-mprefer-vector-width=512", "-ffp-contract=fast", "-fno-math-errno", "-fPIC", "-shared",
         "-std=c11")
LANES = 16  # widths are padded to a multiple of this (the kernel's vector length in floats)

_lock = threading.Lock()
_state: dict = {}


def cache_directory() -> Path:
    """Where compiled kernels are kept."""
    if os.environ.get("HJGAMES_CACHE_DIR"):
        return Path(os.environ["HJGAMES_CACHE_DIR"])
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "hjgames"


def _cpu_signature() -> str:
    """The CPU the library is built for (-march=native): model and feature flags where Linux says them."""
    try:
        lines = Path("/proc/cpuinfo").read_text().splitlines()
        wanted = [line for line in lines if line.startswith(("model name", "flags", "Features", "CPU part"))]
        return "\n".join(sorted(set(wanted)))
    except OSError:
        return platform.processor() + platform.machine()


def _compiler() -> str:
    return os.environ.get("CC", "cc")


def _build(flags: tuple[str, ...] = FLAGS) -> Path:
    """Compile the kernel with ``flags`` (or find it in the cache) and return the library's path; raises with the
    compiler's message on failure."""
    compiler = _compiler()
    version = subprocess.run([compiler, "--version"], capture_output=True, text=True, timeout=60, check=True).stdout
    key = hashlib.sha256("\0".join([SOURCE.read_text(), compiler, version, " ".join(flags), _cpu_signature(),
                                    platform.machine()]).encode()).hexdigest()[:16]
    directory = cache_directory()
    library = directory / f"value_kernel-{key}.so"
    if library.exists():
        return library
    directory.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(suffix=".so", dir=directory)
    os.close(handle)
    try:
        result = subprocess.run([compiler, *flags, str(SOURCE), "-o", temporary], capture_output=True, text=True,
                                timeout=300)
        if result.returncode != 0:
            raise RuntimeError(f"{compiler} failed: {result.stderr.strip()[-2000:]}")
        os.replace(temporary, library)  # atomic: concurrent builders leave one complete file
    finally:
        if os.path.exists(temporary):
            os.unlink(temporary)
    return library


def _load(path: Path):
    library = ctypes.CDLL(str(path))
    pointer = ctypes.POINTER
    float_p, int_p = pointer(ctypes.c_float), pointer(ctypes.c_int)
    library.hj_value_gradient.argtypes = [ctypes.c_int] * 5 + [int_p] + [float_p] * 11
    library.hj_value_gradient.restype = ctypes.c_int
    library.hj_tanh.argtypes = [ctypes.c_int, float_p, float_p]
    library.hj_tanh.restype = None
    return library


def kernel():
    """The loaded library, or None where it is disabled or cannot be built (warned once, with the reason)."""
    if os.environ.get("HJGAMES_NATIVE", "1") == "0":
        return None
    with _lock:
        if "library" not in _state:
            try:
                _state["library"] = _load(_build())
            except Exception as error:  # no compiler, failed build, unloadable library: use the torch path
                _state["library"] = None
                warnings.warn(f"hjgames: compiled value kernel unavailable ({error}); using the slower torch path. "
                              "Install a C compiler (e.g. gcc) or set HJGAMES_NATIVE=0 to silence this.",
                              RuntimeWarning, stacklevel=3)
        return _state["library"]


def _pointer(array: np.ndarray):
    return array.ctypes.data_as(ctypes.POINTER(ctypes.c_float))


def padded(width: int) -> int:
    """A width rounded up to the kernel's vector length."""
    return -(-width // LANES) * LANES


class TanhKernel:
    """A plain-tanh MLP's folded weights laid out for ``hj_value_gradient`` (float32, widths padded with zero
    units): first_t (R, K, H_0) = A_i^T, first (R, H_0, K padded), first_bias (R, H_0), hidden [(W_l (H_l, H_{l-1}), b_l)], output (O, H)."""

    def __init__(self, library, first: np.ndarray, first_bias: np.ndarray, hidden: list, output: np.ndarray,
                 output_bias: np.ndarray) -> None:
        self.library = library
        rows, width, inputs = first.shape
        self.passes, self.outputs, self.inputs = rows, output.shape[0], inputs
        if self.passes * self.outputs != 2:
            raise ValueError(f"need passes x outputs = 2, got {self.passes} x {self.outputs}")
        widths = [width] + [w.shape[0] for w, _ in hidden]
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

    def __call__(self, inputs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """inputs (B, K) float32 -> (N (B, 2), dN/dinputs (B, 2, K)) float32."""
        inputs = np.ascontiguousarray(inputs, dtype=np.float32)
        count = inputs.shape[0]
        if inputs.ndim != 2 or inputs.shape[1] != self.inputs:
            raise ValueError(f"need inputs (B, {self.inputs}), got {inputs.shape}")
        values = np.empty((count, 2), np.float32)
        gradient = np.empty((count, 2, self.inputs), np.float32)
        status = self.library.hj_value_gradient(
            count, self.inputs, self.passes, self.outputs, len(self.widths),
            self.widths.ctypes.data_as(ctypes.POINTER(ctypes.c_int)), _pointer(self.first_t),
            _pointer(self.first), _pointer(self.first_bias), _pointer(self.hidden_t), _pointer(self.hidden), _pointer(self.hidden_bias),
            _pointer(self.output), _pointer(self.output_bias), _pointer(inputs), _pointer(values), _pointer(gradient))
        if status != 0:
            raise RuntimeError("hj_value_gradient failed (bad sizes or out of memory)")
        return values, gradient

    def __getstate__(self) -> dict:
        """Picklable: the library handle is reloaded in the receiving process."""
        return {**self.__dict__, "library": None}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self.library = kernel()
        if self.library is None:
            raise RuntimeError("the compiled value kernel is unavailable in this process")


def tanh(values: np.ndarray) -> np.ndarray:
    """The kernel's float32 tanh elementwise (for tests)."""
    library = kernel()
    if library is None:
        raise RuntimeError("the compiled value kernel is unavailable")
    values = np.ascontiguousarray(values, dtype=np.float32)
    result = np.empty_like(values)
    library.hj_tanh(values.size, _pointer(values), _pointer(result))
    return result
