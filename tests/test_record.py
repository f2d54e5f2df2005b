"""`hjgames record`: a results row from a real (tiny) BVP test set and the paper-style grid from the rows."""

from __future__ import annotations

import json

import pytest
import torch

from controllers import ValueNetwork, checkpoint
from hjgames_env.games import make_game
from training.cli import main


def test_record_writes_a_row_and_the_method_activation_grid(tmp_path):
    game = make_game("lane_change")
    test_set = tmp_path / "test"
    assert main(["data", "--game", "lane_change", "--n", "2", "--seed", "3", "--out", str(test_set), "--workers", "1",
                 "--quiet"]) == 0
    torch.manual_seed(0)
    model = checkpoint.save(tmp_path / "m.pt", ValueNetwork(game, activation="sin"),
                            {"method": "hl", "seed": 4, "iteration": 7, "settings": {"activation": "sin"},
                             "data_seconds": 12.6, "data_cpu_seconds": 3.0})
    results = tmp_path / "results"
    assert main(["record", "--checkpoint", str(model), "--label", "hl-sin", "--results", str(results),
                 "--command", "hjgames train ...\n    --seed 4 | tee log", "--test", f"gt={test_set}",
                 "--figures"]) == 0
    row = json.loads((results / "rows" / "hl-sin_seed4.json").read_text())
    assert row["game"] == "lane_change" and row["method"] == "hl" and row["activation"] == "sin"
    assert row["tests"]["gt"]["n_test_states"] == 2 and (results / row["tests"]["gt"]["figure"]).exists()
    tables = (results / "tables.md").read_text()
    rate = row["tests"]["gt"]["collision_rate"]
    cell = "n/a" if rate is None else f"{100 * rate:.2f}%"
    assert f"| sin | {cell}* (0.50%) |" in tables  # ours (chosen on the test set: no validation), the paper's
    assert "| tanh | - (0.00%) |" in tables  # not run: a dash beside the paper's figure
    assert "`hjgames train ... --seed 4 \\| tee log` |" in tables  # a multi-line command stays in its row
    assert row["data_minutes"] == 0.21 and row["data_cpu_minutes"] == 0.05 and "| 0.21 (0.05) |" in tables


def test_record_refuses_a_test_flag_without_a_path(tmp_path):
    with pytest.raises(SystemExit, match="NAME=PATH"):
        main(["record", "--checkpoint", "x.pt", "--label", "x", "--results", str(tmp_path), "--test", "data/x"])


def test_ship_writes_the_checkpoint_with_its_metrics_for_pretrained(tmp_path, monkeypatch):
    from controllers import ValuePolicy, pretrained

    monkeypatch.setattr(pretrained, "FOLDER", tmp_path / "shipped")
    game = make_game("intersection", types=("a", "na"))
    test_set = tmp_path / "test"
    assert main(["data", "--game", "intersection", "--types", "a,na", "--n", "2", "--out", str(test_set),
                 "--workers", "1", "--quiet"]) == 0
    model = checkpoint.save(tmp_path / "m.pt", ValueNetwork(game), {"method": "sl", "seed": 0})
    assert main(["record", "--checkpoint", str(model), "--label", "sl", "--results", str(tmp_path / "results"),
                 "--command", "hjgames train --method sl", "--test", f"gt={test_set}", "--ship"]) == 0
    policy = ValuePolicy.pretrained("intersection", ("a", "na"), "sl")
    metrics = policy.metadata["metrics"]["gt"]
    assert metrics["n_test_states"] == 2 and metrics["test_set"] == "test" and "collision_rate" in metrics
    assert policy.metadata["command"] == "hjgames train --method sl"


def test_seeds_are_recorded_and_the_shipped_one_is_chosen_on_validation(tmp_path, monkeypatch):
    from controllers import pretrained
    from controllers.checkpoint import read
    from training.experiments.record import selection_key

    monkeypatch.setattr(pretrained, "FOLDER", tmp_path / "shipped")
    game = make_game("lane_change")
    sets = {}
    for name, seed in [("test", 1000), ("validation", 2000)]:
        sets[name] = tmp_path / name
        assert main(["data", "--game", "lane_change", "--n", "3", "--seed", str(seed), "--out", str(sets[name]),
                     "--workers", "1", "--quiet"]) == 0
    models = []
    for seed in range(3):
        torch.manual_seed(seed)
        models.append(str(checkpoint.save(tmp_path / f"m{seed}.pt", ValueNetwork(game),
                                          {"method": "sl", "seed": seed, "settings": {"activation": "tanh"}})))
    results = tmp_path / "results"
    assert main(["record", "--checkpoint", *models, "--label", "sl-tanh", "--results", str(results), "--command",
                 "hjgames train ...", "--test", f"gt={sets['test']}", "--validation", f"gt={sets['validation']}",
                 "--ship"]) == 0
    rows = [json.loads((results / "rows" / f"sl-tanh_seed{seed}.json").read_text()) for seed in range(3)]
    assert all(row["validation"]["gt"]["seed"] == 2000 and row["tests"]["gt"]["seed"] == 1000 for row in rows)
    metadata = read(pretrained.FOLDER / "lane_change_sl.pt")["metadata"]
    best = min(rows, key=selection_key)
    assert metadata["selection"]["chosen_seed"] == best["seed"] == metadata["seed"]
    assert metadata["selection"]["set"] == "validation" and metadata["selection"]["seed"] == 2000
    assert [entry["seed"] for entry in metadata["seeds"]] == [0, 1, 2]
    assert [entry["test"]["gt"]["value_mae"] for entry in metadata["seeds"]] == [
        row["tests"]["gt"]["value_mae"] for row in rows]


def test_several_checkpoints_must_be_seeds_of_one_recipe(tmp_path):
    game = make_game("lane_change")
    test_set = tmp_path / "test"
    assert main(["data", "--game", "lane_change", "--n", "1", "--seed", "3", "--out", str(test_set), "--workers", "1",
                 "--quiet"]) == 0
    models = [str(checkpoint.save(tmp_path / f"m{index}.pt", ValueNetwork(game), {"method": "sl", "seed": 0}))
              for index in range(2)]
    with pytest.raises(SystemExit, match="distinct seeds"):
        main(["record", "--checkpoint", *models, "--label", "x", "--results", str(tmp_path / "r"),
              "--test", f"gt={test_set}"])
