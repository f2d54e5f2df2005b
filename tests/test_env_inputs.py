"""Bad inputs to the envs and games get clear errors: reset options, states, actions, parameters, flags."""

from __future__ import annotations

import datetime
import warnings

import numpy as np
import pytest

from hjgames_env import ENVS, GameVectorEnv
from hjgames_env.games import GAMES, make_game
from hjgames_env.incomplete import IncompleteInformationEnv
from hjgames_env.single_agent import SingleAgentEnv

ALL = sorted(GAMES)


@pytest.mark.parametrize("name", ALL)
def test_reset_refuses_a_misspelt_option_and_a_non_mapping(name):
    env = ENVS[name].parallel_env()
    state = env.reset(seed=0)[1]["player_0"]["state"]
    for typo in ("State", "states", "stat"):
        with pytest.raises(ValueError, match=f"unknown reset option '{typo}': did you mean 'state'"):
            env.reset(options={typo: state})
    for options in ([1], "state", 3):
        with pytest.raises(ValueError, match="reset options must be a dict"):
            env.reset(options=options)
    with pytest.warns(UserWarning, match="'colour' is not used"):
        env.reset(options={"colour": "red"})


def test_every_view_checks_its_reset_options():
    with pytest.raises(ValueError, match="did you mean 'state'"):
        SingleAgentEnv("intersection").reset(options={"State": [15.0, 20.0, 16.0, 19.0]})
    with pytest.raises(ValueError, match="did you mean 'types'"):
        IncompleteInformationEnv().reset(options={"type": ("a", "na")})
    with pytest.raises(ValueError, match="must be a dict"):
        GameVectorEnv("intersection", 2).reset(options=[1])


@pytest.mark.parametrize("name", ALL)
def test_reset_refuses_states_outside_the_state_bounds(name):
    """A start far outside the game's sampling boxes is refused (rewards would overflow), naming the coordinate."""
    env = ENVS[name].parallel_env()
    state = env.reset(seed=0)[1]["player_0"]["state"]
    far = state.copy()
    far[1] = 1e200
    coordinate = f"{env.game.player_state_names[1]}1 = 1e\\+200"
    with pytest.raises(ValueError, match=f"outside {name}'s state bounds.*{coordinate}"):
        env.reset(options={"state": far})
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no overflow anywhere for the edge of the bounds
        env.reset(options={"state": env.state_space.high})
        env.step({agent: env.action_space(agent).sample() for agent in env.agents})
    with pytest.raises(ValueError, match="outside"):
        GameVectorEnv(name, 2).reset(options={"state": np.stack([state, far])})


@pytest.mark.parametrize(
    "action",
    ["1.0", b"1", True, np.array([True]), datetime.datetime(2026, 1, 1), np.datetime64("2026-01-01"),
     1 + 2j, np.array([1 + 0j]), [object()], None],
    ids=["str", "bytes", "bool", "bool-array", "datetime", "datetime64", "complex", "complex-array", "object", "none"],
)
def test_actions_must_be_real_numeric_arrays(action):
    env = ENVS["intersection"].parallel_env()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action of 'player_1' must be a real numeric array"):
        env.step({"player_0": np.zeros(1), "player_1": action})
    view = SingleAgentEnv("intersection")
    view.reset(seed=0)
    with pytest.raises(ValueError, match="real numeric array"):
        view.step(action)
    vector = GameVectorEnv("intersection", 1)
    vector.reset(seed=0)
    with pytest.raises(ValueError, match="real numeric array"):
        vector.step(np.array([[action], [action]], dtype=object))


def test_integer_and_float_actions_are_accepted():
    env = ENVS["intersection"].parallel_env()
    env.reset(seed=0)
    env.step({"player_0": [1], "player_1": np.array([2], dtype=np.int32)})
    _, _, _, _, infos = env.step({"player_0": np.array([1.5], dtype=np.float16), "player_1": [0.25]})
    assert infos["player_0"]["action"][0] == 1.5 and infos["player_1"]["action"][0] == 0.25


@pytest.mark.parametrize("name", sorted(ENVS))
def test_float32_array_actions_step_as_lists_do(name):
    """The float-array fast path of the action check gives the same step as the general path (lists)."""
    arrays, lists = ENVS[name].parallel_env(), ENVS[name].parallel_env()
    action = arrays.action_space("player_0").sample()
    results = []
    for env, wrap in ((arrays, lambda a: a), (lists, lambda a: a.tolist())):
        env.reset(seed=3)
        results.append(env.step({"player_0": wrap(action), "player_1": wrap(-action)}))
    for first, second in zip(*results):
        for agent in first:
            np.testing.assert_equal(first[agent], second[agent])


@pytest.mark.parametrize(
    "name, parameters, match",
    [("intersection", {"penalty_weight": float("nan")}, "penalty_weight must be finite"),
     ("intersection", {"road_length": -70.0}, "road_length must be positive"),
     ("intersection", {"car_width": 0.0}, "car_width must be positive"),
     ("intersection", {"horizon": float("inf")}, "horizon must be finite"),
     ("intersection", {"progress_weight": -1e-6}, "progress_weight must be >= 0"),
     ("intersection", {"control_low": (11.0,)}, "control_low must be below control_high"),
     ("intersection", {"control_high": (10.0, 1.0)}, "one bound per control"),
     ("intersection", {"target_speed": "18"}, "target_speed must be finite real"),
     ("narrow_road", {"road_length": -1.0}, "road_length must be positive"),
     ("narrow_road", {"turn_weight": 0.0}, "turn_weight must be positive"),
     ("lane_change", {"threshold": float("nan")}, "threshold must be finite"),
     ("lane_change", {"target_lanes": (6.0, float("inf"))}, "target_lanes must be finite"),
     ("two_drones", {"tilt_weight": -100.0}, "tilt_weight must be positive"),
     ("two_drones", {"penalty_weight": True}, "penalty_weight must be finite real")],
)
def test_game_parameters_are_validated_where_they_are_declared(name, parameters, match):
    with pytest.raises(ValueError, match=match):
        make_game(name, **parameters)
    with pytest.raises(ValueError, match=match):
        ENVS[name].parallel_env(**parameters)


@pytest.mark.parametrize("flag", ["terminate_on_collision", "normalize", "indicator"])
@pytest.mark.parametrize("value", ["no", 1, 0.0, "False"])
def test_flags_must_be_bools(flag, value):
    with pytest.raises(ValueError, match=f"{flag} must be True"):
        ENVS["intersection"].parallel_env(**{flag: value})
    if flag != "terminate_on_collision":
        with pytest.raises(ValueError, match=f"{flag} must be True"):
            SingleAgentEnv("intersection", **{flag: value})
    assert ENVS["intersection"].parallel_env(**{flag: np.bool_(True)}).terminate_on_collision == (
        flag == "terminate_on_collision")
