"""The Dataset dataclass: extras travel with take, concatenate and swapped; load keeps a shard's further arrays."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hjgames_env.games import game_parameters, make_game, swap_players
from training.groundtruth.data import generate
from training.groundtruth.dataset import Dataset

from dataset_fixtures import FAST, game, states  # noqa: F401  (pytest fixtures)


def hand_made(count: int = 3, steps: int = 4, classes: int = 2) -> Dataset:
    """A dataset of distinct numbers with two extras: per-class values (N, C, K, 2) and per-class flags (N, C)."""
    rng = np.random.default_rng(0)
    x = rng.normal(size=(count, steps, 4))
    return Dataset(t=np.tile(np.linspace(0.0, 3.0, steps), (count, 1)), x=x, value=rng.normal(size=(count, steps, 2)),
                   costate=rng.normal(size=(count, steps, 2, 4)), control=rng.normal(size=(count, steps, 2, 1)),
                   collision=np.array([False, True, False][:count]), converged=np.ones(count, bool), x0=x[:, 0],
                   metadata={"game": game_parameters(make_game("intersection", types=("a", "na"))), "count": count},
                   extras={"branch_value": rng.normal(size=(count, classes, steps, 2)),
                           "branch_converged": rng.random((count, classes)) > 0.5,
                           "interaction_class": np.array([0, 1, -1, 1, 0][:count])})


def test_take_and_collision_free_cut_every_array_extras_included():
    dataset = hand_made()
    kept = dataset.collision_free()
    assert len(kept) == 2 and kept.index.tolist() == [0, 2]
    assert np.array_equal(kept.extras["branch_value"], dataset.extras["branch_value"][[0, 2]])
    assert np.array_equal(kept.take(np.array([1])).extras["branch_converged"], dataset.extras["branch_converged"][[2]])
    assert kept.metadata["trajectories_dropped_colliding"] == 1 and "trajectories_dropped_colliding" not in dataset.metadata


def test_swapped_exchanges_extras_by_their_name_and_is_an_involution():
    dataset = hand_made()
    swapped = dataset.swapped()
    # class 0 (player 1 first) is class 1 of the swapped game: the class axis is reversed as well
    assert np.array_equal(swapped.extras["branch_value"], dataset.extras["branch_value"][:, ::-1, :, ::-1])
    assert np.array_equal(swapped.extras["branch_converged"], dataset.extras["branch_converged"][:, ::-1])
    assert swapped.extras["interaction_class"].tolist() == [1, 0, -1]
    assert np.array_equal(swapped.costate[..., 0, :], swap_players(dataset.costate[..., 1, :]))
    assert swapped.metadata["game"]["types"] == ["na", "a"] and swapped.metadata["swapped_players"]
    back = swapped.swapped()
    for name, array in dataset.per_state().items():
        assert np.array_equal(back.per_state()[name], array), name
    unnamed = dataclasses.replace(dataset, extras={"mystery": np.zeros(3)})
    with pytest.raises(ValueError, match="'mystery' cannot be swapped"):
        unnamed.swapped()
    gameless = dataclasses.replace(dataset, metadata={})
    with pytest.raises(ValueError, match="needs the dataset's game"):
        gameless.swapped()


def test_concatenate_stacks_extras_and_offsets_the_index():
    first, second = hand_made(), hand_made().take(np.array([0, 2]))  # a part holding states 0 and 2 of its 3
    combined = Dataset.concatenate([first, second])
    assert len(combined) == 5 and combined.index.tolist() == [0, 1, 2, 3, 5]
    assert combined.extras["branch_value"].shape == (5, 2, 4, 2) and combined.metadata["count"] == 6
    assert set(Dataset.concatenate([first, dataclasses.replace(second, extras={})]).extras) == set()


def test_arrays_of_another_length_are_refused():
    dataset = hand_made()
    with pytest.raises(ValueError, match="3 rows"):
        dataclasses.replace(dataset, extras={"branch_value": np.zeros((2, 1))})
    with pytest.raises(ValueError, match="names of fields"):
        dataclasses.replace(dataset, extras={"value": np.zeros(3)})


def test_load_keeps_further_per_state_arrays_of_the_shards(tmp_path, game, states):
    generate(game, states, tmp_path, FAST, shard_size=1, workers=1, progress=False)
    for shard in sorted(tmp_path.glob("shard_*.npz")):
        with np.load(shard) as arrays:
            content = {key: arrays[key] for key in arrays.files}
        content["branch_value"] = np.full((1, 3, content["t"].size, 2), float(content["index"][0]))
        np.savez(shard, **content)
    dataset = Dataset.load(tmp_path)
    assert sorted(dataset.extras) == ["branch_value"] and dataset.extras["branch_value"].shape == (2, 3, 7, 2)
    assert dataset.extras["branch_value"][:, 0, 0, 0].tolist() == [0.0, 1.0]
    assert dataset.seconds.shape == (2,) and dataset.reason.shape == (2,) and len(dataset) == 2
