"""The evaluation-metrics table: cells from the metrics, and clear errors for bad arguments."""

from __future__ import annotations

import json

import pytest

from training.experiments import metrics_table

METRICS = {"n_collision_free_equilibria": 404, "collision_rate": 4 / 404, "value_mae_collision_free": 10.1427,
           "value_mae": 12.5061,
           "initial_value_mae_collision_free": 29.8683, "initial_value_error_median_collision_free": 19.4329,
           "control_mae_collision_free": 0.5124, "test_set": "data/intersection_na_na_validation_xp",
           "cost_gap_mean_collision_free": [16.2371, -0.331]}


def test_a_row_states_the_avoidable_collisions_and_the_errors():
    assert metrics_table.row("C2 = 0.1", METRICS) == [
        "C2 = 0.1", "intersection_na_na_validation_xp", "4 / 404 (0.99 %)", "10.1", "12.5", "29.9 (19.4)", "0.512",
        "16.2 / -0.331"]
    without_gap = {key: value for key, value in METRICS.items() if key != "cost_gap_mean_collision_free"}
    assert metrics_table.row("C2 = 0.1", without_gap)[-1] == "-"  # metrics written before the gap existed


def test_the_command_writes_the_table_of_its_folders(tmp_path, capsys):
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "metrics.json").write_text(json.dumps(METRICS))
    out = tmp_path / "table.md"
    metrics_table.main([f"a=b={tmp_path / 'run'}", "--out", str(out)])  # the label may hold "="
    lines = out.read_text().splitlines()
    assert len(lines) == 3 and lines[2].startswith("| a=b | intersection_na_na_validation_xp | 4 / 404")
    with pytest.raises(SystemExit, match="metrics.json"):
        metrics_table.main([f"x={tmp_path / 'missing'}"])
    with pytest.raises(SystemExit, match="LABEL=FOLDER"):
        metrics_table.main([str(tmp_path / "run")])
