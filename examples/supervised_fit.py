"""Fit a ValueNetwork briefly to BVP data (value + costate L1, the paper's SL loss) and save a checkpoint.

    python examples/supervised_fit.py --train data/intersection_a_a_train --out runs/sl_a_a/model.pt \
        [--seconds 180] [--seed 0]

A smoke-scale stand-in for ``hjgames train sl`` (training/learning/methods/sl.py owns the real method): one visible loop
of Adam steps on random minibatches of the BVP trajectory points, then ``controllers.checkpoint.save``.
Evaluate the result with ``hjgames evaluate --checkpoint runs/sl_a_a/model.pt --test-set ... --out ...``.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np
import torch
from tqdm import tqdm

from controllers import ValueNetwork, checkpoint
from hjgames_env.games import game_from_parameters
from training.groundtruth.dataset import Dataset
from training.learning.losses import supervised_losses


@dataclasses.dataclass(frozen=True)
class Args:
    train: str  # training set directory (training.groundtruth.dataset.Dataset.load)
    out: str  # checkpoint path to write
    seconds: float = 180.0  # wall-clock training budget
    batch: int = 2048  # trajectory points per Adam step
    learning_rate: float = 2e-3  # Adam, decayed 10x over the budget
    costate_weight: float = 1.0  # C2 in |V_hat - V| + C2 ||dV_hat/dx - lambda||
    seed: int = 0
    threads: int = 1  # torch threads (more spin-wait and slow down on a shared CPU)


def fit(dataset: Dataset, args: Args) -> tuple[ValueNetwork, dict]:
    """Adam on random minibatches of the converged BVP trajectory points for ``args.seconds``."""
    torch.manual_seed(args.seed)
    torch.set_num_threads(args.threads)
    rng = np.random.default_rng(args.seed)
    game = game_from_parameters(dataset.metadata["game"])
    used = dataset.converged.astype(bool)
    t, x = dataset.t[used], dataset.x[used]
    n = x.shape[-1]
    points = {
        "time_to_go": torch.as_tensor((game.horizon - t).reshape(-1), dtype=torch.float32),
        "state": torch.as_tensor(x.reshape(-1, n), dtype=torch.float32),
        "value": torch.as_tensor(dataset.value[used].reshape(-1, 2), dtype=torch.float32),
        "costate": torch.as_tensor(dataset.costate[used].reshape(-1, 2, n), dtype=torch.float32),
    }
    count = len(points["state"])
    scale = max(float(points["value"].abs().mean()), 1e-3)
    network = ValueNetwork(game, value_scale=scale)
    optimizer = torch.optim.Adam(network.parameters(), lr=args.learning_rate)
    print(f"{game.name} {getattr(game, 'types', '')}: {used.sum()} trajectories, {count} points, "
          f"value scale {scale:.1f}")
    start, steps, history = time.perf_counter(), 0, []
    with tqdm(total=int(args.seconds), unit="s") as bar:
        while (elapsed := time.perf_counter() - start) < args.seconds:
            for group in optimizer.param_groups:
                group["lr"] = args.learning_rate * 0.1 ** (elapsed / args.seconds)
            index = torch.as_tensor(rng.integers(0, count, args.batch))
            losses = supervised_losses(network, points["time_to_go"][index], points["state"][index],
                                       points["value"][index], points["costate"][index])
            loss = losses["value"] + args.costate_weight * losses["costate"]
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            steps += 1
            if steps % 20 == 1:
                history.append({"step": steps, "value_l1": float(losses["value"].detach()),
                                "costate_l2": float(losses["costate"].detach())})
                bar.set_postfix(value=f"{history[-1]['value_l1']:.2f}", costate=f"{history[-1]['costate_l2']:.2f}")
            bar.update(min(int(time.perf_counter() - start), int(args.seconds)) - bar.n)
    wall = time.perf_counter() - start
    print(f"{steps} Adam steps in {wall:.0f} s; last value L1 {history[-1]['value_l1']:.3f}, "
          f"costate L2 {history[-1]['costate_l2']:.3f}")
    return network.eval(), {
        "method": "supervised (examples/supervised_fit.py)", "settings": dataclasses.asdict(args),
        "data": {"train": args.train, "trajectories": int(used.sum()), "points": count,
                 "data_metadata": dataset.metadata}, "wall_s": wall, "steps": steps, "history": history[-20:]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    for field in dataclasses.fields(Args):
        if field.default is dataclasses.MISSING:
            parser.add_argument(f"--{field.name.replace('_', '-')}", required=True)
        else:
            parser.add_argument(f"--{field.name.replace('_', '-')}", type=type(field.default), default=field.default)
    args = Args(**vars(parser.parse_args()))
    network, metadata = fit(Dataset.load(args.train, allow_partial=True), args)
    print(f"wrote {checkpoint.save(args.out, network, metadata)}")


if __name__ == "__main__":
    main()
