"""The compiled value kernel (controllers.native): equal to the torch path on every structure, width, depth and
game; its tanh; NaN propagation; fallbacks and clear errors when it cannot be used."""

from __future__ import annotations

import os
import pickle
import shutil

import numpy as np
import pytest
import torch

from controllers import FastValueFunction, ValueNetwork, native
from controllers.native import calibration
from hjgames_env.games import make_game, sample_states

pytestmark = pytest.mark.skipif(native.kernel() is None, reason="no C compiler: the kernel cannot be built")

GAMES = [("intersection", {}), ("intersection", {"types": ("a", "na")}), ("lane_change", {}), ("two_drones", {})]


def inputs(game, count, seed=0):
    rng = np.random.default_rng(seed)
    return rng.uniform(0.0, game.horizon, count), sample_states(game, "hj", count, rng, "uniform")


def structures(game):
    return ["shared", "player_input", "joint"] if game.symmetric else ["player_input", "joint"]


def test_tanh_matches_numpy_and_keeps_nan():
    """The kernel's float32 tanh (vector and scalar code) is within 1e-6 of float64 tanh, odd, and NaN-preserving."""
    x = np.concatenate([np.linspace(-12.0, 12.0, 40_001), [0.0, 1e-30, -1e-8, 7.9, 8.0, 1e4, -1e4, np.inf, -np.inf]])
    y = native.tanh(x.astype(np.float32)).astype(np.float64)
    np.testing.assert_allclose(y, np.tanh(x), rtol=0, atol=1e-6)
    assert np.all(np.abs(y) <= 1.0)
    saturated = np.abs(x) >= 9.0  # where float32 tanh is 1: exactly +-1, so 1 - h^2 = 0 as in torch
    np.testing.assert_array_equal(y[saturated], np.sign(x[saturated]))
    tail = native.tanh(np.array([9.0, -9.5, np.inf], np.float32))  # the scalar code (no whole vector)
    np.testing.assert_array_equal(tail, [1.0, -1.0, 1.0])
    np.testing.assert_array_equal(native.tanh(-x.astype(np.float32)), -native.tanh(x.astype(np.float32)))
    for count in (16, 17):  # NaN in the vector part and in the scalar tail
        values = np.zeros(count, np.float32)
        values[0] = values[-1] = np.nan
        result = native.tanh(values)
        assert np.isnan(result[0]) and np.isnan(result[-1]) and not np.isnan(result[1:-1]).any()


@pytest.mark.parametrize("name,parameters", GAMES)
def test_kernel_equals_torch_path(name, parameters):
    """Values and costates from the kernel equal the float32 torch path and float64 autograd, for every structure,
    with and without the terminal form, on odd widths (padded in the kernel) and a tanh input frequency."""
    torch.manual_seed(3)
    game = make_game(name, **parameters)
    time_to_go, state = inputs(game, 1003)
    for structure in structures(game):
        for hidden, terminal_form in (((64, 64, 64), False), ((20, 37), True), ((48,), False)):
            network = ValueNetwork(game, hidden=hidden, structure=structure, terminal_form=terminal_form,
                                   value_scale=7.0, input_frequency=2.0 if len(hidden) == 2 else 1.0)
            compiled = FastValueFunction(network, native=True)
            plain = FastValueFunction(network, native=False)
            assert compiled.kernel is not None and plain.kernel is None
            compiled.chunk = plain.chunk = 250  # several chunks, the last one partial
            values, costate = compiled.value_and_costate(time_to_go, state)
            plain_values, plain_costate = plain.value_and_costate(time_to_go, state)
            scale = np.abs(plain_costate).max()
            np.testing.assert_allclose(values, plain_values, rtol=1e-5, atol=1e-4)
            np.testing.assert_allclose(costate, plain_costate, rtol=0, atol=2e-5 * scale)
            exact_values, exact_costate = network.double().value_and_costate_torch(torch.as_tensor(time_to_go),
                                                                           torch.as_tensor(state))
            np.testing.assert_allclose(costate, exact_costate.numpy(), rtol=0, atol=5e-5 * scale)
            np.testing.assert_allclose(values, exact_values.numpy(), rtol=1e-5, atol=1e-4)
            for index in (0, 500):  # the batch-1 path runs the same kernel
                np.testing.assert_allclose(compiled.costate_single(time_to_go[index], state[index]), costate[index],
                                           rtol=1e-6, atol=1e-6 * scale)


@pytest.mark.parametrize("name,parameters", GAMES[:2] + GAMES[3:])
def test_values_alone_equal_the_values_with_gradients(name, parameters):
    """FastValueFunction.values (the kernel without its backward pass, or the torch forward) equals the values of
    value_and_costate, with and without the terminal form."""
    torch.manual_seed(5)
    game = make_game(name, **parameters)
    time_to_go, state = inputs(game, 301)
    for structure, terminal_form in zip(structures(game), (False, True, False)):
        network = ValueNetwork(game, hidden=(20, 37), structure=structure, terminal_form=terminal_form, value_scale=3.0)
        for backend in (True, False):
            function = FastValueFunction(network, native=backend)
            function.chunk = 100
            expected = function.value_and_costate(time_to_go, state)[0]
            np.testing.assert_allclose(function.values(time_to_go, state), expected, rtol=1e-6, atol=1e-6)


def test_kernel_forward_of_any_output_count_equals_float64():
    """One pass of O = 7 outputs (a costate head's shape): the kernel's values alone, and with gradients the
    gradient of every output, against the float64 folded forward and autograd."""
    from controllers.fast import FastMLP, kernel_layout
    from controllers.folded import fold_mlp, network_values
    from controllers.network import MLP

    torch.manual_seed(2)
    game = make_game("intersection")
    mlp = MLP(5, 7, (24, 40), "tanh", input_frequency=1.5)
    box = game.domains["hj"]
    center, half = torch.as_tensor(box.center), torch.as_tensor(box.half_width)
    with torch.no_grad():
        weights = fold_mlp(mlp, game.horizon, center, half, torch.linspace(0.5, 2.0, 7)).numpy()
    time_to_go, state = inputs(game, 77)
    physical = np.concatenate([time_to_go[:, None], state], axis=1)
    expected = network_values(weights, physical)
    reference = mlp.double()(torch.cat([torch.as_tensor(2.0 * time_to_go / game.horizon - 1.0)[:, None],
                                        (torch.as_tensor(state) - center) / half], dim=1))
    np.testing.assert_allclose(expected, (reference * torch.linspace(0.5, 2.0, 7).double()).detach().numpy(),
                               rtol=1e-12, atol=1e-12)
    for backend in (True, False):
        function = FastMLP(weights, native=backend)
        assert function.backend == ("native" if backend else "torch")
        np.testing.assert_allclose(function(time_to_go, state), expected, rtol=1e-5, atol=1e-5)
    values, gradient = kernel_layout(native.kernel(), weights)(physical.astype(np.float32))
    np.testing.assert_allclose(values, expected, rtol=1e-5, atol=1e-5)
    inputs_tensor = torch.as_tensor(physical).requires_grad_(True)
    outputs = network_values(weights.torch(torch.float64), inputs_tensor)
    for row in range(7):
        exact = torch.autograd.grad(outputs[:, row].sum(), inputs_tensor, retain_graph=True)[0].numpy()
        np.testing.assert_allclose(gradient[:, row], exact, rtol=1e-4, atol=1e-4 * np.abs(exact).max())


def test_kernel_with_adaptive_activation_and_every_block_size():
    """Adaptive tanh slopes are folded into the weights; batch sizes around the 32-state block and 4-row tile."""
    torch.manual_seed(4)
    game = make_game("intersection")
    network = ValueNetwork(game, adaptive=True)
    with torch.no_grad():
        for activation in network.mlp.activations:
            activation.slope.fill_(0.13)
    compiled, plain = FastValueFunction(network, native=True), FastValueFunction(network, native=False)
    for count in (1, 3, 4, 5, 31, 32, 33, 65):
        time_to_go, state = inputs(game, count, seed=count)
        np.testing.assert_allclose(compiled.value_and_costate(time_to_go, state)[1],
                                   plain.value_and_costate(time_to_go, state)[1], rtol=1e-4, atol=1e-5)


def test_nan_state_gives_nan_not_a_number():
    """A NaN in one state's input makes that state's values and costates NaN and leaves the others alone."""
    game = make_game("intersection")
    fast = FastValueFunction(ValueNetwork(game), native=True)
    time_to_go, state = inputs(game, 40)
    state[7, 1] = np.nan
    values, costate = fast.value_and_costate(time_to_go, state)
    assert np.isnan(values[7]).all() and np.isnan(costate[7]).all()
    assert np.isfinite(np.delete(values, 7, axis=0)).all() and np.isfinite(np.delete(costate, 7, axis=0)).all()


def test_infinite_state_with_padded_widths_matches_torch():
    """Padding units (width 60 -> 64) stay zero for an infinite input instead of turning inf * 0 into NaN."""
    torch.manual_seed(5)
    game = make_game("intersection")
    network = ValueNetwork(game, hidden=(60, 60))
    time_to_go, state = inputs(game, 5)
    state[1, 0], state[3, 3] = np.inf, -np.inf
    compiled, plain = FastValueFunction(network, native=True), FastValueFunction(network, native=False)
    for result, reference in zip(compiled.value_and_costate(time_to_go, state),
                                 plain.value_and_costate(time_to_go, state)):
        assert np.isfinite(reference).all()
        np.testing.assert_allclose(result, reference, rtol=1e-4, atol=1e-5)


def test_tensors_that_require_grad_are_accepted():
    """value_and_costate_torch takes tensors with requires_grad (detached), like the torch path."""
    game = make_game("intersection")
    fast = FastValueFunction(ValueNetwork(game), native=True)
    time_to_go, state = inputs(game, 8)
    state_tensor = torch.tensor(state, requires_grad=True)
    values, costate = fast.value_and_costate_torch(torch.tensor(time_to_go), state_tensor)
    np.testing.assert_allclose(costate.numpy(), fast.value_and_costate(time_to_go, state)[1], rtol=1e-6, atol=1e-7)


def test_default_uses_kernel_only_where_it_applies(monkeypatch):
    """native=None (the calibration told to prefer the kernel): kernel for float32 tanh on the CPU, torch otherwise;
    native=True on a relu network is an error."""
    monkeypatch.setenv(calibration.OVERRIDE, "native")
    game = make_game("intersection")
    assert FastValueFunction(ValueNetwork(game)).kernel is not None
    assert FastValueFunction(ValueNetwork(game), dtype=torch.float64).kernel is None
    assert FastValueFunction(ValueNetwork(game, activation="relu")).kernel is None
    with pytest.raises(ValueError, match="tanh network evaluated in float32"):
        FastValueFunction(ValueNetwork(game, activation="relu"), native=True)


def test_pickled_kernel_reloads():
    """A FastValueFunction with its kernel survives pickling (e.g. to vector-env workers) with equal results."""
    game = make_game("two_drones")
    fast = FastValueFunction(ValueNetwork(game), native=True)
    time_to_go, state = inputs(game, 100)
    copied = pickle.loads(pickle.dumps(fast))
    assert copied.kernel is not None
    np.testing.assert_array_equal(copied.value_and_costate(time_to_go, state)[1],
                                  fast.value_and_costate(time_to_go, state)[1])


def test_unpickled_where_no_kernel_falls_back_to_torch(monkeypatch):
    """A pickled FastValueFunction opened in a process without the kernel takes the torch path (same numbers)
    unless native=True was asked for."""
    game = make_game("intersection")
    monkeypatch.setenv(calibration.OVERRIDE, "native")
    fast, required = FastValueFunction(ValueNetwork(game)), FastValueFunction(ValueNetwork(game), native=True)
    time_to_go, state = inputs(game, 50)
    payload, required_payload = pickle.dumps(fast), pickle.dumps(required)
    monkeypatch.setattr(native, "kernel", lambda: None)
    copied = pickle.loads(payload)
    assert copied.kernel is None and copied.single_kernel is None and copied.chunk == 4096
    assert copied.backend == copied.single_backend == "torch"
    np.testing.assert_allclose(copied.value_and_costate(time_to_go, state)[1],
                               fast.value_and_costate(time_to_go, state)[1], rtol=1e-4, atol=1e-6)
    with pytest.raises(RuntimeError, match="unavailable in this process"):
        pickle.loads(required_payload)


def test_disabled_or_failing_build_falls_back_with_a_reason(monkeypatch, tmp_path):
    """HJGAMES_NATIVE=0 disables the kernel; a compiler that fails gives one warning and the torch path; native=True
    then raises."""
    game = make_game("intersection")
    monkeypatch.setenv("HJGAMES_NATIVE", "0")
    assert native.kernel() is None and FastValueFunction(ValueNetwork(game)).kernel is None
    monkeypatch.delenv("HJGAMES_NATIVE")
    monkeypatch.setattr(native, "_state", {})
    monkeypatch.setenv("HJGAMES_CACHE_DIR", str(tmp_path))
    monkeypatch.setenv("CC", str(tmp_path / "no-such-compiler"))
    with pytest.warns(RuntimeWarning, match="compiled value kernel unavailable"):
        assert native.kernel() is None
    assert FastValueFunction(ValueNetwork(game)).kernel is None
    with pytest.raises(RuntimeError, match="unavailable"):
        FastValueFunction(ValueNetwork(game), native=True)


def test_build_is_cached_atomic_and_readable(monkeypatch, tmp_path):
    """A fresh cache directory gets exactly one library, readable by other users (no temporary files left); a
    second build reuses it; a stale temporary file of a killed build is removed."""
    monkeypatch.setenv("HJGAMES_CACHE_DIR", str(tmp_path))
    stale = tmp_path / f"{native.BUILD_PREFIX}killed.so"
    stale.write_bytes(b"")
    os.utime(stale, (0, 0))
    first = native._build()
    modified = first.stat().st_mtime_ns
    assert native._build() == first and first.stat().st_mtime_ns == modified
    assert [path.name for path in tmp_path.iterdir()] == [first.name]
    assert first.stat().st_mode & 0o044 == 0o044


def test_compiler_with_arguments_and_unwritable_cache(monkeypatch, tmp_path):
    """CC may carry arguments; a cache directory that cannot be made falls back to a private temporary one."""
    blocker = tmp_path / "a-file"
    blocker.write_text("not a directory")
    monkeypatch.setenv("HJGAMES_CACHE_DIR", str(blocker / "cache"))
    monkeypatch.setenv("CC", f"{shutil.which('cc') or 'cc'} -w")
    library = native._build()
    assert library.exists() and not str(library).startswith(str(blocker))
    assert native._load(library).hj_value_gradient is not None


def test_portable_build_without_native_vectors_agrees():
    """Built for the baseline architecture (no -march=native: split vectors, the scalar tanh), the kernel gives
    the same numbers as the native build."""
    game = make_game("lane_change")
    fast = FastValueFunction(ValueNetwork(game, hidden=(32, 48)), native=True)
    portable = native._load(native._build(native.PORTABLE_FLAGS))
    layout = fast.kernel
    time_to_go, state = inputs(game, 77)
    batch = np.c_[time_to_go, state].astype(np.float32)
    layout.library, expected = portable, layout(batch)
    layout.library = native.kernel()
    for result, reference in zip(expected, layout(batch)):
        np.testing.assert_allclose(result, reference, rtol=1e-5, atol=1e-6)
    values = np.linspace(-9.0, 9.0, 1001, dtype=np.float32)
    result = np.empty_like(values)
    portable.hj_tanh(values.size, values.ctypes.data, result.ctypes.data)
    np.testing.assert_allclose(result, np.tanh(values.astype(np.float64)), rtol=0, atol=1e-6)


def cpu_flags() -> set[str]:
    """The CPU's feature flags as Linux lists them (empty elsewhere)."""
    try:
        lines = open("/proc/cpuinfo").read().splitlines()
    except OSError:
        return set()
    return set(next((line.split(":", 1)[1].split() for line in lines if line.startswith("flags")), []))


@pytest.mark.skipif(not {"avx2", "fma"} <= cpu_flags(), reason="the CPU has no AVX2 and FMA")
def test_avx2_build_agrees_with_float64_autograd(monkeypatch, tmp_path):
    """Built for x86-64-v3 (AVX2 and FMA, no AVX-512: 8-float vectors, true division in tanh), the kernel's values
    and costates agree with float64 autograd as the native build does."""
    monkeypatch.setenv(native.MARCH, "x86-64-v3")
    assert "-march=x86-64-v3" in native.build_flags() and "-march=native" not in native.build_flags()
    torch.manual_seed(6)
    game = make_game("intersection")
    network = ValueNetwork(game, hidden=(64, 40, 64), value_scale=3.0)
    layout = FastValueFunction(network, native=True).kernel
    layout.library = native._load(native._build())
    time_to_go, state = inputs(game, 101)
    values, gradient = layout(np.c_[time_to_go, state].astype(np.float32))
    exact_values, exact_costate = network.double().value_and_costate_torch(torch.as_tensor(time_to_go),
                                                                   torch.as_tensor(state))
    scale = np.abs(exact_costate.numpy()).max()
    np.testing.assert_allclose(values, exact_values.numpy(), rtol=1e-5, atol=1e-4)  # value_scale is folded in
    np.testing.assert_allclose(gradient[..., 1:], exact_costate.numpy(), rtol=0, atol=5e-5 * scale)
