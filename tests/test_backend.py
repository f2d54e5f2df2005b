"""Backend choice (controllers.native.calibration): the faster of two candidates, cached per machine and
installation, overridable; every backend of FastValueFunction agrees with float64 autograd."""

from __future__ import annotations

import time

import numpy as np
import pytest
import torch

from controllers import FastValueFunction, ValueNetwork, native
from controllers.native import calibration
from hjgames_env.games import make_game, sample_states

GAMES = ["intersection", "lane_change", "narrow_road", "two_drones"]


@pytest.fixture
def cache(monkeypatch, tmp_path):
    """An empty kernel and calibration cache, and no override."""
    monkeypatch.setenv("HJGAMES_CACHE_DIR", str(tmp_path))
    monkeypatch.delenv(calibration.OVERRIDE, raising=False)
    return tmp_path


def sleeper(seconds: float):
    return lambda: time.sleep(seconds)


def test_fastest_of_two_fakes():
    """Of a 0.2 ms and a 30 ms candidate, in either order, the 0.2 ms one is chosen (30 ms: more than the scheduling
    delays of a loaded CPU)."""
    assert calibration.fastest({"slow": sleeper(3e-2), "fast": sleeper(2e-4)}) == "fast"
    assert calibration.fastest({"fast": sleeper(2e-4), "slow": sleeper(3e-2)}) == "fast"


def test_choice_is_cached_per_key(cache):
    """A key's choice is timed once: later calls return it without timing, even where the speeds changed; another
    key is timed afresh."""
    calls = []
    counted = lambda name, seconds: lambda: (calls.append(name), time.sleep(seconds))  # noqa: E731
    assert calibration.choose("key", {"a": counted("a", 3e-2), "b": counted("b", 2e-4)}) == "b"
    assert (cache / calibration.CACHE_NAME).exists()
    calls.clear()
    assert calibration.choose("key", {"a": counted("a", 2e-4), "b": counted("b", 3e-2)}) == "b"
    assert calls == []
    assert calibration.choose("other", {"a": counted("a", 2e-4), "b": counted("b", 3e-2)}) == "a"


def test_override_names_the_backend(cache, monkeypatch):
    """HJGAMES_BACKEND picks the named candidate without timing; a name that is no candidate is ignored."""
    monkeypatch.setenv(calibration.OVERRIDE, "slow")
    assert calibration.choose("key", {"slow": sleeper(3e-2), "fast": sleeper(2e-4)}) == "slow"
    monkeypatch.setenv(calibration.OVERRIDE, "neither")
    assert calibration.choose("key", {"slow": sleeper(3e-2), "fast": sleeper(2e-4)}) == "fast"


def test_machine_key_holds_versions_and_parts(monkeypatch):
    """The key changes with the torch version, the CPU and the caller's parts."""
    key = calibration.machine_key("batched", [64, 64])
    assert calibration.machine_key("batched", [64, 64]) == key
    assert calibration.machine_key("batched", [64, 32]) != key
    monkeypatch.setattr(torch, "__version__", "0.0.0")
    assert calibration.machine_key("batched", [64, 64]) != key
    monkeypatch.undo()
    monkeypatch.setattr(calibration, "cpu_signature", lambda: "another CPU")
    assert calibration.machine_key("batched", [64, 64]) != key


@pytest.mark.skipif(native.kernel() is None, reason="no C compiler: the kernel cannot be built")
@pytest.mark.parametrize("winner", ["native", "torch"])
def test_value_function_keeps_the_calibrated_winner(cache, monkeypatch, winner):
    """FastValueFunction(native=None) uses the kernel exactly where calibration chose it, for the batched and the
    batch-1 path alike."""
    monkeypatch.setattr(calibration, "fastest", lambda candidates, repeats=5, margin=0.0: winner)
    fast = FastValueFunction(ValueNetwork(make_game("intersection")))
    assert fast.backend == fast.single_backend == winner
    assert (fast.kernel is not None) == (fast.single_kernel is not None) == (winner == "native")


@pytest.mark.skipif(native.kernel() is None, reason="no C compiler: the kernel cannot be built")
def test_override_reaches_the_value_function(cache, monkeypatch):
    """HJGAMES_BACKEND=torch keeps a float32 tanh network off the kernel; native puts it on."""
    network = ValueNetwork(make_game("intersection"))
    monkeypatch.setenv(calibration.OVERRIDE, "torch")
    assert FastValueFunction(network).kernel is None
    monkeypatch.setenv(calibration.OVERRIDE, "native")
    assert FastValueFunction(network).kernel is not None


def backends():
    """(name, FastValueFunction keywords, float32?) of every backend."""
    cases = [("torch float64", {"native": False, "dtype": torch.float64}, False),
             ("torch float32", {"native": False}, True)]
    if native.kernel() is not None:
        cases.append(("native", {"native": True}, True))
    return cases


@pytest.mark.parametrize("name", GAMES)
@pytest.mark.parametrize("backend,keywords,single_precision", backends(), ids=[case[0] for case in backends()])
def test_every_backend_agrees_with_float64_autograd(name, backend, keywords, single_precision):
    """Batched and batch-1 values and costates of each backend equal float64 autograd of the same network (to
    float32 rounding where the backend runs in float32), with the terminal form."""
    torch.manual_seed(7)
    game = make_game(name)
    network = ValueNetwork(game, hidden=(48, 48), terminal_form=True, value_scale=5.0)
    rng = np.random.default_rng(1)
    time_to_go = rng.uniform(0.0, game.horizon, 300)
    state = sample_states(game, "hj", 300, rng, "uniform")
    fast = FastValueFunction(network, **keywords)
    values, costate = fast.value_and_costate(time_to_go, state)
    exact_values, exact_costate = (part.numpy() for part in network.double().value_and_costate_torch(
        torch.as_tensor(time_to_go), torch.as_tensor(state)))
    tolerance = 5e-5 if single_precision else 1e-9
    scale = np.abs(exact_costate).max()
    np.testing.assert_allclose(values, exact_values, rtol=0, atol=tolerance * np.abs(exact_values).max())
    np.testing.assert_allclose(costate, exact_costate, rtol=0, atol=tolerance * scale)
    single = np.stack([fast.costate_single(time_to_go[i], state[i]) for i in range(0, 300, 50)])
    single_tolerance = tolerance if fast.single_backend == "native" else 1e-9
    np.testing.assert_allclose(single, exact_costate[::50], rtol=0, atol=single_tolerance * scale)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device")
def test_batched_values_on_cuda_equal_the_cpu():
    """FastValueFunction(device="cuda") takes numpy or CUDA tensors and gives the CPU torch path's numbers."""
    torch.manual_seed(8)
    game = make_game("two_drones")
    network = ValueNetwork(game, hidden=(32, 32))
    rng = np.random.default_rng(2)
    time_to_go, state = rng.uniform(0.0, game.horizon, 500), sample_states(game, "hj", 500, rng)
    on_gpu = FastValueFunction(network.to("cuda"), device="cuda")
    reference = FastValueFunction(network.cpu(), native=False).value_and_costate(time_to_go, state)
    for result, expected in zip(on_gpu.value_and_costate(time_to_go, state), reference):
        np.testing.assert_allclose(result, expected, rtol=1e-4, atol=1e-4 * np.abs(expected).max())
    values, costate = on_gpu.value_and_costate_torch(torch.as_tensor(time_to_go, device="cuda"),
                                                     torch.as_tensor(state, device="cuda"))
    assert values.device.type == costate.device.type == "cuda"


def test_a_near_tie_keeps_the_first_candidate():
    """With a 50 % margin a candidate 6x faster displaces the first, one 1.5x faster does not."""
    assert calibration.fastest({"first": sleeper(3e-3), "second": sleeper(2e-3)}, margin=0.5) == "first"
    assert calibration.fastest({"first": sleeper(6e-3), "second": sleeper(1e-3)}, margin=0.5) == "second"


def test_chunks_are_equal_and_a_multiple_of_the_threads():
    """A batch is cut into chunks of at most ``chunk`` rows, as many as a multiple of the thread count and of equal
    size, so no thread idles while another finishes a last chunk; the results come back in order."""
    torch.manual_seed(0)
    function = FastValueFunction(ValueNetwork(make_game("intersection")), native=False, threads=2)
    function.chunk = 100
    sizes = function._map_chunks(lambda rows: len(rows), np.arange(1001))
    assert sizes == [84] * 11 + [77]  # 11 chunks of 100 at most, rounded up to 12: 1001 / 12 -> 84 each
    np.testing.assert_array_equal(np.concatenate(function._map_chunks(lambda rows: rows, np.arange(1001))),
                                  np.arange(1001))
