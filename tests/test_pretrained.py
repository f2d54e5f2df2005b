"""Shipped checkpoints: each file loads, matches the game/types/method of its name, and drives a policy."""

import numpy as np
import pytest

from controllers import pretrained
from controllers.checkpoint import load
from hjgames_env.games import make_game, sample_states

SHIPPED = pretrained.available()


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_checkpoint_matches_its_name_and_acts(name):
    stem = name.removesuffix(".pt").split("_")
    method = stem[-1]
    game = make_game("intersection", types=(stem[1], stem[2]))
    path = pretrained.path("intersection", types=(stem[1], stem[2]), method=method)
    network, metadata = load(path, game=game)
    assert metadata["method"] == method and metadata["completed"]
    from controllers.policy import ValuePolicy

    controls = ValuePolicy(network).controls(np.full(4, 3.0), sample_states(game, "gt", 4, 0))
    assert controls.shape == (4, 2, 1) and np.all(np.isfinite(controls))


def test_missing_checkpoint_lists_what_exists():
    with pytest.raises(FileNotFoundError, match="shipped"):
        pretrained.path("intersection", types=("a", "a"), method="nonexistent")
    with pytest.raises(ValueError, match="types"):
        pretrained.path("intersection")
