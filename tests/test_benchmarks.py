"""The benchmarks' machine-readable last lines carry their ratios to the anchors run beside them (tiny settings)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
NUMBER = r"([\d.]+|nan)"


def last_line(script: str, *arguments: str, prelude: str = "") -> tuple[str, str]:
    """(last line, whole stdout) of ``benchmarks/<script>`` run in a fresh interpreter after ``prelude``."""
    code = f"{prelude}\nimport runpy, sys\nsys.argv = sys.argv[1:]\nrunpy.run_path(sys.argv[0], run_name='__main__')"
    done = subprocess.run([sys.executable, "-c", code, str(ROOT / "benchmarks" / script), *arguments],
                          capture_output=True, text=True, check=True, cwd=ROOT, timeout=300)
    return done.stdout.strip().splitlines()[-1], done.stdout


def test_env_step_without_mpe2_says_why_its_ratios_are_missing():
    """With mpe2 not importable the absolute figures stay, the ratios are nan and a line says why."""
    last, output = last_line("env_step.py", "--seconds", "0.05", "--batch", "32", "--repeats", "1",
                             prelude="import sys; sys.modules['mpe2'] = None")
    match = re.fullmatch(rf"intersection_parallel_steps_per_s={NUMBER} intersection_batched_agent_steps_per_s="
                         rf"{NUMBER} mpe2_parallel_steps_per_s=nan intersection_parallel_vs_mpe2=nan "
                         r"batched_vs_mpe2=nan", last)
    assert match and float(match[1]) > 0 and float(match[2]) > 0
    assert "mpe2 is not installed" in output


def test_vector_env_prints_its_collection_ratios_to_the_supersuit_and_mpe2_anchors():
    """PPO collection on the simulator's VecEnv over the SuperSuit recipe and over mpe2 through it; the CPU named."""
    pytest.importorskip("mpe2")
    last, output = last_line("vector_env.py", "--games", "4", "--copies", "1", "--n-steps", "4", "--seconds",
                             "0.05", "--repeats", "1")
    match = re.fullmatch(rf"vector_env_agent_steps_per_s={NUMBER} ppo_collect_agent_steps_per_s={NUMBER} "
                         rf"supersuit_collect_agent_steps_per_s={NUMBER} mpe2_collect_agent_steps_per_s={NUMBER} "
                         rf"collect_vs_supersuit={NUMBER} collect_vs_mpe2={NUMBER}", last)
    assert match and all(float(value) > 0 for value in match.groups())
    assert output.startswith("cpu: ")


@pytest.mark.slow
def test_policy_prints_its_ratios():
    """batch1_vs_autograd, batched_vs_autograd and backend_vs_torch_path are positive numbers."""
    last, output = last_line("policy.py", "--decisions", "40", "--batch", "600", "--repeats", "1")
    match = re.fullmatch(rf"decisions_per_s_batch1={NUMBER} states_per_s_batched={NUMBER} "
                         rf"eval_600_rollouts_s={NUMBER} batch1_vs_autograd={NUMBER} batched_vs_autograd={NUMBER} "
                         rf"backend_vs_torch_path={NUMBER}", last)
    assert match and all(float(value) > 0 for value in match.groups())
    assert "backends: batched " in output


@pytest.mark.slow
def test_bvp_prints_the_four_guess_ratio():
    """intersection_vs_four_guess: the stock four-guess solve's CPU time over the default's on the same state."""
    last, output = last_line("bvp.py", "--count", "1", "--games", "intersection")
    match = re.search(rf"intersection_s_per_state={NUMBER} .* intersection_vs_four_guess={NUMBER}$", last)
    assert match and float(match[1]) > 0 and float(match[2]) > 0
    assert "stock solve_bvp from four bound guesses" in output
