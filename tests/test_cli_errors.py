"""The command line: one line for a user mistake (traceback with --debug), validated counts, sizes and steps,
the validation set, training runs that refuse a used output or changed settings."""

from __future__ import annotations

import sys

import numpy as np
import pytest

from training import cli
from training.groundtruth import data as data_module
from training.cli import build_parser


def main(argv: list[str], monkeypatch) -> int:
    """``hjgames ARGV`` as run from a shell (errors reported, not raised)."""
    monkeypatch.setattr(sys, "argv", ["hjgames", *argv])
    return cli.main()


def error_lines(capsys) -> list[str]:
    return [line for line in capsys.readouterr().err.splitlines() if line.strip()]


@pytest.mark.parametrize("argv, message", [
    (["data", "--game", "nope", "--out", "{tmp}/d"], "unknown game 'nope'"),
    (["data", "--types", "a,x", "--out", "{tmp}/d"], "types must be two of"),
    (["data", "--states", "{tmp}/missing.npy", "--out", "{tmp}/d"], "missing.npy: no such file"),
    (["data", "--guess-checkpoint", "{tmp}/missing.pt", "--out", "{tmp}/d"], "missing.pt: no such file"),
    (["evaluate", "--checkpoint", "{tmp}/missing.pt", "--test-set", "{tmp}/nothing", "--out", "{tmp}/e"],
     "manifest.json not found"),
    (["train", "--game", "intersection", "--method", "sl", "--data", "{tmp}/nothing", "--out", "{tmp}/m.pt"],
     "manifest.json not found"),
])
def test_a_user_mistake_prints_one_line_and_exits_2(tmp_path, capsys, monkeypatch, argv, message):
    argv = [part.replace("{tmp}", str(tmp_path)) for part in argv]
    assert main(argv, monkeypatch) == 2
    lines = error_lines(capsys)
    assert len(lines) == 1 and message in lines[0] and "--debug" in lines[0]
    with pytest.raises((ValueError, OSError)):
        main(argv + ["--debug"], monkeypatch)
    with pytest.raises((ValueError, OSError)):  # called from Python: the exception itself
        cli.main(argv)


@pytest.mark.parametrize("argv", [
    ["data", "--n", "0"], ["data", "--n", "-5"], ["data", "--time-step", "0"], ["data", "--workers", "0"],
    ["data", "--shard-size", "0"], ["data", "--class-tries", "0"], ["data", "--seed", "-1"],
    ["pipeline", "--train-states", "0"], ["pipeline", "--iterations", "-3"], ["dp", "--dx", "0"],
    ["evaluate", "--checkpoint", "c", "--test-set", "t", "--out", "o", "--samples", "0"],
    ["demo", "--frame-every", "0"], ["belief", "--confident", "2"],
    ["train", "--game", "intersection", "--method", "sl", "--out", "m", "--minutes", "0"],
    ["train", "--game", "intersection", "--method", "sl", "--out", "m", "--threads", "0"],
])
def test_zero_and_negative_counts_sizes_and_steps_are_refused_with_the_range(capsys, argv):
    flag = argv[-2]
    with pytest.raises(SystemExit) as exit_:
        build_parser().parse_args(argv + (["--out", "unused"] if argv[0] == "data" else []))
    assert exit_.value.code == 2
    assert f"argument {flag}: expected" in capsys.readouterr().err


def test_settings_flags_refuse_zero_iterations_in_one_line(tmp_path, capsys, monkeypatch):
    argv = ["train", "--game", "intersection", "--method", "pinn", "--out", str(tmp_path / "m.pt"),
            "--iterations", "0"]
    assert main(argv, monkeypatch) == 2
    lines = error_lines(capsys)
    assert len(lines) == 1 and "iterations (--iterations) must be a number >= 1, got 0" in lines[0]
    assert not (tmp_path / "m.pt").exists()


def test_validation_set_draws_600_held_out_states_from_its_own_seed(tmp_path, monkeypatch, capsys):
    """--validation-set: as --test-set (600 X_GT states, 0.02 s grid) from seed 2000, unlike test and training."""
    from hjgames_env.games import make_game

    seen = {}

    class Stop(Exception):
        pass

    def record(game, states, directory, settings, **options):
        seen.update(states=states, settings=settings, metadata=options["metadata"])
        raise Stop

    monkeypatch.setattr(data_module, "generate", record)
    with pytest.raises(Stop):
        cli.main(["data", "--validation-set", "--out", str(tmp_path / "v")])
    game = make_game("intersection")
    assert np.array_equal(seen["states"], data_module.initial_states(game, 600, "gt", 2000))
    assert seen["settings"].time_step == 0.02 and seen["metadata"]["validation_set"] is True
    with pytest.raises(Stop):
        cli.main(["data", "--test-set", "--out", str(tmp_path / "t")])
    test_states = seen["states"]
    training_states = data_module.initial_states(game, 1000, "gt", 0)
    validation = {tuple(state) for state in data_module.initial_states(game, 600, "gt", 2000)}
    assert not validation & {tuple(state) for state in np.concatenate([test_states, training_states])}
    with pytest.raises(SystemExit):
        build_parser().parse_args(["data", "--test-set", "--validation-set", "--out", "x"])
    capsys.readouterr()
    with pytest.raises(SystemExit):
        build_parser().parse_args(["data", "--help"])
    assert "--validation-set" in capsys.readouterr().out


TINY = ["--game", "intersection", "--method", "pinn", "--iterations", "2", "--pretrain-iterations", "1",
        "--collocation-size", "8", "--hidden", "8", "--quiet"]


def test_train_refuses_a_used_output_and_a_resume_with_another_seed(tmp_path, capsys, monkeypatch):
    out = ["--out", str(tmp_path / "m.pt")]
    assert main(["train", *TINY, *out], monkeypatch) == 0
    capsys.readouterr()
    assert main(["train", *TINY, *out], monkeypatch) == 2
    lines = error_lines(capsys)
    assert len(lines) == 1 and "--overwrite" in lines[0] and "--resume" in lines[0]
    assert main(["train", *TINY, *out, "--resume", "--seed", "5"], monkeypatch) == 2
    lines = error_lines(capsys)
    assert len(lines) == 1 and "seed: 0 -> 5" in lines[0]
    assert main(["train", *TINY, *out, "--resume", "--minutes", "5"], monkeypatch) == 0
    assert main(["train", *TINY, *out, "--overwrite"], monkeypatch) == 0
