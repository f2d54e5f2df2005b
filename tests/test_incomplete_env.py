"""The incomplete-information intersection wrapper: PettingZoo's tests, hidden types, beliefs in infos."""

from __future__ import annotations

import numpy as np
import pytest
from belief_values import quadratic_values
from pettingzoo.test import parallel_api_test, parallel_seed_test

from controllers.belief import BeliefAgents
from hjgames_env.incomplete import IncompleteInformationEnv, parallel_env

pytestmark = [pytest.mark.filterwarnings("error:.*space value is.*infinity"),
              pytest.mark.filterwarnings("ignore:reset option 'options' is not used")]  # PettingZoo's API tests


def make_env(**kwargs) -> IncompleteInformationEnv:
    return IncompleteInformationEnv(BeliefAgents(quadratic_values()), dt=0.05, **kwargs)


@pytest.mark.parametrize("with_belief", [True, False])
def test_parallel_api(with_belief):
    parallel_api_test(make_env() if with_belief else IncompleteInformationEnv(dt=0.05), num_cycles=200)


def test_parallel_seed():
    parallel_seed_test(lambda: make_env(prior=(0.8, 0.8)))


def test_observations_show_own_type_only():
    env = make_env()
    observations, infos = env.reset(seed=0, options={"types": ("na", "a"), "state": [17.0, 20.0, 16.0, 19.0]})
    np.testing.assert_array_equal(observations["player_0"], np.float32([3.0, 17.0, 20.0, 16.0, 19.0, 0.0]))
    np.testing.assert_array_equal(observations["player_1"], np.float32([3.0, 16.0, 19.0, 17.0, 20.0, 1.0]))
    assert infos["player_0"]["type"] == "na" and infos["player_1"]["type"] == "a"
    assert env.env.game.types == ("na", "a")  # rewards follow the true types


def test_beliefs_in_infos_follow_the_belief_model_on_the_applied_actions():
    env = make_env(prior=(0.8, 0.3))
    reference = BeliefAgents(quadratic_values())
    state = [17.0, 20.0, 16.0, 19.0]
    _, infos = env.reset(seed=1, options={"types": ("a", "na"), "state": state})
    reference.reset(("a", "na"), (0.8, 0.3))
    assert infos["player_0"]["belief"] == 0.3 and infos["player_1"]["belief"] == 0.8
    rng = np.random.default_rng(0)
    for step in range(5):
        before = env.state()[None]
        actions = {agent: rng.uniform(-8, 12, 1).astype(np.float32) for agent in env.agents}  # some get clipped
        _, _, _, _, infos = env.step(actions)
        applied = np.clip(np.stack([actions["player_0"], actions["player_1"]]).astype(np.float64), -5, 10)
        beliefs = reference.observe(np.array([3.0 - 0.05 * step]), before, applied[None])
        assert infos["player_0"]["belief"] == pytest.approx(beliefs[0, 1], rel=1e-12)
        assert infos["player_1"]["belief"] == pytest.approx(beliefs[0, 0], rel=1e-12)


def test_types_are_sampled_with_the_given_probability():
    env = parallel_env(aggressive_probability=0.25)
    drawn = []
    env.reset(seed=0)
    for _ in range(400):
        env.reset()
        drawn.extend(env.types)
    assert 0.19 < np.mean(np.array(drawn) == "a") < 0.31
    all_aggressive = parallel_env(aggressive_probability=1.0)
    all_aggressive.reset(seed=3)
    assert all_aggressive.types == ("a", "a")


def test_bad_arguments_are_reported():
    with pytest.raises(ValueError, match="types"):
        IncompleteInformationEnv(types=("a", "a"))
    with pytest.raises(ValueError, match="prior"):
        IncompleteInformationEnv(prior=(0.5, 1.5))
    env = make_env()
    with pytest.raises(ValueError, match="types"):
        env.reset(options={"types": ("a", "x")})
