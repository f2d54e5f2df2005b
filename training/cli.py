"""The ``hjgames`` command line: one subcommand per module, each exposing ``add_arguments`` and ``run``.

A subcommand module defines ``add_arguments(parser: argparse.ArgumentParser) -> None`` and
``run(args: argparse.Namespace) -> int``; it is imported only when its subcommand is used.
"""

from __future__ import annotations

import argparse
import importlib
import sys

#: subcommand -> (module, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "demo": ("training.commands.demo", "roll out the intersection with a scripted policy; save a GIF"),
    "data": ("training.commands.data", "generate BVP ground-truth datasets"),
    "evaluate": ("training.commands.evaluate", "closed-loop evaluation of a checkpoint on a test set"),
    "train": ("training.commands.train", "train a value network (pinn, sl, hl, vh, el)"),
    "pipeline": ("training.commands.pipeline", "data -> training -> evaluation -> report"),
    "dp": ("training.commands.dp", "grid dynamic programming for the intersection"),
    "belief": ("training.commands.belief", "incomplete-information belief-update experiment"),
    "baseline": ("training.commands.baseline", "RL baselines (PPO, SAC) on the same games"),
    "record": ("training.record", "evaluate a checkpoint into a results row; regenerate the results tables"),
}


def _available() -> dict[str, object]:
    modules = {}
    for name, (module_name, _) in COMMANDS.items():
        try:
            modules[name] = importlib.import_module(module_name)
        except ModuleNotFoundError as error:
            if error.name != module_name:
                raise
    return modules


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser with every available subcommand."""
    parser = argparse.ArgumentParser(prog="hjgames", description=__doc__.splitlines()[0])
    subparsers = parser.add_subparsers(dest="command", required=True)
    for name, module in _available().items():
        sub = subparsers.add_parser(name, help=COMMANDS[name][1], description=COMMANDS[name][1])
        module.add_arguments(sub)
        sub.set_defaults(run=module.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``hjgames`` and ``python -m training``."""
    args = build_parser().parse_args(argv)
    return int(args.run(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
