"""Shipped checkpoints: each file loads, matches the game/types/method of its name, and drives a policy."""

import numpy as np
import pytest

from controllers import pretrained
from controllers.policy import ValuePolicy
from hjgames_env.games import make_game, sample_states

SHIPPED = pretrained.available()


def parse(name: str) -> tuple[str, tuple[str, str] | None, str]:
    """(game, types or None, method) from a shipped file name."""
    from hjgames_env.games import GAMES

    stem = name.removesuffix(".pt")
    game = next(game for game in GAMES if stem.startswith(game + "_"))
    parts = stem[len(game) + 1:].split("_")
    return game, (tuple(parts[:2]) if len(parts) == 3 else None), parts[-1]


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_checkpoint_matches_its_name_acts_and_carries_its_metrics(name):
    game_name, types, method = parse(name)
    game = make_game(game_name, types=types) if types else make_game(game_name)
    policy = ValuePolicy.pretrained(game, types=types, method=method)  # value-network and branch checkpoints
    metadata = policy.metadata
    assert metadata["method"] == method and metadata["completed"]
    gt = metadata["metrics"]["gt"]  # written by `hjgames record --ship`: the figures users are promised
    assert gt["n_test_states"] > 0 and 0.0 <= gt["collision_rate"] <= 1.0 and metadata["command"]
    controls = policy.controls(np.full(4, game.horizon), sample_states(game, "gt", 4, 0))
    assert controls.shape == (4, 2, len(game.control_names)) and np.all(np.isfinite(controls))
    assert np.all(controls >= game.control_low) and np.all(controls <= game.control_high)


def test_missing_checkpoint_lists_what_exists():
    with pytest.raises(FileNotFoundError, match="shipped"):
        pretrained.path("intersection", types=("a", "a"), method="nonexistent")
    with pytest.raises(ValueError, match="types"):
        pretrained.path("intersection")
