"""Single-agent Gymnasium views: check_env on every game, registration, agreement with the parallel env, scaling."""

from __future__ import annotations

import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import hjgames_env.registration as registration
from hjgames_env.env import GameEnv
from hjgames_env.games import make_game
from hjgames_env.single_agent import Scaling, SingleAgentEnv

GAMES = ["intersection", "narrow_road", "lane_change", "two_drones"]
# The spaces are finite: Gymnasium's warning about infinite observation bounds fails a test.
pytestmark = pytest.mark.filterwarnings("error:.*observation space m.*infinity")


class ConstantAgent:
    """An opponent with act(agent, observation), like a controllers.ValuePolicy: always the lowest control."""

    def __init__(self, game) -> None:
        self.low = np.asarray(game.control_low, dtype=np.float32)
        self.calls: list[str] = []

    def act(self, agent: str, observation: np.ndarray) -> np.ndarray:
        self.calls.append(agent)
        return self.low


@pytest.mark.parametrize("env_id", sorted(registration.ENV_IDS))
@pytest.mark.parametrize("opponent", ["idle", "random"])
def test_every_registered_view_passes_gymnasium_check_env(env_id, opponent):
    env = gymnasium.make(env_id, opponent=opponent)
    assert env.unwrapped.game.name == registration.ENV_IDS[env_id]
    with warnings.catch_warnings():
        warnings.filterwarnings("error")  # any checker warning fails the test
        warnings.filterwarnings("ignore", message="render_mode='human' has no display")  # headless test machine
        check_env(env.unwrapped)


@pytest.mark.parametrize("game", GAMES)
@pytest.mark.parametrize("normalize", [True, False])
@pytest.mark.filterwarnings("ignore:.*not having a spec")  # built directly, not through gymnasium.make
@pytest.mark.filterwarnings("ignore:.*symmetric and normalized space")  # normalize=False: physical bounds
def test_view_passes_check_env_as_player_1_against_an_agent_and_a_callable(game, normalize):
    agent = ConstantAgent(make_game(game))
    check_env(SingleAgentEnv(game, opponent=agent, learner="player_1", normalize=normalize, indicator=False))
    assert agent.calls and set(agent.calls) == {"player_0"}
    check_env(SingleAgentEnv(game, opponent=lambda observation: agent.low, normalize=normalize, indicator=False))


@pytest.mark.parametrize("game", GAMES)
def test_step_equals_the_parallel_env_with_the_opponents_action(game):
    """Learner units map onto physical units; rewards are reward_scale times the parallel env's; info has both."""
    rng = np.random.default_rng(3)
    opponent = lambda observation: np.asarray(make_game(game).control_high, dtype=np.float32)  # noqa: E731
    view = SingleAgentEnv(game, opponent=opponent, learner="player_1", reward_scale=0.01)
    parallel = GameEnv(game, indicator=False)
    observation, _ = view.reset(seed=5)
    reference, _ = parallel.reset(seed=5)
    np.testing.assert_allclose(observation, view.scaling.observation(reference["player_1"], 1), rtol=1e-6)
    for _ in range(20):
        action = rng.uniform(-1, 1, view.action_space.shape).astype(np.float32)
        observation, reward, _, _, info = view.step(action)
        reference, rewards, _, _, infos = parallel.step(
            {"player_0": opponent(reference["player_0"]), "player_1": view.scaling.action(action)})
        np.testing.assert_array_equal(view.state(), parallel.state())
        assert reward == pytest.approx(0.01 * rewards["player_1"])
        assert info["opponent_reward"] == pytest.approx(rewards["player_0"])
    assert info["costs"][0] > 0 and info["costs"][1] > 0


def test_idle_opponent_keeps_its_speed_on_the_intersection():
    view = SingleAgentEnv("intersection", opponent="idle")
    view.reset(options={"state": [15.0, 20.0, 16.0, 19.0]})
    for _ in range(10):
        view.step(np.array([1.0], dtype=np.float32))
    state = view.state()
    assert state[3] == pytest.approx(19.0) and state[2] == pytest.approx(16.0 + 19.0 * 0.2)
    assert state[1] == pytest.approx(20.0 + 10.0 * 0.2)  # unit action 1 = the highest acceleration, 10 m/s^2


@pytest.mark.parametrize("game", GAMES)
def test_scaling_maps_boxes_onto_the_unit_cube(game):
    game_object = make_game(game)
    scaling = Scaling(game_object, indicator=True)
    low, high = np.asarray(game_object.control_low), np.asarray(game_object.control_high)
    np.testing.assert_allclose(scaling.action([-1.0] * len(low)), low)
    np.testing.assert_allclose(scaling.action([1.0] * len(low)), high)
    control = 0.3 * low + 0.7 * high
    np.testing.assert_allclose(scaling.action(scaling.unit_action(control)), control)
    box = game_object.domains["hj"]
    half = len(box.low) // 2
    corner = np.concatenate([box.low[:half], box.high[half:]])
    for index, ego in enumerate([corner, np.concatenate([corner[half:], corner[:half]])]):
        scaled = scaling.observation(np.concatenate([[0.0], ego]), index)
        expected = np.concatenate([[-1.0], [-1.0] * half, [1.0] * half]) if index == 0 else \
            np.concatenate([[-1.0], [1.0] * half, [-1.0] * half])
        np.testing.assert_allclose(scaled[:-1], expected, atol=1e-6)
        assert scaled[-1] == (-1.0 if index == 0 else 1.0)


def test_player_flag_is_on_by_default_only_for_asymmetric_games():
    assert SingleAgentEnv("lane_change").observation_space.shape == (10,)
    assert SingleAgentEnv("narrow_road").observation_space.shape == (9,)
    assert SingleAgentEnv("intersection", types=("a", "na")).observation_space.shape == (6,)
    assert SingleAgentEnv("intersection", types=("a", "a")).observation_space.shape == (5,)


def test_bad_arguments_raise_clear_errors():
    with pytest.raises(ValueError, match="learner"):
        SingleAgentEnv("intersection", learner="player_2")
    with pytest.raises(ValueError, match="opponent"):
        SingleAgentEnv("intersection", opponent="greedy")
    with pytest.raises(ValueError, match="opponent"):
        SingleAgentEnv("intersection", opponent=3)
    with pytest.raises(ValueError, match="reward_scale"):
        SingleAgentEnv("intersection", reward_scale=0.0)
    view = SingleAgentEnv("intersection")
    view.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        view.step(np.zeros(2, dtype=np.float32))


def test_register_envs_is_idempotent_and_lists_four_games():
    assert registration.register_envs() == registration.register_envs()
    assert sorted(registration.ENV_IDS.values()) == sorted(GAMES)


def test_make_with_a_module_prefix_imports_the_registration_itself():
    env = gymnasium.make("hjgames_env.registration:hjgames/TwoDrones-v0", opponent="idle")
    observation, _ = env.reset(seed=0)
    assert observation.shape == (13,) and env.unwrapped.game.name == "two_drones"
