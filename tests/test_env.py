"""The PettingZoo envs: PettingZoo's own test suite, SuperSuit, pickling, physics by hand, bad inputs."""

from __future__ import annotations

import importlib
import os
import pickle
import warnings

os.environ.setdefault("MPLBACKEND", "Agg")  # "human" rendering must never need a screen in the tests

import numpy as np
import pytest
from pettingzoo.test import api_test, max_cycles_test, parallel_api_test, parallel_seed_test, render_test, seed_test
from pettingzoo.test import state_test

from hjgames_env.games import make_game, step

MODULES = ["intersection_v0", "narrow_road_v0", "lane_change_v0", "two_drones_v0"]
# An action that keeps every speed constant: zero acceleration (cars) or hover (drones).
STEADY = {"intersection_v0": [0.0], "narrow_road_v0": [0.0, 0.0], "lane_change_v0": [0.0, 0.0],
          "two_drones_v0": [0.0, 0.0, 9.81]}

# The spaces are finite: PettingZoo's warning about infinite bounds fails a test.
pytestmark = [pytest.mark.filterwarnings("error:.*space value is.*infinity"),
              pytest.mark.filterwarnings("ignore:reset option 'options' is not used")]  # PettingZoo's API tests


@pytest.fixture(params=MODULES)
def module(request):
    return importlib.import_module(f"hjgames_env.{request.param}")


def steady(module) -> dict:
    # float64: float32(9.81) is not exactly g, so a float32 hover would drift by ~1e-7 m/s^2.
    action = np.asarray(STEADY[module.__name__.rsplit(".", 1)[1]], dtype=np.float64)
    return {"player_0": action, "player_1": action.copy()}


def random_actions(env, rng: np.random.Generator) -> dict:
    return {agent: rng.uniform(env.action_space(agent).low, env.action_space(agent).high).astype(np.float32)
            for agent in env.agents}


def test_parallel_api(module):
    parallel_api_test(module.parallel_env(), num_cycles=1000)


def test_aec_api(module):
    api_test(module.env(), num_cycles=300)


def test_raw_env_is_an_unwrapped_aec_env(module):
    api_test(module.raw_env(), num_cycles=50)


def test_parallel_seed(module):
    parallel_seed_test(module.parallel_env)


def test_aec_seed(module):
    seed_test(module.env, num_cycles=50)


def test_whole_episodes_are_deterministic_given_the_seed(module):
    """PettingZoo's seed test compares only the first step; compare every step of two seeded episodes."""
    runs = []
    for _ in range(2):
        env, rng = module.parallel_env(), np.random.default_rng(7)
        history = [env.reset(seed=3)]
        while env.agents:
            history.append(env.step(random_actions(env, rng)))
        runs.append(history)
    assert len(runs[0]) == env.horizon_steps + 1
    for first, second in zip(*runs):
        np.testing.assert_equal(first, second)


def test_different_seeds_draw_different_initial_states(module):
    env = module.parallel_env()
    env.reset(seed=0)
    first = env.state()
    env.reset(seed=1)
    assert not np.array_equal(first, env.state())


def test_max_cycles(module):
    max_cycles_test(module)


def test_render(module):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # matplotlib's Agg backend cannot show a window
        render_test(module.env)


def test_rgb_array_marks_a_collision():
    from hjgames_env import intersection_v0

    env = intersection_v0.parallel_env(render_mode="rgb_array")
    env.reset(options={"state": [10.0, 18.0, 60.0, 18.0]})
    clear = env.render()
    env.reset(options={"state": [36.0, 18.0, 36.0, 18.0]})
    crash = env.render()
    red = lambda frame: np.sum((frame[..., 0] > 200) & (frame[..., 1] < 60) & (frame[..., 2] < 60))  # noqa: E731
    assert clear.shape == crash.shape and clear.dtype == np.uint8
    assert red(crash) > red(clear) + 1000


def test_state(module):
    state_test(module.env(), module.parallel_env())


def test_supersuit_vector_env_smoke(module):
    import supersuit

    vector = supersuit.pettingzoo_env_to_vec_env_v1(module.parallel_env(max_cycles=5))
    vector = supersuit.concat_vec_envs_v1(vector, 2, num_cpus=0, base_class="gymnasium")
    observations, _ = vector.reset(seed=0)
    assert observations.shape == (4, vector.observation_space.shape[0])
    for _ in range(7):  # past max_cycles: exercises the auto-reset
        actions = np.stack([vector.action_space.sample() for _ in range(4)])
        observations, rewards, terminations, truncations, _ = vector.step(actions)
        assert np.isfinite(observations).all() and np.isfinite(rewards).all() and rewards.shape == (4,)
    vector.close()


def test_pickle_round_trip_continues_identically(module):
    env, rng = module.parallel_env(), np.random.default_rng(0)
    env.reset(seed=5)
    for _ in range(3):
        env.step(random_actions(env, rng))
    clone = pickle.loads(pickle.dumps(env))
    actions = random_actions(env, rng)
    np.testing.assert_equal(env.step(actions), clone.step(actions))
    np.testing.assert_equal(env.reset(), clone.reset())  # the rng travelled too


def test_env_step_equals_batched_simulator_step(module):
    from hjgames_env.simulator import BatchedSimulator

    env, rng = module.parallel_env(indicator=False), np.random.default_rng(1)
    env.reset(seed=2)
    simulator = BatchedSimulator(env.game, env.dt)
    simulator.reset(env.state()[None])
    for _ in range(3):
        actions = random_actions(env, rng)
        observations, rewards, _, _, infos = env.step(actions)
        result = simulator.step(np.stack([actions["player_0"], actions["player_1"]])[None])
        np.testing.assert_array_equal(env.state(), result.state[0])
        np.testing.assert_array_equal([-rewards["player_0"], -rewards["player_1"]], result.cost[0])
        assert infos["player_0"]["collision_margin"] == result.margin[0]
        np.testing.assert_array_equal(observations["player_1"], simulator.observations()[0, 1])


def test_env_step_is_the_games_step(module):
    env = module.parallel_env()
    env.reset(seed=4)
    before, actions = env.state(), steady(module)
    _, rewards, _, _, infos = env.step(actions)
    expected = step(env.game, before, np.stack(list(actions.values())).astype(np.float64), env.dt)
    np.testing.assert_array_equal(env.state(), expected.state)
    assert rewards["player_1"] == -expected.cost[1]
    assert infos["player_0"]["collision"] == bool(expected.margin < 0)


def test_steady_action_keeps_velocities_and_moves_positions_linearly(module):
    env = module.parallel_env(init_domain="gt")
    env.reset(seed=0)
    start = env.state()
    steps = 10
    for _ in range(steps):
        env.step(steady(module))
    end, t = env.state(), steps * env.dt
    name = env.game.name
    if name == "intersection":
        np.testing.assert_allclose(end[1::2], start[1::2], rtol=0, atol=1e-12)
        np.testing.assert_allclose(end[0::2], start[0::2] + t * start[1::2], rtol=1e-12)
    elif name in ("narrow_road", "lane_change"):
        speed, heading = start[3::4], start[2::4]
        np.testing.assert_allclose(end[3::4], speed, atol=1e-12)
        np.testing.assert_allclose(end[2::4], heading, atol=1e-12)
        np.testing.assert_allclose(end[0::4], start[0::4] + t * speed * np.cos(heading), rtol=1e-12)
        np.testing.assert_allclose(end[1::4], start[1::4] + t * speed * np.sin(heading), atol=1e-11)
    else:
        velocity = start.reshape(2, 6)[:, 3:]
        np.testing.assert_allclose(end.reshape(2, 6)[:, 3:], velocity, atol=1e-12)
        np.testing.assert_allclose(end.reshape(2, 6)[:, :3], start.reshape(2, 6)[:, :3] + t * velocity, atol=1e-12)


def test_observations_are_ego_first(module):
    env = module.parallel_env()
    observations, _ = env.reset(seed=0)
    x, half = env.state(), env.state().size // 2
    assert observations["player_0"].dtype == np.float32
    flags = ([-1.0], [1.0]) if not env.game.symmetric else ([], [])  # the player flag of asymmetric games
    np.testing.assert_array_equal(observations["player_0"],
                                  np.concatenate([[env.horizon], x, flags[0]]).astype(np.float32))
    np.testing.assert_array_equal(observations["player_1"],
                                  np.concatenate([[env.horizon], x[half:], x[:half], flags[1]]).astype(np.float32))
    observations, *_ = env.step(steady(module))
    assert observations["player_0"][0] == np.float32(env.horizon - env.dt)


def test_rewards_sum_to_minus_the_total_cost_and_episode_ends_at_the_horizon(module):
    from hjgames_env.simulator import rollout

    env = module.parallel_env()
    env.reset(seed=6)
    x0, actions = env.state(), steady(module)
    returns, cycles = np.zeros(2), 0
    while env.agents:
        _, rewards, terminations, truncations, infos = env.step(actions)
        returns += [rewards["player_0"], rewards["player_1"]]
        cycles += 1
    assert cycles == env.horizon_steps and truncations == {"player_0": True, "player_1": True}
    assert terminations == {"player_0": False, "player_1": False}
    assert infos["player_0"]["terminal_cost"] == env.game.terminal_cost(env.state())[0]
    control = np.stack(list(actions.values())).astype(np.float64)
    result = rollout(env.game, lambda tau, x: np.broadcast_to(control, (len(x),) + control.shape), x0[None], env.dt)
    np.testing.assert_allclose(-returns, result.cost[0], rtol=1e-10)


def test_terminate_on_collision_ends_both_players(module):
    env = module.parallel_env(terminate_on_collision=True)
    crash = {"intersection": [36.0, 18.0, 36.0, 18.0], "narrow_road": [35.0, 3.0, 0.0, 18.0, 35.0, 3.0, 0.0, 18.0],
             "lane_change": [1.0, 3.0, 0.0, 18.0, 1.0, 3.5, 0.0, 18.0],
             "two_drones": [2.5, 2.5, 0.0, 0.0, 0.0, 0.0, 2.5, 2.5, 0.0, 0.0, 0.0, 0.0]}[env.game.name]
    _, infos = env.reset(options={"state": crash})
    assert infos["player_0"]["collision"]
    _, _, terminations, truncations, infos = env.step(steady(module))
    assert terminations == {"player_0": True, "player_1": True} and not any(truncations.values())
    assert infos["player_1"]["collision"] and infos["player_1"]["collision_margin"] < 0
    assert env.agents == []
    with pytest.raises(RuntimeError, match="reset"):
        env.step(steady(module))


def test_out_of_range_actions_are_clipped_and_reported(module):
    env = module.parallel_env()
    env.reset(seed=0)
    space = env.action_space("player_0")
    actions = {"player_0": space.high + 100.0, "player_1": space.low - 100.0}
    _, _, _, _, infos = env.step(actions)
    np.testing.assert_allclose(infos["player_0"]["action"], space.high, rtol=1e-6)
    np.testing.assert_allclose(infos["player_1"]["action"], space.low, rtol=1e-6)


@pytest.mark.parametrize(
    "change, match",
    [
        (lambda a, m: {**a, "player_0": np.full(m, np.nan)}, "player_0.*not finite"),
        (lambda a, m: {**a, "player_1": np.full(m, np.inf)}, "player_1.*not finite"),
        (lambda a, m: {**a, "player_0": np.zeros(m + 1)}, "player_0.*shape"),
        (lambda a, m: {**a, "player_1": [[0.0] * m]}, "player_1.*shape"),
        (lambda a, m: {**a, "player_0": "fast"}, "player_0.*numeric"),
        (lambda a, m: {**a, "player_1": np.array(["fast"] * m)}, "player_1.*numeric"),
        (lambda a, m: {"player_0": a["player_0"]}, "missing.*player_1"),
        (lambda a, m: {**a, "player_2": a["player_0"]}, "unknown agent.*player_2"),
        (lambda a, m: list(a.values()), "dict"),
    ],
)
def test_bad_actions_raise(module, change, match):
    env = module.parallel_env()
    env.reset(seed=0)
    actions = steady(module)
    with pytest.raises(ValueError, match=match):
        env.step(change(actions, len(actions["player_0"])))


def test_bad_reset_state_raises(module):
    env = module.parallel_env()
    n = env.state_space.shape[0]
    with pytest.raises(ValueError, match="shape"):
        env.reset(options={"state": np.zeros(n + 1)})
    with pytest.raises(ValueError, match="finite"):
        env.reset(options={"state": np.full(n, np.nan)})


@pytest.mark.parametrize(
    "kwargs, match",
    [({"dt": 0.0}, "dt"), ({"dt": 0.07}, "multiple"), ({"horizon": -1.0}, "horizon"),
     ({"init_domain": "nowhere"}, "init_domain"), ({"render_mode": "ansi"}, "render_mode"),
     ({"max_cycles": 0}, "max_cycles"), ({"no_such_parameter": 1}, "parameters")],
)
def test_bad_arguments_raise(module, kwargs, match):
    with pytest.raises(ValueError, match=match):
        module.parallel_env(**kwargs)


def test_reset_from_a_given_state_and_arguments_pass_through():
    from hjgames_env import intersection_v0

    env = intersection_v0.parallel_env(types=("a", "na"), dt=0.05, horizon=1.5, init_domain="xp")
    assert env.game == make_game("intersection", types=("a", "na"), horizon=1.5) and env.horizon_steps == 30
    _, infos = env.reset(seed=0, options={"state": [20.0, 19.0, 25.0, 21.0]})
    np.testing.assert_array_equal(env.state(), [20.0, 19.0, 25.0, 21.0])
    np.testing.assert_array_equal(infos["player_1"]["state"], env.state())
    draws = np.array([env.reset(seed=seed)[1]["player_0"]["state"] for seed in range(20)])
    assert env.game.domains["xp"].contains(draws).all()
    assert (draws[:, 0::2] > 20.0).any()  # X_XP reaches d = 30 m, X_GT only 20 m


SYMMETRIC_CASES = {
    "intersection_v0": ([30.0, 20.0, 31.0, 21.0], [1.0], [-2.0]),
    "narrow_road_v0": ([30.0, 2.8, 0.01, 20.0, 31.0, 3.1, -0.01, 21.0], [1.0, 0.2], [-2.0, -0.1]),
    "two_drones_v0": ([2.0, 2.1, 0.05, 3.0, 2.5, 0.02, 2.2, 1.9, -0.05, 2.8, 3.1, 0.0],
                      [0.01, -0.02, 9.0], [-0.03, 0.04, 10.5]),
}


@pytest.mark.parametrize("name", sorted(SYMMETRIC_CASES))
def test_mirror_symmetric_games_treat_players_alike(name):
    """In a symmetric game, swapping the players' states and actions swaps their observations and rewards."""
    env = importlib.import_module(f"hjgames_env.{name}").parallel_env()
    assert env.game.symmetric
    state, first, second = (np.asarray(value) for value in SYMMETRIC_CASES[name])
    half = state.size // 2
    env.reset(options={"state": state})
    observations, rewards, *_ = env.step({"player_0": first, "player_1": second})
    env.reset(options={"state": np.concatenate([state[half:], state[:half]])})
    swapped_observations, swapped_rewards, *_ = env.step({"player_0": second, "player_1": first})
    np.testing.assert_allclose(observations["player_0"], swapped_observations["player_1"], rtol=1e-6)
    np.testing.assert_allclose(rewards["player_0"], swapped_rewards["player_1"], rtol=1e-12)
    np.testing.assert_allclose(rewards["player_1"], swapped_rewards["player_0"], rtol=1e-12)
