"""Shipped checkpoints load through ValuePolicy.pretrained and are for the game and types they claim."""

import pytest

from controllers import ValuePolicy, pretrained

SHIPPED = pretrained.available()


def test_missing_checkpoint_names_what_is_shipped():
    with pytest.raises(FileNotFoundError, match="shipped"):
        ValuePolicy.pretrained("intersection", types=("a", "a"), method="no_such_method")
    with pytest.raises(ValueError, match="types"):
        pretrained.path("intersection", method="hl")


@pytest.mark.parametrize("name", SHIPPED or [pytest.param("none", marks=pytest.mark.skip("no checkpoints shipped"))])
def test_shipped_checkpoint_loads_for_its_game(name):
    stem = name[: -len(".pt")]
    method = stem.rsplit("_", 1)[1]
    if stem.startswith("intersection_"):
        types = tuple(stem.split("_")[1:3])
        policy = ValuePolicy.pretrained("intersection", types=types, method=method)
        assert policy.game.types == types
    else:
        game = stem.rsplit("_", 1)[0]
        policy = ValuePolicy.pretrained(game, method=method)
        assert policy.game.name == game
    import numpy as np

    box = policy.game.domains["gt"]
    controls = policy.controls(np.full(3, policy.game.horizon), np.tile(box.center, (3, 1)))
    assert np.isfinite(controls).all()
