"""Shared pieces of the dataset tests: fast BVP settings and two intersection states (pytest fixtures)."""

from __future__ import annotations

import pytest

from hjgames_env.games import make_game
from training.groundtruth.bvp import BVPSettings
from training.groundtruth.data import initial_states

FAST = BVPSettings(guess_levels=(2,), time_step=0.5)  # 4 guesses, coarse output grid: a test, not ground truth


@pytest.fixture(scope="module")
def game():
    return make_game("intersection")


@pytest.fixture(scope="module")
def states(game):
    return initial_states(game, 2, "gt", seed=3)
