"""Every method's preset for the four games: the method defaults plus what each game declares."""

from __future__ import annotations

import dataclasses

import pytest

from hjgames_env.games import make_game
from training.learning.methods import METHODS
from training.learning.settings import (BranchSettings, EpigraphSettings, HardeningSettings, HybridSettings,
                                        PinnSettings, SupervisedSettings, settings_for)

GAMES = ("intersection", "narrow_road", "lane_change", "two_drones")
EXPECTED_LEVELS = {"intersection": (-1.05e-4, 300.0), "narrow_road": (-9e-5, 300.0),
                   "lane_change": (-9.5e-5, 400.0), "two_drones": (-2e-4, 300.0)}


def expected(settings_class, name: str) -> dict:
    """The preset as a table written out here: every field's value."""
    values = {field.name: field.default for field in dataclasses.fields(settings_class)}
    values["learning_rate"] = 2e-3 if settings_class in (SupervisedSettings, BranchSettings, HybridSettings) else 1e-3
    values["schedule"] = "constant" if settings_class is HardeningSettings else "cosine"
    if settings_class is EpigraphSettings:
        values["level_low"], values["level_high"] = EXPECTED_LEVELS[name]
    return values


@pytest.mark.parametrize("name", GAMES)
@pytest.mark.parametrize("settings_class", [SupervisedSettings, BranchSettings, PinnSettings, HybridSettings,
                                            HardeningSettings, EpigraphSettings])
def test_preset_values_by_name_and_by_game(settings_class, name):
    by_name, by_game = settings_class.preset(name), settings_class.preset(make_game(name))
    assert by_name == by_game
    assert dataclasses.asdict(by_name) == expected(settings_class, name)


def test_every_method_key_is_its_registry_name():
    for method, module in METHODS.items():
        assert module.SETTINGS.method == method
        assert settings_for(method, make_game("lane_change")) == module.SETTINGS.preset("lane_change")


def test_an_unknown_game_name_is_refused():
    with pytest.raises(ValueError, match="unknown game"):
        SupervisedSettings.preset("no_such_game")
