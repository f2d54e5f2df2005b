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
                            {"method": "hl", "seed": 4, "iteration": 7, "settings": {"activation": "sin"}})
    results = tmp_path / "results"
    assert main(["record", "--checkpoint", str(model), "--label", "hl-sin", "--results", str(results),
                 "--command", "hjgames train ...", "--test", f"gt={test_set}", "--figures"]) == 0
    row = json.loads((results / "rows" / "hl-sin_seed4.json").read_text())
    assert row["game"] == "lane_change" and row["method"] == "hl" and row["activation"] == "sin"
    assert row["tests"]["gt"]["n_test_states"] == 2 and (results / row["tests"]["gt"]["figure"]).exists()
    tables = (results / "tables.md").read_text()
    rate = row["tests"]["gt"]["collision_rate"]
    cell = "n/a" if rate is None else f"{100 * rate:.2f}%"
    assert f"| sin | {cell} (0.50%) |" in tables  # ours, then the paper's Table 6 HL sin figure
    assert "| tanh | - (0.00%) |" in tables  # not run: a dash beside the paper's figure
    assert "`hjgames train ...`" in tables


def test_record_refuses_a_test_flag_without_a_path(tmp_path):
    with pytest.raises(SystemExit, match="NAME=PATH"):
        main(["record", "--checkpoint", "x.pt", "--label", "x", "--results", str(tmp_path), "--test", "data/x"])
