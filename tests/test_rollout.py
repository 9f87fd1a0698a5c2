"""rollout(): histories and metrics in one place (eq. 34, success test)."""

import gymnasium as gym
import numpy as np
import pytest

from space_capture.controllers import CLIK, Controller, Zero
from space_capture.rollout import SUMMARY_KEYS, rollout


class Constant(Controller):
    name = "constant"

    def __call__(self, observation):
        return np.array([1.0, -2.0, 0.5, 3.0, -1.5])


class Exploding(Controller):
    name = "exploding"

    def __call__(self, observation):
        raise RuntimeError("boom")


def test_effort_integral_is_the_sum_of_tau_squared_dt():
    env = gym.make("SpaceCapture-v0", scenario="training")
    r = rollout(env, Constant())
    assert r.tau.shape == (50, 5) and r.q.shape == (51, 5) and r.t[-1] == pytest.approx(5.0)
    assert r.J == pytest.approx(50 * 0.1 * (1 + 4 + 0.25 + 9 + 2.25))
    assert set(r.summary()) == set(SUMMARY_KEYS)


def test_zero_torque_does_not_succeed_and_clik_does():
    env = gym.make("SpaceCapture-v0", scenario="training")
    idle, good = rollout(env, Zero()), rollout(env, CLIK())
    assert not idle.success and idle.J == 0.0
    assert good.success and good.max_error_last_1s_m < 0.02
    assert good.cp_op_distances.shape == (50, 3, 2)


def test_success_tolerance_is_a_parameter():
    env = gym.make("SpaceCapture-v0", scenario="training")
    r = rollout(env, CLIK(), success_tolerance=1e-4)
    assert not r.success and not r.failed


def test_controller_exception_is_caught_as_a_failed_episode_when_asked():
    env = gym.make("SpaceCapture-v0", scenario="training")
    with pytest.raises(RuntimeError):
        rollout(env, Exploding())
    r = rollout(env, Exploding(), catch_errors=True)
    assert r.diverged and r.failed and "boom" in r.failure and not r.success


def test_stop_on_failure_ends_at_the_first_violation():
    from space_capture.envs import load_scenario

    s = load_scenario("training").with_(q0=(0.0, 0.0, 0.0, 0.0, 0.0))
    r = rollout(gym.make("SpaceCapture-v0", scenario=s), Zero(), stop_on_failure=True)
    assert r.collided and len(r.t) == 2
