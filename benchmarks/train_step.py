"""Training step speed: SL and HL steps with the explicit chain rule against autograd's double backward.

    python benchmarks/train_step.py [--game intersection] [--steps 300] [--rounds 3] [--threads 1]

One SL step = supervised value + costate loss on 512 trajectory points, backward, Adam; one HL step adds the HJI
residual and the boundary loss on 512 collocation points (the HL preset's sizes). The points are uniform in X_HJ
with random targets: the cost of a step does not depend on what is learned. "explicit" is the losses' default for a
ValueNetwork (``ValueNetwork.derivatives``); "autograd" wraps the same network in a plain module, which sends the
losses down their autograd path. The two alternate in rounds in one process (median per step); the last line
gives milliseconds per step and the ratios.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import torch

from controllers import ValueNetwork
from hjgames_env.games import make_game, sample_states, state_dim
from training.learning.losses import boundary_loss, hji_residual, reduce, supervised_losses


class AutogradOnly(torch.nn.Module):
    """The network behind a plain module: the losses then differentiate it by autograd."""

    def __init__(self, network: ValueNetwork) -> None:
        super().__init__()
        self.network = network

    def forward(self, time_to_go: torch.Tensor, state: torch.Tensor) -> torch.Tensor:
        return self.network(time_to_go, state)


def step_function(game, network, module, optimizer, method: str, batch: int, generator: torch.Generator):
    """A closure running one training step of ``method`` ("sl" or "hl") on ``module`` (the network or its wrapper)."""
    n = state_dim(game)
    rng = np.random.default_rng(0)
    states = torch.as_tensor(sample_states(game, "hj", 20 * batch, rng), dtype=torch.float32)
    times = torch.rand(20 * batch, generator=generator) * game.horizon
    values, costates = torch.randn(20 * batch, 2, generator=generator), torch.randn(20 * batch, 2, n,
                                                                                     generator=generator)

    def step() -> None:
        index = torch.randint(0, states.shape[0], (batch,), generator=generator)
        terms = supervised_losses(module, times[index], states[index], values[index], costates[index])
        if method == "hl":
            other = torch.randint(0, states.shape[0], (batch,), generator=generator)
            terms["residual"] = 0.01 * reduce(hji_residual(game, module, times[other], states[other]), "l1")
            terms["boundary"] = boundary_loss(game, module, states[other])
        total = sum(terms.values())
        optimizer.zero_grad(set_to_none=True)
        total.backward()
        optimizer.step()

    return step


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--game", default="intersection")
    parser.add_argument("--steps", type=int, default=300, help="steps per timed round")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    game = make_game(args.game)
    network = ValueNetwork(game, hidden=(64, 64, 64), activation="tanh", value_scale=100.0)
    optimizer = torch.optim.Adam(network.parameters(), lr=1e-4)
    generator = torch.Generator().manual_seed(args.seed)
    steps = {(method, path): step_function(game, network, module, optimizer, method, 512, generator)
             for method in ("sl", "hl") for path, module in (("explicit", network),
                                                             ("autograd", AutogradOnly(network)))}
    for step in steps.values():  # warm-up
        for _ in range(20):
            step()
    times = {key: [] for key in steps}
    for _ in range(args.rounds):
        for key, step in steps.items():
            start = time.perf_counter()
            for _ in range(args.steps):
                step()
            times[key].append(1e3 * (time.perf_counter() - start) / args.steps)
    median = {key: statistics.median(values) for key, values in times.items()}
    for (method, path), value in median.items():
        print(f"{method} step, {path}: {value:.2f} ms (rounds: {', '.join(f'{t:.2f}' for t in times[method, path])})")
    print(f"sl_step_ms={median['sl', 'explicit']:.3f} sl_step_ms_autograd={median['sl', 'autograd']:.3f} "
          f"hl_step_ms={median['hl', 'explicit']:.3f} hl_step_ms_autograd={median['hl', 'autograd']:.3f} "
          f"sl_speedup={median['sl', 'autograd'] / median['sl', 'explicit']:.2f} "
          f"hl_speedup={median['hl', 'autograd'] / median['hl', 'explicit']:.2f}")


if __name__ == "__main__":
    main()
