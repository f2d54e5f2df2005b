"""examples/custom_game.py: a game declared outside the library runs through every layer at a tiny size."""

from __future__ import annotations

import dataclasses
import math
import pathlib
import runpy

import pytest

from hjgames_env.games import GAMES, SolverPreset, make_game, register_game, solver_preset

ROOT = pathlib.Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def example():
    namespace = runpy.run_path(str(ROOT / "examples" / "custom_game.py"), run_name="custom_game")
    yield namespace
    GAMES.pop(namespace["ChannelCrossing"].name, None)


def test_the_example_registers_its_game_without_a_preset(example):
    game = make_game("channel_crossing")
    assert isinstance(game, example["ChannelCrossing"])
    assert solver_preset(game) == SolverPreset()


def test_a_game_without_learning_presets_gets_the_method_defaults(example):
    from training.learning.settings import EpigraphSettings, SupervisedSettings

    game = make_game("channel_crossing")
    assert SupervisedSettings.preset(game) == SupervisedSettings.preset("channel_crossing") == SupervisedSettings()
    assert EpigraphSettings.preset(game) == EpigraphSettings()


def test_tiny_run_goes_through_data_training_evaluation_and_a_policy(example, tmp_path, capsys):
    metrics = example["main"](True, tmp_path)
    assert metrics["n_states"] >= 1 and math.isfinite(metrics["value_mae"])
    assert (tmp_path / "sl.pt").is_file() and "channel_crossing: value MAE" in capsys.readouterr().out


def test_a_second_game_cannot_take_a_registered_name():
    other = dataclasses.dataclass(frozen=True)(type("Other", (), {"name": "intersection"}))
    with pytest.raises(ValueError, match="registered already"):
        register_game(other)
