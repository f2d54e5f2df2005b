"""The ``hjgames`` command line: one subcommand per module, each exposing ``add_arguments`` and ``run``.

A subcommand module defines ``add_arguments(parser: argparse.ArgumentParser) -> None`` and
``run(args: argparse.Namespace) -> int``; it is imported only when its subcommand is used.

Run as a program, a user mistake (a bad value, a missing file, a busy or foreign folder) prints one line saying
what was wrong and exits with status 2; ``--debug`` shows the traceback instead. SIGINT/SIGTERM exit with 128 + the
signal number after saying what was kept. Called from Python with an explicit ``argv``, errors propagate as
exceptions.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import warnings

from training.runtime.atomic import FolderBusy
from training.runtime.interrupts import Interrupted
from training.runtime.ray_cluster import RayJobError

#: subcommand -> (module, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "demo": ("training.commands.demo", "roll out the intersection with a scripted policy; save a GIF"),
    "data": ("training.commands.data", "generate BVP ground-truth datasets"),
    "evaluate": ("training.commands.evaluate", "closed-loop evaluation of a checkpoint on a test set"),
    "train": ("training.commands.train", "train a value network with one of the five methods"),
    "pipeline": ("training.commands.pipeline", "data -> training -> evaluation -> report"),
    "dp": ("training.commands.dp", "grid dynamic programming for the intersection"),
    "belief": ("training.commands.belief", "incomplete-information belief-update experiment"),
    "baseline": ("training.commands.baseline", "RL baselines (PPO, SAC) on the same games"),
    "sweep": ("training.commands.sweep", "train a recipe over seeds and variants (locally or on Ray), a result row each"),
    "record": ("training.experiments.record", "evaluate a checkpoint into a results row; regenerate the results tables"),
    "benchmark": ("training.commands.benchmark", "score agents on the shipped reference sets (no BVP solve)"),
    "benchmark-sets": ("training.commands.benchmark_sets", "build the benchmark's reference sets from BVP test sets"),
}

#: exceptions that report a user mistake (bad input, a path that is missing, busy or holds something else) or a
#: job that could not run as asked (Ray missing, failed cluster tasks)
USER_ERRORS = (ValueError, OSError, FolderBusy, RayJobError)

DEBUG_HELP = "show the full traceback of an error"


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
    parser.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help=DEBUG_HELP)
    subparsers = parser.add_subparsers(dest="command", required=True)
    for name, module in _available().items():
        sub = subparsers.add_parser(name, help=COMMANDS[name][1], description=COMMANDS[name][1])
        module.add_arguments(sub)
        sub.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help=DEBUG_HELP)
        sub.set_defaults(run=module.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``hjgames`` and ``python -m training`` (``argv`` None: the command line, errors reported)."""
    args = build_parser().parse_args(argv)
    if argv is not None or getattr(args, "debug", False):
        return int(args.run(args) or 0)
    formatting = warnings.formatwarning
    warnings.formatwarning = lambda message, category, *_: f"hjgames {args.command}: warning: {message}\n"
    try:
        return int(args.run(args) or 0)
    except Interrupted as interrupt:
        print(f"hjgames {args.command}: {interrupt}", file=sys.stderr)
        return 128 + interrupt.signal_number
    except KeyboardInterrupt:  # before any handler was installed: nothing was written yet
        print(f"hjgames {args.command}: interrupted", file=sys.stderr)
        return 130
    except USER_ERRORS as error:
        print(f"hjgames {args.command}: error: {one_line(error)} (--debug shows the traceback)", file=sys.stderr)
        return 2
    finally:
        warnings.formatwarning = formatting


def one_line(error: BaseException) -> str:
    """The error's message on one line (its type when it has no message)."""
    text = " ".join(str(error).split())
    if isinstance(error, OSError) and error.filename is not None and error.strerror:
        text = f"{error.filename}: {error.strerror}"
    return text or type(error).__name__


if __name__ == "__main__":
    sys.exit(main())
