"""`hjgames record --summary`: the results tables come from the shipped checkpoints' metadata, not from typing."""

from __future__ import annotations

import pathlib

import pytest

from controllers import ValueNetwork, checkpoint
from hjgames_env.games import make_game
from training.experiments import summary
from training.cli import main

ROOT = pathlib.Path(__file__).resolve().parents[1]


def _block(path: pathlib.Path) -> str:
    text = path.read_text()
    return text.split(summary.BLOCK_START, 1)[1].split(summary.BLOCK_END, 1)[0].strip("\n")


@pytest.mark.parametrize("page, compact", [("README.md", True), ("results/README.md", False)])
def test_the_committed_results_blocks_are_what_the_generator_writes(page, compact):
    expected = "\n".join(summary.summary_lines(summary.shipped_metadata(), compact))
    assert _block(ROOT / page) == expected, f"regenerate with: hjgames record --summary --results results --readme README.md"


def _ship(folder: pathlib.Path, metadata: dict, activation: str = "tanh") -> None:
    game = make_game("lane_change")
    checkpoint.save(folder / "lane_change_hl.pt", ValueNetwork(game, activation=activation),
                    {"method": "hl", "seed": 1, **metadata})


def _test(rate: float, free: int = 500, total: int = 600) -> dict:
    return {"collision_rate": rate, "n_collision_free_equilibria": free, "n_test_states": total,
            "raw_collision_fraction": 0.1, "value_mae": 2.5, "initial_value_mae_collision_free": 12.5,
            "test_set": "lane_change_test_gt"}


def test_a_row_counts_collisions_excluded_states_and_the_seed_spread(tmp_path):
    shipped = tmp_path / "shipped"
    shipped.mkdir()
    seeds = [{"seed": s, "test": {"gt": _test(rate)}} for s, rate in [(0, 0.004), (1, 0.002), (2, 0.0)]]
    _ship(shipped, {"metrics": {"gt": _test(0.002)}, "selection": {"set": "validation", "seed": 2000},
                    "seeds": seeds}, activation="sin")
    (row,) = summary.summary_table(summary.shipped_metadata(shipped))[2:]
    cells = [cell.strip() for cell in row.strip("|").split("|")]
    assert cells[:4] == ["lane change", "-", "HL", "sin"]
    assert cells[4] == "0.20 % (1/500)"  # 0.2 % of 500 collision-free equilibria
    assert cells[7] == "12.5"  # value MAE at tau = T
    assert cells[10] == "100/600 / -"  # 600 states, 500 collision-free
    assert cells[12] == "3 seeds: 0.2 [0, 0.4]"
    assert cells[13] == "validation (seed 2000)"
    assert cells[14] == "0.50 %"  # the paper's Table 6 HL sin


def test_a_checkpoint_without_selection_says_it_was_chosen_on_the_test_set(tmp_path):
    _ship(tmp_path, {"metrics": {"gt": _test(0.0)}})
    (row,) = summary.summary_table(summary.shipped_metadata(tmp_path))[2:]
    assert "| 1 seed | test set (no validation set) |" in row


def test_the_selection_sentence_names_the_checkpoints_chosen_on_validation():
    seeds = [{"seed": s, "test": {"gt": _test(0.0)}} for s in range(3)]
    chosen = {"game": {"name": "lane_change"}, "method": "hl", "selection": {"set": "validation", "seed": 2000},
              "seeds": seeds}
    other = {"game": {"name": "intersection", "types": ["a", "na"]}, "method": "sl"}
    assert summary.selection_sentence([chosen, other]) == (
        "Selection: lane change HL: the seed of 3 chosen on a validation set; the others: one seed each, chosen on "
        "the test set.")
    assert summary.selection_sentence([other]) == "Selection: all: one seed each, chosen on the test set."


def test_the_command_rewrites_only_the_generated_block(tmp_path, monkeypatch):
    from controllers import pretrained

    shipped = tmp_path / "shipped"
    shipped.mkdir()
    _ship(shipped, {"metrics": {"gt": _test(0.0)}})
    monkeypatch.setattr(pretrained, "FOLDER", shipped)
    readme = tmp_path / "README.md"
    readme.write_text(f"intro\n{summary.BLOCK_START}\nstale figure 99 %\n{summary.BLOCK_END}\noutro\n")
    assert main(["record", "--summary", "--results", str(tmp_path / "results"), "--readme", str(readme)]) == 0
    text = readme.read_text()
    assert text.startswith("intro\n") and text.endswith("outro\n") and "99 %" not in text
    assert "| lane change | - | HL | 0.00 % (0/500) | - |" in text  # the README's compact table
    assert "| lane change | - | HL | tanh |" in (tmp_path / "results/README.md").read_text()


def test_a_file_without_the_markers_gets_a_clear_error():
    with pytest.raises(ValueError, match="no generated block"):
        summary.replace_block("no markers here", ["x"])
