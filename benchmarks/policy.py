"""Benchmark of value-policy decisions and closed-loop evaluation (intersection, 3x64 tanh network).

    python benchmarks/policy.py [--seed 0]

Batch-1 decisions (both players' controls per decision) and the evaluation run on one thread
(torch.set_num_threads(1)); batched controls are timed on one thread and on all cores (FastValueFunction's
default: the compiled kernel of controllers.native where it builds, chunks of 4,096 states shared by a thread
pool, controls computed in the chunks) and, in the same run, on the torch path (native=False); the last line
gives the default's all-cores figure. Last line:
``decisions_per_s_batch1=... states_per_s_batched=... eval_600_rollouts_s=...``. On a shared machine the
figures are lower bounds.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import torch

from controllers import ValueNetwork, ValuePolicy
from controllers.fast import FastValueFunction
from hjgames_env.games import make_game, sample_states
from hjgames_env.simulator import rollout
from training.evaluation import EvaluationSettings, evaluate


def timed(function, repeats: int = 3) -> float:
    """Median wall time of ``function()`` over ``repeats`` runs (after one warm-up)."""
    function()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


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


def synthetic_test_set(game, policy, x0: np.ndarray, dt: float) -> dict:
    """A 600-state test set shaped like a BVP one (trajectories of the policy itself, 0.01 s grid)."""
    result = rollout(game, policy.controls, x0, dt=dt)
    times = np.broadcast_to(result.times, result.states.shape[:2])
    values, costate = policy.value_and_costate((game.horizon - times).reshape(-1),
                                               result.states.reshape(-1, x0.shape[1]))
    count, steps = result.states.shape[:2]
    return {"t": times.copy(), "x": result.states, "value": values.reshape(count, steps, 2),
            "costate": costate.reshape(count, steps, 2, -1),
            "control": game.optimal_control(result.states.reshape(-1, x0.shape[1]), costate).reshape(
                count, steps, 2, -1),
            "collision": result.collision, "converged": np.ones(count, bool), "x0": x0}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--decisions", type=int, default=20000)
    parser.add_argument("--batch", type=int, default=200000)
    parser.add_argument("--repeats", type=int, default=5, help="timed repeats of each batched call (median)")
    args = parser.parse_args()
    torch.manual_seed(args.seed)
    game = make_game("intersection")
    network = ValueNetwork(game, hidden=(64, 64, 64), activation="tanh", value_scale=100.0)
    policy = ValuePolicy(network)
    rng = np.random.default_rng(args.seed)
    states = sample_states(game, "gt", args.decisions, rng)
    taus = rng.uniform(0.0, game.horizon, args.decisions)
    torch.set_num_threads(1)
    single = timed(lambda: [policy.joint_controls(t, x) for t, x in zip(taus, states)])
    autograd = ValuePolicy(network, fast=False)
    count = min(2000, args.decisions)
    reference = timed(lambda: [autograd.joint_controls(t, x) for t, x in zip(taus[:count], states[:count])], 1)
    weights = policy.value_function.torch_weights
    hidden = [w for w, _, _ in weights.hidden]
    biases = [b for _, _, b in weights.hidden]
    tensors = [torch.tensor([t, *x], dtype=torch.float32) for t, x in zip(taus[:count], states[:count])]
    with torch.inference_mode():
        scripted = timed(lambda: [scripted_costate(z, weights.first, weights.first_bias, hidden,
                                                   biases, weights.output[0]) for z in tensors], 1)
    print(f"batch 1, 1 thread: fast (numpy, hand-derived) {args.decisions / single:,.0f} decisions/s; "
          f"autograd {count / reference:,.0f}; TorchScript hand-derived costate only {count / scripted:,.0f}")

    batch_states = sample_states(game, "hj", args.batch, rng)
    batch_taus = rng.uniform(0.0, game.horizon, args.batch)
    kernel = "compiled kernel" if policy.value_function.kernel is not None else "torch path (no compiled kernel)"
    batched = timed(lambda: policy.controls(batch_taus, batch_states), args.repeats)
    one_thread = ValuePolicy(FastValueFunction(network, threads=1))
    batched_one = timed(lambda: one_thread.controls(batch_taus, batch_states), args.repeats)
    torch_path = ValuePolicy(FastValueFunction(network, native=False))
    batched_torch = timed(lambda: torch_path.controls(batch_taus, batch_states), args.repeats)
    batched_autograd = timed(lambda: autograd.controls(batch_taus[:20000], batch_states[:20000]), 1)
    threads = policy.value_function.threads
    print(f"batched (B={args.batch}), {kernel}: {args.batch / batched:,.0f} states/s on {threads} threads, "
          f"{args.batch / batched_one:,.0f} on 1; torch path {args.batch / batched_torch:,.0f} on {threads} threads "
          f"(kernel / torch = {batched_torch / batched:.2f}x); autograd (1 thread) {20000 / batched_autograd:,.0f}")

    x0 = sample_states(game, "gt", 600, rng)
    settings = EvaluationSettings()
    rollouts = timed(lambda: rollout(game, policy.controls, x0, dt=settings.dt, samples=settings.samples))
    test_set = synthetic_test_set(game, policy, x0, dt=0.01)
    full = timed(lambda: evaluate(policy, test_set, settings), 1)
    print(f"600 closed-loop rollouts (dt {settings.dt}, {settings.samples} samples/step): {rollouts:.3f} s; "
          f"full evaluation incl. MAEs on {test_set['x'].shape[1]}-point trajectories: {full:.3f} s")
    print(f"decisions_per_s_batch1={args.decisions / single:.1f} states_per_s_batched={args.batch / batched:.1f} "
          f"eval_600_rollouts_s={rollouts:.4f}")


if __name__ == "__main__":
    main()
