"""The batched vector envs: Gymnasium's GameVectorEnv against the parallel env step by step, and its SB3 VecEnv."""

from __future__ import annotations

import numpy as np
import pytest

from hjgames_env.env import GameEnv
from hjgames_env.games import AGENTS, GAMES, sample_states
from hjgames_env.vector import GameVectorEnv

#: (game, game parameters): every game, and the intersection with unequal types (asymmetric: a player flag).
CASES = [(name, {}) for name in sorted(GAMES)] + [("intersection", {"types": ("a", "na")})]
CASE_IDS = [name + ("_a_na" if parameters else "") for name, parameters in CASES]


@pytest.fixture(params=CASES, ids=CASE_IDS)
def case(request):
    return request.param


def widened_uniform(space, shape: tuple, rng: np.random.Generator) -> np.ndarray:
    """Actions uniform in ``space`` widened by a fifth of its width on each side (some get clipped)."""
    low, high = space.low.astype(np.float64), space.high.astype(np.float64)
    width = high - low
    return (low - 0.2 * width + 1.4 * width * rng.random(shape)).astype(np.float32)


@pytest.mark.parametrize("normalize", [True, False])
def test_vector_env_equals_parallel_envs_step_by_step(case, normalize):
    """B parallel envs from the same initial states under the same actions give the vector env's observations,
    rewards, terminations, truncations and collisions, slot 2 b + i = player i of env b, for a whole episode."""
    name, parameters = case
    games = 3
    rng = np.random.default_rng(0)
    vector = GameVectorEnv(name, games, normalize=normalize, **parameters)
    envs = [GameEnv(name, normalize=normalize, **parameters) for _ in range(games)]
    states = sample_states(vector.game, "gt", games, rng)

    def check(vector_result, env_results) -> None:
        observations, rewards, terminations, truncations, collisions = vector_result
        for b, (env_observations, env_rewards, env_terminations, env_truncations, env_infos) in enumerate(env_results):
            for i, agent in enumerate(AGENTS):
                slot = 2 * b + i
                np.testing.assert_allclose(observations[slot], env_observations[agent], rtol=1e-6, atol=1e-6)
                np.testing.assert_allclose(rewards[slot], env_rewards[agent], rtol=1e-9, atol=1e-12)
                assert terminations[slot] == env_terminations[agent]
                assert truncations[slot] == env_truncations[agent]
                assert collisions[slot] == env_infos[agent]["collision"]

    observations, _ = vector.reset(options={"state": states})
    starts = [env.reset(options={"state": state})[0] for env, state in zip(envs, states)]
    zeros, false = np.zeros(2 * games), np.zeros(2 * games, dtype=bool)
    check((observations, zeros, false, false, false),
          [(start, dict.fromkeys(AGENTS, 0.0), dict.fromkeys(AGENTS, False), dict.fromkeys(AGENTS, False),
            {agent: {"collision": False} for agent in AGENTS}) for start in starts])
    assert vector.single_observation_space == envs[0].observation_space("player_0")
    for _ in range(envs[0].horizon_steps):
        actions = widened_uniform(vector.single_action_space, (2 * games,) + vector.single_action_space.shape, rng)
        observations, rewards, terminations, truncations, infos = vector.step(actions)
        results = [env.step({agent: actions[2 * b + i] for i, agent in enumerate(AGENTS)})
                   for b, env in enumerate(envs)]
        check((observations, rewards, terminations, truncations, infos["collision"]), results)
    assert truncations.all() and not any(env.agents for env in envs)


def test_normalize_indicator_and_reward_scale_default_as_the_parallel_env(case):
    name, parameters = case
    for normalize in (True, False):
        vector, env = GameVectorEnv(name, 2, normalize=normalize, **parameters), GameEnv(name, normalize=normalize,
                                                                                         **parameters)
        assert (vector.indicator, vector.reward_scale) == (env.indicator, env.reward_scale)
        assert vector.single_observation_space == env.observation_space("player_0")
        assert vector.single_action_space == env.action_space("player_0")
    with_flag = GameVectorEnv(name, 2, indicator=True, **parameters)
    observations, _ = with_flag.reset(seed=0)
    np.testing.assert_array_equal(observations[:, -1], [-1, 1, -1, 1])


def test_vector_env_runs_whole_episodes_and_autoresets():
    env = GameVectorEnv("intersection", games=4, dt=0.1, types=("a", "na"))
    observations, _ = env.reset(seed=0)
    assert observations.shape == (8, 6) and env.single_observation_space.contains(observations[0])
    states = env.state()
    expected = np.concatenate([states[0, 2:], states[0, :2]]).astype(np.float32)
    np.testing.assert_array_equal(observations[1, 1:5], expected)
    actions = env.action_space.sample()
    for count in range(1, 31):
        observations, rewards, terminations, truncations, infos = env.step(actions)
        assert rewards.shape == (8,) and not terminations.any()
        assert truncations.all() == (count == 30)
    observations, rewards, _, truncations, _ = env.step(actions)  # next-step autoreset
    assert not truncations.any() and (rewards == 0).all() and (observations[:, 0] == np.float32(3.0)).all()
    with pytest.raises(ValueError, match="shape"):
        env.step(actions[:3])
    with pytest.raises(ValueError, match="games"):
        GameVectorEnv("intersection", games=0)


# --- the SB3 VecEnv --------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def sb3_vector():
    """The SB3 adapter module (skipped where stable-baselines3, the ``rl`` extra, is missing)."""
    return pytest.importorskip("hjgames_env.sb3_vector")


def test_sb3_slots_have_the_parallel_envs_spaces_shapes_and_dtypes(sb3_vector, case):
    name, parameters = case
    venv = sb3_vector.simulator_vec_env(name, 3, **parameters)
    env = GameEnv(name, normalize=True, **parameters)
    assert venv.num_envs == 6 and venv.observation_space == env.observation_space("player_0")
    assert venv.action_space == env.action_space("player_0")
    assert np.all(venv.action_space.low == -1) and np.all(venv.action_space.high == 1)
    venv.seed(0)
    observations = venv.reset()
    assert observations.shape == (6, env.scaling.observation_size) and observations.dtype == np.float32
    assert np.all(np.abs(observations) <= 1) and np.all(observations[:, 0] == 1)  # X_GT lies in the hj box
    actions = np.random.default_rng(0).uniform(-1, 1, (6,) + venv.action_space.shape).astype(np.float32)
    observations, rewards, dones, infos = venv.step(actions)
    assert observations.shape == (6, env.scaling.observation_size) and observations.dtype == np.float32
    assert all(venv.observation_space.contains(row) for row in observations)
    assert rewards.shape == (6,) and rewards.dtype == np.float32 and np.all(rewards <= 0)
    assert dones.shape == (6,) and dones.dtype == bool and not dones.any()
    assert len(infos) == 6 and all(type(info["collision"]) is bool for info in infos)


def test_sb3_autoreset_gives_terminal_observations_and_episode_infos(sb3_vector):
    venv = sb3_vector.simulator_vec_env("intersection", 2, dt=0.1)
    venv.seed(0)
    venv.reset()
    actions = np.zeros((4, 1), dtype=np.float32)
    returns = np.zeros(4)
    for _ in range(29):
        _, rewards, dones, infos = venv.step(actions)
        returns += rewards
        assert not dones.any() and not any("terminal_observation" in info for info in infos)
    observations, rewards, dones, infos = venv.step(actions)
    returns += rewards
    assert dones.all()
    for slot, info in enumerate(infos):
        assert info["terminal_observation"][0] == -1 and observations[slot, 0] == 1  # time to go 0, then T
        assert info["TimeLimit.truncated"] is False  # the horizon is the game's end: no value bootstrap
        assert info["episode"]["l"] == 30
        np.testing.assert_allclose(info["episode"]["r"], returns[slot], rtol=1e-5)
    np.testing.assert_array_equal(observations[1, 1:3], observations[0, 3:5])  # a fresh game in both slots
    assert not np.allclose(observations[0, 1:], infos[0]["terminal_observation"][1:])
    _, _, dones, infos = venv.step(actions)
    assert not dones.any() and "episode" not in infos[0]


def test_sb3_seeding_is_reproducible_and_slots_start_apart(sb3_vector):
    first, second, unseeded = (sb3_vector.simulator_vec_env("narrow_road", 4) for _ in range(3))
    assert first.seed(7) == [7] * 8
    second.seed(7)
    a, b = first.reset(), second.reset()
    np.testing.assert_array_equal(a, b)
    assert len(np.unique(a[0::2].round(6), axis=0)) == 4  # distinct games
    np.testing.assert_allclose(a[0, 1:5], a[1, 5:9])  # slots 2b, 2b + 1: the players of game b
    second.seed(8)
    assert not np.allclose(second.reset(), a)
    assert not np.allclose(unseeded.reset(), a)
    for venv in (first, second):
        venv.seed(3)
        venv.reset()
    actions = np.full((8, 2), 0.5, dtype=np.float32)
    np.testing.assert_array_equal(first.step(actions)[0], second.step(actions)[0])


def test_sb3_attributes_and_methods_act_on_the_shared_vector_env(sb3_vector):
    venv = sb3_vector.simulator_vec_env("intersection", 3)
    assert venv.get_attr("games") == [3] * 6 and venv.get_attr("games", indices=[0, 5]) == [3, 3]
    assert venv.get_attr("render_mode") == [None] * 6 and venv.env_is_wrapped(object) == [False] * 6
    venv.reset()
    states = venv.env_method("state", indices=0)
    assert len(states) == 1 and states[0].shape == (3, 4)
    venv.set_attr("reward_scale", 0.5)
    assert venv.get_attr("reward_scale") == [0.5] * 6
    with pytest.raises(ValueError, match="share one simulator"):
        venv.set_attr("reward_scale", 0.1, indices=[0])


def test_ppo_learns_on_the_sb3_vector_env_and_logs_episodes(sb3_vector):
    from stable_baselines3 import PPO

    venv = sb3_vector.simulator_vec_env("lane_change", 2, dt=0.1)
    model = PPO("MlpPolicy", venv, n_steps=32, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=256)
    assert model.num_timesteps == 256
    episodes = list(model.ep_info_buffer)  # 64 lock-steps of 40-step episodes: one episode per slot
    assert len(episodes) == 4 and all(episode["l"] == 40 and episode["r"] < 0 for episode in episodes)
