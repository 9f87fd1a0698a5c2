"""SpaceCaptureRandom-v0: seeded draws, one episode per seed, Gymnasium's checker."""

import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from conftest import unwrapped
from gymnasium.utils.env_checker import check_env

from space_capture.envs import load_scenario
from space_capture.errors import EnvError


def _episode(env, seed, steps=5):
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for _ in range(steps):
        out.append(env.step(np.zeros(5))[0])
    return np.array(out)


def test_same_seed_same_episode_other_seed_other_episode():
    env = gym.make("SpaceCaptureRandom-v0")
    a, b, c = _episode(env, 0), _episode(env, 123), _episode(env, 0)
    np.testing.assert_array_equal(a, c)
    assert np.abs(a - b).max() > 0.1
    assert unwrapped(env).scenario.duration == 30.0


def test_random_suite_and_explicit_scenario_are_honoured():
    env = gym.make("SpaceCaptureRandom-v0", suite="random")
    env.reset(seed=1)
    assert unwrapped(env).scenario.duration == 5.0
    env.reset(options={"scenario": "testing"})
    assert unwrapped(env).scenario.name == "testing"
    with pytest.raises(EnvError, match="suite='spiral'"):
        gym.make("SpaceCaptureRandom-v0", suite="spiral")


def test_normalised_random_task_passes_check_env_without_advisories():
    env = unwrapped(gym.make("SpaceCaptureRandom-v0", normalize_actions=True))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env, skip_render_check=True)
    assert [str(w.message) for w in caught] == []


def test_random_env_pickles_with_its_suite():
    env = unwrapped(gym.make("SpaceCaptureRandom-v0", suite="random"))
    clone = pickle.loads(pickle.dumps(env))
    assert clone.suite == "random"


@pytest.mark.parametrize("seed", [2.5, "x", -1, True])
def test_random_task_refuses_a_seed_that_is_not_a_whole_number_at_least_zero(seed):
    env = gym.make("SpaceCaptureRandom-v0")
    with pytest.raises(EnvError, match=r"^seed=.* must be None or a whole number >= 0$"):
        env.reset(seed=seed)


def test_a_drawn_start_that_reset_refuses_is_drawn_again_deterministically():
    """A base target 1.4 m ahead: about a quarter of the drawn attitudes turn its box into
    the servicer's, and reset refused them (an autoreset would stop a training run)."""
    base = load_scenario("training").with_(target_position=(1.4, 0.0, 0.0))
    env = gym.make("SpaceCaptureRandom-v0", scenario=base)
    starts = [env.reset(seed=s)[0] for s in range(60)]
    np.testing.assert_array_equal(env.reset(seed=7)[0], starts[7])
    assert len({s[10:14].tobytes() for s in starts}) == 60  # every seed its own tumble
