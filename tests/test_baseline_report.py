"""RL baseline campaign, summary over seeds and the generated report (fabricated scores, tiny training)."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from training.experiments import baseline_campaign, baseline_report, baseline_summary
from training.experiments.baselines import BaselineSettings

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning", "ignore::UserWarning")


def outcome(collisions: int, states: int, gaps=(10.0, 12.0)) -> dict:
    """A benchmark outcome with the keys the summary reads."""
    return {"avoidable_collision_rate": collisions / states, "avoidable_collisions": collisions,
            "collision_free_states": states, "raw_collision_fraction": collisions / states,
            "cost_gap_mean": list(gaps)}


def fabricate(campaign, case="intersection_a_a", group="ppo_1M", seeds=(0, 1, 2), collisions=(30, 40, 50)):
    """Run folders with run.json, curve.csv and scores.json, and the case's reference scores."""
    for seed, count in zip(seeds, collisions):
        folder = campaign / case / group / f"seed{seed}"
        folder.mkdir(parents=True)
        settings = BaselineSettings(steps=1000, seed=seed).record()
        (folder / "run.json").write_text(json.dumps({"settings": settings, "timesteps": 1000,
                                                     "train_wall_s": 60.0 * (seed + 1), "train_cpu_s": 30.0, "ppo_batch": 4800,
                                                     "ppo_rollout_steps": 150, "opponent": None}))
        rows = [[500, 1.0, 900.0, 1.0], [500, 1.0, 700.0, 0.0], [1000, 2.0, 300.0, 0.0]]
        np.savetxt(folder / "curve.csv", rows, delimiter=",", header="timesteps,wall_s,episode_cost,collided",
                   comments="")
        (folder / "scores.json").write_text(json.dumps({"matches": {
            "rl vs rl": outcome(count, 100, (100.0 + seed, 90.0)), "rl vs hl": outcome(5, 100)}}))
    (campaign / case / "reference_scores.json").write_text(json.dumps({
        "reference_set": {"name": "intersection_a_a_gt", "source": "data/x", "states": 100, "shipped": True},
        "matches": {"hl vs hl": outcome(2, 100, (20.0, 21.0)), "idle vs idle": outcome(80, 100, (900, 900))}}))


def test_a_group_summarises_its_seeds_with_spread_and_a_pooled_count(tmp_path):
    fabricate(tmp_path)
    groups = baseline_summary.load_groups(tmp_path)["intersection_a_a"]
    assert [group.name for group in groups] == ["ppo_1M"] and groups[0].seeds == [0, 1, 2]
    summary = groups[0].matches()["rl vs rl"]
    assert (summary.collisions, summary.trials) == (120, 300)
    np.testing.assert_allclose(dataclasses.astuple(summary.avoidable_rate), (0.4, 0.3, 0.5))
    assert summary.cost_gap[0] == baseline_summary.Spread(101.0, 100.0, 102.0)
    low, high = summary.interval
    assert low < 0.4 < high
    assert groups[0].wall() == baseline_summary.Spread(120.0, 60.0, 180.0)


def test_the_report_shows_every_match_with_mean_min_max_and_a_verdict_from_the_figures(tmp_path):
    fabricate(tmp_path / "campaign")
    out = baseline_report.report(tmp_path / "campaign", tmp_path / "results" / "baselines.md")
    text = out.read_text()
    assert "| PPO 1k: rl vs rl | 3 | 1k, 2.0 [1.0, 3.0], 0.5" in text
    assert "40.0 % [30.0 %, 50.0 %] | 120/300 [" in text and "| hl vs hl | 1 | - | 2.0 %" in text
    assert "it does not reach HL (2.0 %" in text
    assert (tmp_path / "results" / "baselines_steps.png").is_file()
    assert (tmp_path / "results" / "baselines_wall.png").is_file()


def test_rl_that_matches_a_value_policy_is_said_to_reach_it(tmp_path):
    fabricate(tmp_path / "campaign", collisions=(2, 3, 1))
    text = baseline_report.report(tmp_path / "campaign", tmp_path / "baselines.md").read_text()
    assert "collision rate but not the cost of HL" in text  # 2 % like HL, cost gaps ~100 against ~21


def test_campaign_folders_and_typed_settings_changes(tmp_path):
    runs = baseline_campaign.campaign_runs(tmp_path, [baseline_campaign.Case.parse("intersection:na,na")], "ppo",
                                           2_000_000, [0, 1], "fast", {"learning_rate": 1e-3})
    assert [run.folder.relative_to(tmp_path).as_posix() for run in runs] == [
        "intersection_na_na/ppo_2M_fast/seed0", "intersection_na_na/ppo_2M_fast/seed1"]
    assert runs[0].settings.types == ("na", "na") and runs[0].settings.learning_rate == 1e-3
    assert baseline_campaign.parse_change("hidden=32,32") == ("hidden", (32, 32))
    assert baseline_campaign.parse_change("ppo_rollout=None") == ("ppo_rollout", None)
    assert baseline_campaign.parse_change("copies=16") == ("copies", 16)
    with pytest.raises(ValueError, match="FIELD=VALUE"):
        baseline_campaign.parse_change("seed=3")


def test_a_campaign_rerun_skips_finished_runs(tmp_path, capsys):
    arguments = ["--out", str(tmp_path), "--steps", "300", "--seeds", "0", "--cases", "intersection",
                 "--variant", "tiny", "--set", "copies=1", "--set", "hidden=8,8", "--set", "ppo_minibatches=2"]
    assert baseline_campaign.main(arguments) == 0
    assert "training" in capsys.readouterr().out
    assert (tmp_path / "intersection" / "ppo_300_tiny" / "seed0" / "run.json").is_file()
    assert baseline_campaign.main(arguments) == 0
    assert "training" not in capsys.readouterr().out


def test_a_run_is_scored_as_the_benchmark_scores_it_against_itself_and_both_ways_against_hl(tmp_path):
    from hjgames_env.games import make_game
    from training.benchmark.score import score
    from training.experiments import baseline_scores
    from training.experiments.baselines import train

    train(BaselineSettings(steps=300, copies=1, hidden=(8, 8), ppo_minibatches=2), tmp_path)
    game = make_game("intersection")
    shipped = baseline_scores.Reference.shipped(game)
    first = baseline_scores.Reference(shipped.states.take(slice(0, 6)), shipped.description)
    result = baseline_scores.score_run(tmp_path, first)
    assert set(result["matches"]) == {"rl vs rl", "rl vs hl", "hl vs rl"}
    assert json.loads((tmp_path / "scores.json").read_text())["matches"].keys() == result["matches"].keys()
    mixed = result["matches"]["rl vs hl"]
    benchmark = score(game, str(tmp_path / "model.zip"), "pretrained:hl", first=6)
    assert mixed["agents"]["player_1"]["spec"] == "pretrained:hl" and mixed["states"] == benchmark["states"]
    assert mixed["avoidable_collisions"] == benchmark["avoidable_collisions"]
    np.testing.assert_allclose(mixed["cost_gap_mean"], benchmark["cost_gap_mean"])
