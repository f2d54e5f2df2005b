"""The benchmark: shipped reference sets (hashes, tampering, player swap), the score against kinematics by hand,
agent specs (pretrained, idle, module:factory, SB3 model.zip), the CLI and the results table."""

from __future__ import annotations

import json
import shutil
import sys
from fnmatch import fnmatch
from pathlib import Path

import numpy as np
import pytest

from hjgames_env.games import make_game
from training.benchmark import catalogue
from training.benchmark.catalogue import ReferenceSetError
from training.benchmark.score import outcomes, score
from training.experiments.baseline_evaluation import Match
from training.benchmark.table import markdown, write_table
from training.cli import main

ROOT = Path(__file__).resolve().parents[1]
MANIFEST = catalogue.read_manifest()
FACTORY_MODULE = '''
import numpy as np

def constant_speed(game):
    """Zero acceleration, as a per-agent callable."""
    return lambda observation: np.zeros(1)

def constant_speed_parallel(game):
    """Zero acceleration, as a PettingZoo-style agent."""
    return lambda observations: {agent: np.zeros(1, dtype=np.float32) for agent in observations}
'''


@pytest.fixture()
def factory_module(tmp_path, monkeypatch):
    """An importable module ``benchmark_agents`` in ``tmp_path`` (on the path and the working directory)."""
    (tmp_path / "benchmark_agents.py").write_text(FACTORY_MODULE)
    monkeypatch.setattr(sys, "path", [str(tmp_path), *sys.path])
    monkeypatch.chdir(tmp_path)
    yield "benchmark_agents"
    sys.modules.pop("benchmark_agents", None)


def hand_collisions(game, x0: np.ndarray) -> np.ndarray:
    """Constant speeds d_i(t) = d_i0 + v_i0 t: both cars inside [lower, upper] at once before T ``(N,)`` bool,
    with the time overlap of the two box visits ``(N,)``."""
    lower, upper = game.box_edges(1.0)
    enter = (lower - x0[:, 0::2]) / x0[:, 1::2]
    leave = (upper - x0[:, 0::2]) / x0[:, 1::2]
    overlap = np.minimum(leave.min(axis=1), game.horizon) - enter.max(axis=1)
    return overlap > 0, overlap


@pytest.mark.parametrize("name", sorted(MANIFEST["sets"]))
def test_every_shipped_reference_set_matches_its_manifest(name):
    entry = MANIFEST["sets"][name]
    game = catalogue.game_from_parameters(entry["game"])
    reference, loaded = catalogue.load(game, entry["domain"])
    assert loaded["sha256"] == catalogue.sha256((catalogue.FOLDER / entry["file"]).read_bytes())
    assert len(reference) == entry["states"] and int(reference.converged.sum()) == entry["converged"]
    assert int(reference.collision_free.sum()) == entry["collision_free"]
    assert set(np.unique(reference.interaction_class[reference.converged])) <= set(range(len(reference.class_names)))
    # the file is exactly the set's reproducible bytes: rebuilding from the same test set gives the same sha256
    assert reference.to_bytes() == (catalogue.FOLDER / entry["file"]).read_bytes()


def test_a_tampered_reference_set_is_refused(tmp_path):
    folder = tmp_path / "sets"
    shutil.copytree(catalogue.FOLDER, folder)
    path = folder / "intersection_a_a_gt.npz"
    content = bytearray(path.read_bytes())
    content[len(content) // 2] ^= 0xFF
    path.write_bytes(bytes(content))
    with pytest.raises(ReferenceSetError, match="does not match its manifest"):
        catalogue.load(make_game("intersection"), "gt", folder)
    catalogue.load(make_game("intersection", types=("a", "na")), "gt", folder)  # the others still load


def test_a_missing_reference_set_names_the_shipped_ones():
    with pytest.raises(ReferenceSetError, match="intersection_a_a_gt"):
        catalogue.load(make_game("intersection"), "hj")


def test_the_na_a_sets_are_the_a_na_sets_with_players_swapped():
    for domain in ("gt", "xp"):
        forward, _ = catalogue.load(make_game("intersection", types=("a", "na")), domain)
        backward, _ = catalogue.load(make_game("intersection", types=("na", "a")), domain)
        np.testing.assert_array_equal(backward.x0, np.concatenate([forward.x0[:, 2:], forward.x0[:, :2]], axis=1))
        np.testing.assert_array_equal(backward.equilibrium_cost, forward.equilibrium_cost[:, ::-1])
        np.testing.assert_array_equal(backward.collision, forward.collision)
        np.testing.assert_array_equal(backward.interaction_class, 1 - forward.interaction_class)


def test_the_reference_sets_ship_as_package_data():
    tomllib = pytest.importorskip("tomllib")
    patterns = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]["training"]
    shipped = [path.relative_to(ROOT / "training").as_posix() for path in catalogue.FOLDER.iterdir()]
    assert shipped and all(any(fnmatch(name, pattern) for pattern in patterns) for name in shipped)


def test_without_collision_free_states_there_is_no_rate_nor_interval():
    game = make_game("intersection", types=("a", "na"))
    reference, _ = catalogue.load(game, "gt")
    result = outcomes(reference.take(reference.collision), Match(game, "idle", "idle"))
    assert result["collision_free_states"] == 0 and result["states"] == reference.collision.sum()
    assert result["avoidable_collision_rate"] is None and result["avoidable_collision_interval"] is None


@pytest.mark.parametrize("types", [("a", "a"), ("a", "na")])
def test_factory_agents_see_the_observations_of_the_env(types):
    from hjgames_env.env import GameEnv
    from training.experiments.baseline_evaluation import env_observations

    env = GameEnv("intersection", types=types)
    observations, _ = env.reset(options={"state": np.array([16.0, 19.0, 18.0, 23.0])})
    batched = env_observations(env.game, np.array([env.game.horizon]), env.state()[None])[0]
    for index, agent in enumerate(("player_0", "player_1")):
        assert batched[index].dtype == observations[agent].dtype
        np.testing.assert_array_equal(batched[index], observations[agent])


@pytest.mark.parametrize("spec", ["idle", "benchmark_agents:constant_speed", "benchmark_agents:constant_speed_parallel"])
def test_constant_speed_collisions_are_those_of_the_kinematics(spec, factory_module):
    game, count = make_game("intersection"), 40
    reference, _ = catalogue.load(game, "gt")
    reference = reference.take(slice(0, count))
    collided, overlap = hand_collisions(game, reference.x0)
    assert np.abs(overlap).min() > 0.002  # no state within two 1 ms collision samples of grazing
    result = score(game, spec, first=count)
    free = reference.collision_free
    assert result["closed_loop_collisions"] == int(collided[reference.converged].sum())
    assert result["avoidable_collision_states"] == np.flatnonzero(collided & free).tolist()
    assert result["avoidable_collisions"] == int((collided & free).sum()) and result["collision_free_states"] == free.sum()
    assert 0 < result["avoidable_collisions"] < result["collision_free_states"]


def test_pretrained_hl_scores_as_its_evaluation_row():
    game = make_game("intersection", types=("a", "na"))
    result = score(game, "pretrained:hl")
    row = result["agents"]["player_0"]["evaluation_rows"]["gt"]
    assert row["test_set"] == "intersection_a_na_test_gt_v4" and result["states"] == row["n_states"] == 600
    assert result["collision_free_states"] == row["n_collision_free_equilibria"]
    assert result["avoidable_collision_rate"] == pytest.approx(row["collision_rate"])
    assert result["closed_loop_collisions"] == row["n_closed_loop_collision"]
    z, collisions, states = 1.959963984540054, result["avoidable_collisions"], result["collision_free_states"]
    rate = collisions / states  # the Wilson interval in closed form
    centre = (rate + z ** 2 / (2 * states)) / (1 + z ** 2 / states)
    half = z * np.sqrt(rate * (1 - rate) / states + z ** 2 / (4 * states ** 2)) / (1 + z ** 2 / states)
    np.testing.assert_allclose(result["avoidable_collision_interval"], [centre - half, centre + half], atol=1e-12)
    assert len(result["cost_gap_mean"]) == 2 and np.isfinite(result["cost_gap_mean"]).all()
    classes = result["avoidable_collisions_by_class"]
    assert sum(entry["states"] for entry in classes.values()) == result["collision_free_states"]
    assert sum(entry["collisions"] for entry in classes.values()) == result["avoidable_collisions"]


def test_a_mixed_match_takes_each_player_from_its_own_agent():
    game = make_game("intersection", types=("a", "na"))
    mixed = score(game, "pretrained:hl", "idle", first=30)
    assert mixed["agents"]["player_0"]["kind"] == "pretrained" and mixed["agents"]["player_1"]["kind"] == "idle"
    assert mixed["cost_gap_mean"] != score(game, "pretrained:hl", first=30)["cost_gap_mean"]


def test_an_sb3_model_zip_scores_as_its_controller(tmp_path):
    from training.experiments import baselines
    from training.experiments.baseline_evaluation import RLController

    settings = baselines.BaselineSettings(algo="ppo", types=("a", "na"), steps=64, copies=1, ppo_rollout=32,
                                          batch_size=32, seed=0)
    model, _ = baselines.train(settings, tmp_path)
    game = make_game("intersection", types=("a", "na"))
    result = score(game, str(tmp_path / "model.zip"), first=8)
    assert result["agents"]["player_0"]["kind"] == "stable_baselines3"
    assert result["agents"]["player_0"]["algorithm"] == "PPO"
    direct = score(game, RLController(model, game, baselines.scaling_for(game)), first=8)
    for key in ("closed_loop_collisions", "cost_gap_mean", "raw_collision_fraction"):
        assert result[key] == direct[key]


def test_a_bad_spec_names_the_accepted_forms(factory_module):
    game = make_game("intersection")
    for spec in ("nonsense", "benchmark_agents:absent", "no_such_module:factory"):
        with pytest.raises(ValueError, match="pretrained:<method>|no function"):
            score(game, spec, first=2)
    with pytest.raises(FileNotFoundError):
        score(game, "pretrained:xyz", first=2)
    with pytest.raises(ValueError, match="--agent-0"):
        main(["benchmark", "--game", "intersection", "--agent", "idle", "--agent-0", "idle"])


def test_the_cli_writes_the_json_and_the_table_reads_it(factory_module, tmp_path, capsys):
    out = tmp_path / "results" / "mixed.json"
    sys.path.remove(str(tmp_path))  # the command makes the working directory importable itself
    sys.modules.pop(factory_module, None)
    code = main(["benchmark", "--game", "intersection", "--types", "a,na", "--agent-0", f"{factory_module}:constant_speed",
                 "--agent-1", "pretrained:hl", "--first", "12", "--out", str(out), "--quiet"])
    assert code == 0 and "avoidable collision rate" in capsys.readouterr().out
    result = json.loads(out.read_text())
    assert result["reference_set"]["name"] == "intersection_a_na_gt" and result["settings"]["first"] == 12
    assert result["reference_set"]["sha256"] == MANIFEST["sets"]["intersection_a_na_gt"]["sha256"]
    assert result["settings"]["collision_check_s"] == pytest.approx(0.001)
    assert result["agents"]["player_0"]["spec"] == "benchmark_agents:constant_speed"
    assert main(["benchmark", "--table", str(out.parent)]) == 0
    table = (out.parent / "README.md").read_text()
    assert table.count("| intersection_a_na_gt |") == 1 and table == markdown([result])


def test_the_table_compares_a_shipped_checkpoint_with_its_evaluation_row(tmp_path):
    result = score(make_game("intersection", types=("a", "na")), "pretrained:hl", first=50)
    (tmp_path / "hl.json").write_text(json.dumps(result))
    line = [line for line in write_table(tmp_path).read_text().splitlines() if "pretrained:hl" in line]
    # the last column is the shipped checkpoint's own X_GT test row, from its metadata
    from controllers.checkpoint import read
    from controllers.pretrained import path

    row = read(path("intersection", ("a", "na"), "hl"))["metadata"]["metrics"]["gt"]
    free = row["n_collision_free_equilibria"]
    collided = round(row["collision_rate"] * free)
    expected = (f"| {100 * row['collision_rate']:.2f} % ({collided}/{free}), raw {row['n_closed_loop_collision']}/"
                f"{row['n_states']} ({row['test_set']}) |")
    assert len(line) == 1 and line[0].endswith(expected)
