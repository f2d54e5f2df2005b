"""Spaces, units, flags, infos and metadata of the PettingZoo envs and the Gymnasium views."""

from __future__ import annotations

import os
import pickle
import warnings

os.environ.setdefault("MPLBACKEND", "Agg")  # "human" rendering must never find a screen in the tests

import gymnasium
import numpy as np
import pytest

from hjgames_env import ENVS, GameEnv, registration
from hjgames_env.games import AGENTS, GAMES, domain_hull, make_game, state_bounds
from hjgames_env.rendering import COLOURS
from hjgames_env.scaling import REWARD_SCALE
from hjgames_env.single_agent import SingleAgentEnv

ALL = sorted(GAMES)


@pytest.mark.parametrize("name", ALL)
@pytest.mark.parametrize("normalize", [False, True])
def test_observation_spaces_are_finite_and_hold_random_episodes(name, normalize):
    """Finite bounds (the sampling boxes widened by STATE_MARGIN, and the game's reach) hold random observations."""
    env = ENVS[name].parallel_env(normalize=normalize, init_domain="hj")
    space = env.observation_space("player_0")
    assert np.isfinite(space.low).all() and np.isfinite(space.high).all()
    assert np.isfinite(env.state_space.low).all() and space == env.observation_space("player_1")
    for episode in range(3):
        observations, _ = env.reset(seed=episode)
        for index, agent in enumerate(env.possible_agents):  # seeded play: the same episodes on every run
            env.action_space(agent).seed(10 * episode + index)
        while env.agents:
            actions = {agent: env.action_space(agent).sample() for agent in env.agents}
            for agent, observation in observations.items():
                assert space.contains(observation), (agent, observation)
            observations, *_ = env.step(actions)
        assert all(space.contains(observation) for observation in observations.values())


def test_the_intersections_reach_under_extreme_controls_stays_inside_the_state_bounds():
    """Constant extreme controls from the hj box's corners (the double integrator's reach) stay in bounds."""
    game = make_game("intersection")
    env = GameEnv(game)
    for corner in (game.domains["hj"].low, game.domains["hj"].high):
        for control in (game.control_low, game.control_high):
            env.reset(options={"state": np.asarray(corner)})
            while env.agents:
                env.step({"player_0": np.asarray(control), "player_1": np.asarray(control)})
            assert env.state_space.contains(env.state()), env.state()


def test_supersuit_normalize_obs_accepts_every_env():
    import supersuit

    for name in ALL:
        env = supersuit.normalize_obs_v0(ENVS[name].parallel_env(), env_min=-1.0, env_max=1.0)
        observations, _ = env.reset(seed=0)
        assert all(np.all(np.abs(o) <= 1.0) for o in observations.values())


@pytest.mark.parametrize("name", ALL)
def test_normalized_parallel_env_matches_the_gymnasium_view_and_round_trips(name):
    """normalize=True: the view's observations, actions in [-1, 1] onto the bounds, reward scale 0.01; invertible."""
    normalized = ENVS[name].parallel_env(normalize=True)
    physical = ENVS[name].parallel_env(indicator=normalized.indicator)
    view = SingleAgentEnv(name, opponent=lambda observation: np.asarray(make_game(name).control_low))
    assert normalized.reward_scale == view.reward_scale == REWARD_SCALE
    assert normalized.observation_space("player_0") == view.observation_space
    assert normalized.action_space("player_0") == view.action_space
    units, _ = normalized.reset(seed=4)
    reference, _ = physical.reset(seed=4)
    first, _ = view.reset(seed=4)
    np.testing.assert_array_equal(units["player_0"], first)
    for index, agent in enumerate(AGENTS):
        back = normalized.scaling.physical_observation(units[agent], index)
        np.testing.assert_allclose(back, reference[agent][: back.size], rtol=1e-6, atol=1e-5)
    unit_action = np.linspace(-1.0, 1.0, len(make_game(name).control_names), dtype=np.float32)
    control = normalized.scaling.action(unit_action)
    np.testing.assert_allclose(normalized.scaling.unit_action(control), unit_action, atol=1e-6)
    _, rewards, _, _, infos = normalized.step({"player_0": unit_action, "player_1": -unit_action})
    _, physical_rewards, _, _, _ = physical.step({"player_0": control,
                                                  "player_1": normalized.scaling.action(-unit_action)})
    np.testing.assert_allclose(infos["player_0"]["action"], control)
    assert rewards["player_0"] == pytest.approx(REWARD_SCALE * physical_rewards["player_0"])


@pytest.mark.parametrize("name", ALL)
def test_player_flag_is_on_in_asymmetric_games_and_independent_of_normalize(name):
    game = make_game(name)
    for normalize in (False, True):
        default = ENVS[name].parallel_env(normalize=normalize)
        assert default.indicator == (not game.symmetric)
        for indicator in (False, True):
            env = ENVS[name].parallel_env(normalize=normalize, indicator=indicator)
            observations, _ = env.reset(seed=0)
            size = 1 + 2 * len(game.player_state_names) + int(indicator)
            assert observations["player_0"].shape == (size,)
            if indicator:
                assert (observations["player_0"][-1], observations["player_1"][-1]) == (-1.0, 1.0)
    view = gymnasium.make("hjgames/LaneChange-v0", normalize=False)  # the flag without learner units
    observation, _ = view.reset(seed=0)
    assert observation.shape == (10,) and observation[-1] == -1.0 and view.observation_space.contains(observation)
    assert ENVS["intersection"].parallel_env(types=("a", "na")).indicator


@pytest.mark.parametrize("name", ALL)
def test_reset_and_step_infos_have_the_same_keys_and_writable_arrays(name):
    env = ENVS[name].parallel_env()
    _, reset_infos = env.reset(seed=0)
    _, _, _, _, step_infos = env.step({agent: env.action_space(agent).sample() for agent in env.agents})
    for agent in env.possible_agents:
        assert set(reset_infos[agent]) == set(step_infos[agent])
        for key in ("running_cost", "control_cost", "penalty_cost", "terminal_cost"):
            assert reset_infos[agent][key] == 0.0
        np.testing.assert_array_equal(reset_infos[agent]["action"], 0.0)
        for info in (reset_infos[agent], step_infos[agent]):
            assert info["state"].flags.writeable and info["action"].flags.writeable
    step_infos["player_0"]["state"][0] = 1e9  # a writable copy: the env's state is untouched
    assert env.state()[0] != 1e9 and step_infos["player_1"]["state"][0] != 1e9
    view = SingleAgentEnv(name)
    _, reset_info = view.reset(seed=0)
    _, _, _, _, step_info = view.step(view.action_space.sample())
    assert set(reset_info) == set(step_info)


@pytest.mark.parametrize("name", ALL)
def test_class_level_metadata_names_the_game_and_its_frame_rate(name):
    module = ENVS[name]
    assert module.ParallelEnv.metadata["name"] == f"{name}_v0" == module.parallel_env.metadata["name"]
    assert module.ParallelEnv.metadata["render_fps"] == 50 == module.parallel_env().metadata["render_fps"]
    assert module.parallel_env(dt=0.05, horizon=3.0 if name in ("intersection", "narrow_road") else 4.0
                               ).metadata["render_fps"] == 20
    assert str(module.parallel_env()) == f"{name}_v0"
    env = pickle.loads(pickle.dumps(module.parallel_env()))
    assert type(env) is module.ParallelEnv


@pytest.mark.parametrize("env_id", sorted(registration.ENV_IDS))
def test_gymnasium_views_declare_max_episode_steps_and_not_is_parallelizable(env_id):
    env = gymnasium.make(env_id)
    assert env.spec.max_episode_steps == env.unwrapped.parallel_env.horizon_steps
    assert "is_parallelizable" not in env.unwrapped.metadata and "is_parallelizable" not in type(env.unwrapped).metadata
    steps, done = 0, False
    env.reset(seed=0)
    while not done:
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        steps, done = steps + 1, terminated or truncated
    assert steps == env.spec.max_episode_steps


def test_max_cycles_above_the_horizon_is_an_error_and_at_the_horizon_is_fine():
    env = ENVS["intersection"].parallel_env(max_cycles=150)
    assert env.max_cycles == env.horizon_steps == 150
    with pytest.raises(ValueError, match="max_cycles 151 exceeds the 150 steps"):
        ENVS["intersection"].parallel_env(max_cycles=151)


def test_only_the_intersection_has_the_xp_domain():
    assert ENVS["intersection"].parallel_env(init_domain="xp").init_domain == "xp"
    for name in ("narrow_road", "lane_change", "two_drones"):
        with pytest.raises(ValueError, match="init_domain must be one of"):
            ENVS[name].parallel_env(init_domain="xp")


def test_human_rendering_without_a_display_warns_clearly(monkeypatch):
    monkeypatch.setenv("SDL_VIDEODRIVER", "offscreen")  # pygame opens only an invisible window
    env = ENVS["intersection"].parallel_env(render_mode="human")
    with pytest.warns(UserWarning, match="no display.*rgb_array"):
        env.reset(seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # once per env, not once per frame
        env.step({agent: env.action_space(agent).sample() for agent in env.agents})
    env.close()


def test_frames_label_each_player_in_its_colour():
    env = ENVS["lane_change"].parallel_env(render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    legend = frame[:40, -90:]
    for colour in COLOURS:
        assert np.all(legend == colour, axis=-1).sum() >= 50  # a filled legend swatch per player


@pytest.mark.parametrize("name", ALL)
def test_every_state_reached_from_the_sampling_hull_lies_in_the_games_reach_and_bounds(name):
    """From the hull's corners and random states, 4,096 rollouts over the horizon (the env's steps): half hold one
    control (each entry at its low, middle or high bound: the extremes that attain a reach), half switch every step
    between bang-bang and uniform controls. Every state lies in game.reach(hull) to rounding, and in state_bounds."""
    from hjgames_env.games import control_dim, state_dim, step

    game, generator = make_game(name), np.random.default_rng(0)
    hull, n, m = domain_hull(game), state_dim(game), control_dim(game)
    low, high = np.asarray(hull.low), np.asarray(hull.high)
    corners = np.where(generator.integers(0, 2, (2048, n)).astype(bool), low, high)
    x = np.concatenate([corners, generator.uniform(low, high, (2048, n))])
    reach, bounds = game.reach(hull), state_bounds(game)
    assert reach.contains(x).all()
    assert np.all(np.asarray(bounds.low) <= reach.low) and np.all(np.asarray(bounds.high) >= reach.high)
    levels = np.stack([game.control_low, 0.5 * (np.asarray(game.control_low) + game.control_high), game.control_high])
    held = np.take_along_axis(levels, generator.integers(0, 3, (len(x) * 2, m)), axis=0).reshape(len(x), 2, m)
    switching = np.arange(len(x)) % 2 == 1
    env = GameEnv(game)
    for index in range(env.horizon_steps):
        if index % 2:
            varying = generator.uniform(game.control_low, game.control_high, (len(x), 2, m))
        else:
            varying = levels[2 * generator.integers(0, 2, (len(x) * 2, m)), np.arange(m)].reshape(len(x), 2, m)
        u = np.where(switching[:, None, None], varying, held)
        x = step(game, x, u, env.dt).state
        outside = ~bounds.contains(x)
        assert not outside.any(), (index, x[outside][:3], bounds)
        np.testing.assert_array_less(reach.low - 1e-9 * np.abs(reach.low) - 1e-12, x.min(axis=0))
        np.testing.assert_array_less(x.max(axis=0), reach.high + 1e-9 * np.abs(reach.high) + 1e-12)


def test_the_integrators_reach_is_its_closed_form_and_attained_by_constant_extreme_controls():
    from hjgames_env.games.vehicles import integrator_reach

    # p = 0, v = -3, a = 1 over 4 s: p(t) = -3 t + t^2 / 2 has its minimum -4.5 at t = 3; a = 2 at most: p(4) = 4
    (position_low, position_high), (velocity_low, velocity_high) = integrator_reach(
        (np.array(0.0), np.array(0.0)), (np.array(-3.0), np.array(-3.0)), (1.0, 2.0), 4.0)
    assert (position_low, position_high, velocity_low, velocity_high) == (-4.5, 4.0, -3.0, 5.0)
    # batched: each entry its own interval; a = 0 keeps the position linear
    (low, high), _ = integrator_reach((np.array([1.0, 0.0]), np.array([2.0, 0.0])),
                                      (np.array([1.0, 0.0]), np.array([1.0, 0.0])), (0.0, 0.0), 2.0)
    np.testing.assert_array_equal(low, [1.0, 0.0])
    np.testing.assert_array_equal(high, [4.0, 0.0])
    # the intersection's reach from its hull is attained: full braking from the lowest corner stops at v = 0
    game = make_game("intersection")
    reach = game.reach(domain_hull(game))
    assert reach.low[1] == 15.0 - 5.0 * 3.0 and reach.high[0] == 105.0 + 32.0 * 3.0 + 0.5 * 10.0 * 9.0


def test_state_bounds_are_the_sampling_hull_widened_by_the_margin():
    from hjgames_env.games import STATE_MARGIN

    game = make_game("intersection")
    bounds = state_bounds(game)
    # hull of gt, xp, hj: d in [15, 105], v in [15, 32]
    assert bounds.low[0] == 15 - STATE_MARGIN * 90 and bounds.high[1] == 32 + STATE_MARGIN * 17
