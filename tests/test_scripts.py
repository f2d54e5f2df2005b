"""Smoke runs of the demo command, the example and the benchmark (tiny settings)."""

from __future__ import annotations

import importlib
import re
import runpy
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def test_demo_saves_pictures_and_prints_each_players_cost(tmp_path, capsys):
    from training.cli import main

    assert main(["demo", "--out", str(tmp_path), "--seed", "0"]) == 0
    printed = capsys.readouterr().out
    assert re.search(r"player_0: cost [\d.]+, collided no", printed)
    assert re.search(r"player_1: cost [\d.]+, collided no", printed)
    from PIL import Image

    with Image.open(tmp_path / "intersection.gif") as gif:
        assert gif.n_frames > 10
    assert np.asarray(Image.open(tmp_path / "intersection.png")).ndim == 3


def test_scripted_demo_policy_yields_at_the_crossing():
    """From a state where both cars arrive nearly together, the scripted policy avoids the collision."""
    from hjgames_env import intersection_v0
    from training.commands.demo import scripted_policy

    env = intersection_v0.parallel_env()
    observations, _ = env.reset(options={"state": [18.0, 20.0, 17.0, 19.0]})
    collided = False
    while env.agents:
        observations, _, _, _, infos = env.step({a: scripted_policy(env.game, observations[a]) for a in env.agents})
        collided |= infos["player_0"]["collision"]
    assert not collided


def test_example_runs(capsys):
    runpy.run_path(str(ROOT / "examples" / "random_rollout.py"), run_name="__main__")
    assert "600 random rollouts" in capsys.readouterr().out


def test_value_policy_example_plays_the_shipped_checkpoint_without_collision(capsys, monkeypatch):
    monkeypatch.setattr(sys, "argv", ["value_policy_agent.py", "--types", "a,a"])
    runpy.run_path(str(ROOT / "examples" / "value_policy_agent.py"), run_name="__main__")
    out = capsys.readouterr().out
    assert "collision False" in out and "600 lock-step rollouts" in out


def test_benchmark_prints_its_machine_readable_last_line():
    done = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "env_step.py"), "--seconds", "0.05",
                           "--batch", "64", "--repeats", "1"], capture_output=True, text=True, check=True, cwd=ROOT,
                          timeout=120)
    last = done.stdout.strip().splitlines()[-1]
    match = re.fullmatch(r"intersection_parallel_steps_per_s=([\d.]+) intersection_batched_agent_steps_per_s=([\d.]+) "
                         r"mpe2_parallel_steps_per_s=([\d.]+|nan) intersection_parallel_vs_mpe2=([\d.]+|nan) "
                         r"batched_vs_mpe2=([\d.]+|nan)", last)
    assert match and float(match[1]) > 0 and float(match[2]) > 0
    ratio = float(match[4])  # nan only where mpe2 is missing, and then the output says so
    assert ratio > 0 or ("mpe2 is not installed" in done.stdout and match[3] == "nan")


def test_pipeline_runs_the_two_stage_hl_recipe_and_resumes(tmp_path, capsys):
    """Tiny pipeline: SL stage then HL from its weights, a report naming both commands; a rerun resumes."""
    from training.cli import main

    argv = ["pipeline", "--game", "intersection", "--out", str(tmp_path), "--train-states", "3", "--test-states",
            "3", "--iterations", "4", "--pretrain-iterations", "4", "--quiet-training"]
    assert main(argv) == 0
    report = (tmp_path / "report.md").read_text()
    assert "--method sl" in report and "--method hl" in report and "--init" in report
    assert "--activation sin" in report
    assert (tmp_path / "intersection_a_a_sl_stage.pt").exists() and (tmp_path / "intersection_a_a_hl.pt").exists()
    assert "collision_rate" in (tmp_path / "metrics.json").read_text()
    assert main(argv) == 0  # finished stages resume instead of retraining
    assert (tmp_path / "report.md").read_text().count("--resume") == 2


def test_near_tie_states_have_the_arrival_gap_by_hand():
    """near_ties.arrival_gap = |t_1 - t_2| with t_i = (box entry - d_i) / v_i; the sampled states stay under the gap."""
    near_ties = vars(importlib.import_module("training.experiments.near_ties"))
    from hjgames_env.games import make_game

    game = make_game("intersection", types=("na", "na"))
    entry = game.box_edges(1.0)[0]
    state = np.array([[entry - 20.0, 20.0, entry - 18.0, 20.0]])  # arrives at 1.0 s and 0.9 s
    np.testing.assert_allclose(near_ties["arrival_gap"](game, state), [0.1])
    states = near_ties["near_tie_states"](game, 50, 0.02, 0)
    assert states.shape == (50, 4) and np.all(near_ties["arrival_gap"](game, states) < 0.02)
    box = game.domains["gt"]
    assert np.all(states >= np.asarray(box.low)) and np.all(states <= np.asarray(box.high))


def test_passing_order_counts_who_leaves_the_box_first_and_reversals_by_hand():
    """Two constant-speed trajectories: in the first player 1 arrives and leaves first; in the second player 2
    arrives first (closer) but leaves last (it stops short of the box's exit): a reversal of the arrival order."""
    mechanism = vars(importlib.import_module("training.experiments.belief_mechanism"))
    from hjgames_env.games import make_game

    game = make_game("intersection", types=("a", "na"))
    times = np.linspace(0.0, 3.0, 31)[None, :, None]
    first = np.concatenate([20.0 + 20.0 * times, np.full_like(times, 20.0), 15.0 + 18.0 * times,
                            np.full_like(times, 18.0)], -1)
    held = np.minimum(25.0 + 18.0 * times, 37.0)  # player 2 nearer, never leaves the box; player 1 passes it
    second = np.concatenate([15.0 + 25.0 * times, np.full_like(times, 25.0), held, np.full_like(times, 18.0)], -1)
    share_second_first, share_reversed = mechanism["passing_order"](game, np.concatenate([first, second]))
    assert share_second_first == 0.0 and share_reversed == 0.5
    # the non-aggressive player 2 leads at constant speed only in the second trajectory, and stays in the box there
    assert mechanism["convention_agreement"](game, times[0, :, 0], np.concatenate([first, second])) == (1, 0.0)
    overtaken = second.copy()
    overtaken[..., 2] = 25.0 + 18.0 * times[..., 0]  # now it passes first
    assert mechanism["convention_agreement"](game, times[0, :, 0], np.concatenate([first, overtaken])) == (1, 1.0)
    assert mechanism["convention_agreement"](make_game("intersection"), times[0, :, 0], first) is None


def test_without_interaction_the_costate_is_the_gradient_of_the_equilibrium_value():
    """With no collision penalty each player solves its own problem (open loop = feedback), so lambda_i(0) =
    dV_i/dx0; the central differences of the equilibrium value find that to the BVP's tolerance."""
    from hjgames_env.games import make_game
    from training.experiments.costate_gradient import report, value_gradient

    game = make_game("intersection", penalty_weight=0.0)
    gap = value_gradient(game, np.array([18.0, 21.0, 16.0, 19.0]))
    assert gap is not None and gap.gap.max() < 1e-3
    np.testing.assert_allclose(gap.gradient, gap.costate, rtol=1e-3, atol=1e-3)
    assert f"| {game.interaction_classes[gap.interaction_class]} | 1 | 0.000 [" in report([gap], game, "cmd", "one")
