"""The results scripts (results/**/*.sh) run, with ``hjgames`` replaced by a recorder, only commands the CLI accepts."""

from __future__ import annotations

import importlib.util
import os
import shlex
import subprocess
from pathlib import Path

import pytest

from training.cli import build_parser
from training.commands.train import make_game_for
from training.learning.settings import settings_from_arguments

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = sorted(path for path in (ROOT / "results").rglob("*.sh") if path.name != "seeds_common.sh")
#: scripts that take arguments, and the arguments to run them with
ARGUMENTS = {"branch_seeds.sh": ["lane_change"], "branch_probe.sh": ["probe", "--learning-rate", "3e-3"]}

#: appends each call's arguments NUL-terminated, then END, in one write
END = "--end-of-recorded-command--"
RECORDER = '#!/bin/bash\nprintf "%s\\0" "$@" "$END" >> "$RECORDED_COMMANDS"\n'


@pytest.fixture(scope="module")
def parser():
    return build_parser()


def recorded_commands(script: Path, tmp_path: Path, *arguments: str) -> list[list[str]]:
    """The argument lists ``script`` passes to ``hjgames`` (and to ``python``), run with both replaced by a recorder."""
    recorder = tmp_path / "recorder"
    recorder.write_text(RECORDER)
    recorder.chmod(0o755)
    log = tmp_path / "commands.txt"
    environment = {**os.environ, "HJGAMES": str(recorder), "PYTHON": str(recorder), "RECORDED_COMMANDS": str(log),
                   "END": END, "DATA": str(tmp_path / "data"), "RUNS": str(tmp_path / "runs")}
    subprocess.run(["bash", str(script), *arguments], env=environment, check=True, timeout=60, capture_output=True)
    if not log.exists():
        return []
    commands, current = [], []
    for argument in log.read_text().split("\0")[:-1]:
        if argument == END:
            commands.append(current)
            current = []
        else:
            current.append(argument)
    return commands


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda path: str(path.relative_to(ROOT / "results")))
def test_a_results_script_runs_only_commands_the_cli_accepts(script, tmp_path, parser):
    """Each command parses, each training's flags make valid settings for its method and game, each module exists."""
    commands = recorded_commands(script, tmp_path, *ARGUMENTS.get(script.name, []))
    assert commands, f"{script} ran no hjgames command"
    for argv in commands:
        if argv[0] == "-m":  # $PYTHON -m module ...
            assert importlib.util.find_spec(argv[1]) is not None, f"{script}: no module {argv[1]}"
            continue
        try:
            args = parser.parse_args(argv)
        except SystemExit:
            pytest.fail(f"{script}: hjgames refuses {shlex.join(argv)}")
        if args.command in ("train", "data"):
            game = make_game_for(args.game, getattr(args, "types", None))
            if args.command == "train":
                settings_from_arguments(args.method, game, args)


def test_the_recorder_sees_a_refused_flag(tmp_path, parser):
    """The check can fail: a script passing a flag no command has is caught."""
    script = tmp_path / "bad.sh"
    script.write_text('H=${HJGAMES:-hjgames}\n$H train --game intersection --method sl --out x.pt --no-such-flag 1\n')
    (argv,) = recorded_commands(script, tmp_path)
    with pytest.raises(SystemExit):
        parser.parse_args(argv)
