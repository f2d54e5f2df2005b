"""Benchmark of value-policy decisions and closed-loop evaluation (intersection, 3x64 tanh network).

    python benchmarks/policy.py [--seed 0] [--inductor]
    HJGAMES_MARCH=x86-64-v3 python benchmarks/policy.py     # the kernel built for AVX2 without AVX-512

Batch-1 decisions (both players' controls per decision) and the evaluation run on one thread
(torch.set_num_threads(1)); batched controls are timed on one thread and on all cores (FastValueFunction's
default: the backend its calibration chose, chunks shared by a thread pool, controls computed in the chunks)
and, in the same run, on the torch path (native=False) and by torch autograd of the same network on the same
threads. Figures that are compared are timed in turn, ``--repeats`` rounds, medians. ``--inductor`` also times
the torch path's chunk compiled by ``torch.compile`` (one thread, against the kernel and the plain torch path).
Last line: ``decisions_per_s_batch1=... states_per_s_batched=... eval_600_rollouts_s=... batch1_vs_autograd=...
batched_vs_autograd=... backend_vs_torch_path=...``. On a shared machine the figures are lower bounds; the
ratios hold better.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import numpy as np
import torch

from controllers import ValueNetwork, ValuePolicy
from controllers import native
from controllers.fast import FastValueFunction
from hjgames_env.games import make_game, sample_states
from hjgames_env.simulator import rollout
from training.experiments.evaluation import EvaluationSettings, evaluate
from training.groundtruth.dataset import Dataset


def timed(function, repeats: int = 3) -> float:
    """Median wall time of ``function()`` over ``repeats`` runs (after one warm-up)."""
    return timed_in_turn([function], repeats)[0]


def timed_in_turn(functions: list, repeats: int = 3) -> list[float]:
    """Median wall time of each function over ``repeats`` rounds that run them in turn (after one warm-up each),
    so a load burst on a shared CPU slows all of them."""
    for function in functions:
        function()
    times: list[list[float]] = [[] for _ in functions]
    for _ in range(repeats):
        for function, measured in zip(functions, times):
            start = time.perf_counter()
            function()
            measured.append(time.perf_counter() - start)
    return [statistics.median(measured) for measured in times]


def inductor_states_per_second(fast: FastValueFunction, count: int = 8192, repeats: int = 7) -> dict[str, float]:
    """One thread, one chunk of ``count`` states, network and gradient only: the kernel (where built), the torch
    path and the torch path compiled by ``torch.compile`` (inductor; compile time excluded)."""
    rng = np.random.default_rng(1)
    box = fast.game.domains["hj"]
    state = rng.uniform(np.asarray(box.low), np.asarray(box.high), (count, fast.state_dim))
    time_to_go = rng.uniform(0.0, fast.horizon, count)
    tensors = torch.from_numpy(time_to_go).float(), torch.from_numpy(state).float()
    compiled = torch.compile(fast._network_and_gradient, dynamic=False)
    functions = {"torch": lambda: fast._network_and_gradient(*tensors), "inductor": lambda: compiled(*tensors)}
    layout = fast.kernel or fast.single_kernel
    if layout is not None:
        inputs = np.c_[time_to_go, state].astype(np.float32)
        functions["kernel"] = lambda: layout(inputs)
    with torch.inference_mode():
        start = time.perf_counter()
        compiled(*tensors)
        compile_seconds = time.perf_counter() - start
        times = timed_in_turn(list(functions.values()), repeats)
    return {**{name: count / seconds for name, seconds in zip(functions, times)}, "compile_s": compile_seconds}


@torch.jit.script
def scripted_costate(inputs: torch.Tensor, first: torch.Tensor, first_bias: torch.Tensor,
                     hidden: list[torch.Tensor], hidden_bias: list[torch.Tensor], output: torch.Tensor) -> torch.Tensor:
    """TorchScript version of the hand-derived tanh gradient for one state (both ego passes): (R, n + 1)."""
    h = torch.tanh(torch.matmul(first, inputs) + first_bias)  # (R, H)
    derivatives = [1.0 - h * h]
    for index in range(len(hidden)):
        h = torch.tanh(torch.matmul(h, hidden[index].t()) + hidden_bias[index])
        derivatives.append(1.0 - h * h)
    seed = output * derivatives[-1]
    for index in range(len(hidden) - 1, -1, -1):
        seed = torch.matmul(seed, hidden[index]) * derivatives[index]
    return torch.matmul(seed.unsqueeze(1), first).squeeze(1)


def synthetic_test_set(game, policy, x0: np.ndarray, dt: float) -> Dataset:
    """A 600-state test set shaped like a BVP one (trajectories of the policy itself, 0.01 s grid)."""
    result = rollout(game, policy.controls, x0, dt=dt)
    times = np.broadcast_to(result.times, result.states.shape[:2])
    values, costate = policy.value_and_costate((game.horizon - times).reshape(-1),
                                               result.states.reshape(-1, x0.shape[1]))
    count, steps = result.states.shape[:2]
    return Dataset(t=times.copy(), x=result.states, value=values.reshape(count, steps, 2),
                   costate=costate.reshape(count, steps, 2, -1),
                   control=game.optimal_control(result.states.reshape(-1, x0.shape[1]), costate).reshape(
                       count, steps, 2, -1),
                   collision=result.collision, converged=np.ones(count, bool), x0=x0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--decisions", type=int, default=20000)
    parser.add_argument("--batch", type=int, default=200000)
    parser.add_argument("--repeats", type=int, default=5, help="timed rounds of each compared call (median)")
    parser.add_argument("--inductor", action="store_true", help="also time torch.compile (inductor) of the chunk")
    args = parser.parse_args()
    torch.manual_seed(args.seed)
    game = make_game("intersection")
    network = ValueNetwork(game, hidden=(64, 64, 64), activation="tanh", value_scale=100.0)
    policy = ValuePolicy(network)
    rng = np.random.default_rng(args.seed)
    states = sample_states(game, "gt", args.decisions, rng)
    taus = rng.uniform(0.0, game.horizon, args.decisions)
    torch.set_num_threads(1)
    autograd = ValuePolicy(network, fast=False)
    count = min(2000, args.decisions)
    single, reference = timed_in_turn([  # seconds for all decisions (fast) and for the first count (autograd)
        lambda: [policy.joint_controls(t, x) for t, x in zip(taus, states)],
        lambda: [autograd.joint_controls(t, x) for t, x in zip(taus[:count], states[:count])]], 3)
    weights = policy.value_function.numpy_weights.torch(torch.float32)
    hidden = [w for w, _ in weights.hidden]
    biases = [b for _, b in weights.hidden]
    tensors = [torch.tensor([t, *x], dtype=torch.float32) for t, x in zip(taus[:count], states[:count])]
    with torch.inference_mode():
        scripted = timed(lambda: [scripted_costate(z, weights.first, weights.first_bias, hidden,
                                                   biases, weights.output[0]) for z in tensors], 1)
    print(f"batch 1, 1 thread: fast ({policy.value_function.single_backend}) {args.decisions / single:,.0f} "
          f"decisions/s; "
          f"autograd {count / reference:,.0f}; TorchScript hand-derived costate only {count / scripted:,.0f}")

    batch_states = sample_states(game, "hj", args.batch, rng)
    batch_taus = rng.uniform(0.0, game.horizon, args.batch)
    value_function = policy.value_function
    target = os.environ.get(native.MARCH) or "native"
    print(f"backends: batched {value_function.backend}, batch-1 {value_function.single_backend} "
          f"(kernel {native.library_name() or 'not built'}, -march={target})")
    one_thread = ValuePolicy(FastValueFunction(network, threads=1))
    torch_path = ValuePolicy(FastValueFunction(network, native=False))
    threads = value_function.threads
    small = min(20000, args.batch)

    def autograd_controls():
        torch.set_num_threads(threads)  # autograd on the same threads as the thread pool
        try:
            autograd.controls(batch_taus[:small], batch_states[:small])
        finally:
            torch.set_num_threads(1)

    batched, batched_one, batched_torch, batched_autograd = timed_in_turn([
        lambda: policy.controls(batch_taus, batch_states), lambda: one_thread.controls(batch_taus, batch_states),
        lambda: torch_path.controls(batch_taus, batch_states), autograd_controls], args.repeats)
    batched_autograd *= args.batch / small
    print(f"batched (B={args.batch}), {value_function.backend}: {args.batch / batched:,.0f} states/s on {threads} "
          f"threads, {args.batch / batched_one:,.0f} on 1; torch path {args.batch / batched_torch:,.0f} on {threads} "
          f"threads (default / torch path = {batched_torch / batched:.2f}x); autograd ({threads} threads) "
          f"{args.batch / batched_autograd:,.0f}")
    if args.inductor:
        rates = inductor_states_per_second(FastValueFunction(network, native=None))
        print("one chunk of 8,192 states, 1 thread, network and gradient: " + ", ".join(
            f"{name} {rate:,.0f} states/s" for name, rate in rates.items() if name != "compile_s")
              + f" (torch.compile took {rates['compile_s']:.1f} s)")

    x0 = sample_states(game, "gt", 600, rng)
    settings = EvaluationSettings()
    rollouts = timed(lambda: rollout(game, policy.controls, x0, dt=settings.dt, samples=settings.samples))
    test_set = synthetic_test_set(game, policy, x0, dt=0.01)
    full = timed(lambda: evaluate(policy, test_set, settings), 1)
    print(f"600 closed-loop rollouts (dt {settings.dt}, {settings.samples} samples/step): {rollouts:.3f} s; "
          f"full evaluation incl. MAEs on {test_set.x.shape[1]}-point trajectories: {full:.3f} s")
    print(f"decisions_per_s_batch1={args.decisions / single:.1f} states_per_s_batched={args.batch / batched:.1f} "
          f"eval_600_rollouts_s={rollouts:.4f} batch1_vs_autograd={(args.decisions / single) / (count / reference):.2f} "
          f"batched_vs_autograd={batched_autograd / batched:.2f} backend_vs_torch_path={batched_torch / batched:.3f}")


if __name__ == "__main__":
    main()
