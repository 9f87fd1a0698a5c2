"""The capture definition (envs/capture.py) on hand-made histories, and in the env."""

import gymnasium as gym
import numpy as np
import pytest

from space_capture.controllers import make_controller
from space_capture.envs.capture import CaptureCriterion, CaptureMonitor, capture_time
from space_capture.errors import SpaceCaptureError
from space_capture.rollout import rollout

T = np.round(np.arange(0, 3.01, 0.1), 10)


def test_one_second_inside_both_tolerances_captures_at_its_end():
    d = np.where(T >= 0.5, 0.01, 0.5)
    assert capture_time(T, d, np.zeros_like(T)) == pytest.approx(1.5)


def test_a_single_sample_outside_restarts_the_second():
    d = np.where(T >= 0.5, 0.01, 0.5)
    d[10] = 0.03  # t = 1.0 s: 2 cm exceeded once
    assert capture_time(T, d, np.zeros_like(T)) == pytest.approx(2.1)


def test_too_fast_relative_to_the_capture_point_is_not_captured():
    d = np.full_like(T, 0.001)
    assert capture_time(T, d, np.full_like(T, 0.051)) is None
    assert capture_time(T, d, np.full_like(T, 0.049)) == pytest.approx(1.0)


def test_a_collision_before_the_end_of_the_second_spoils_the_capture_for_good():
    d, v = np.full_like(T, 0.001), np.zeros_like(T)
    failed = np.zeros_like(T, dtype=bool)
    failed[10] = True  # the step ending at t = 1.0 s, the very end of the first second
    assert capture_time(T, d, v, failed) is None


def test_a_failure_after_capture_does_not_undo_it():
    failed = np.zeros_like(T, dtype=bool)
    failed[20] = True
    assert capture_time(T, np.full_like(T, 0.001), np.zeros_like(T), failed) == pytest.approx(1.0)


def test_the_monitor_latches_and_the_criterion_is_validated():
    m = CaptureMonitor(CaptureCriterion(hold_time=0.2))
    assert not m.update(0.0, 0.0, 0.0) and not m.update(0.1, 0.0, 0.0)
    assert m.update(0.2, 0.0, 0.0) and m.update(0.3, 9.0, 9.0, failed=True)
    assert m.capture_time == pytest.approx(0.2)
    with pytest.raises(SpaceCaptureError, match="tolerance"):
        CaptureCriterion(tolerance=float("nan"))
    with pytest.raises(SpaceCaptureError, match="one shape"):
        capture_time([0.0, 0.1], [0.0], [0.0, 0.0])


def test_env_reports_capture_and_ends_the_episode_only_when_asked():
    results = {}
    for until in (False, True):
        env = gym.make("SpaceCapture-v0", scenario="testing", terminate_on_capture=until)
        results[until] = rollout(env, make_controller("clik"))
    full, short = results[False], results[True]
    assert full.captured and short.captured
    assert short.capture_time_s == pytest.approx(full.capture_time_s)
    assert short.t[-1] == pytest.approx(short.capture_time_s)
    assert short.t[-1] < full.t[-1]
    # the env's online test agrees with a replay of the recorded history
    assert capture_time(full.t, full.error, full.speed_error) == pytest.approx(full.capture_time_s)
    assert full.summary()["captured"] is True


def test_zero_controller_never_captures():
    r = rollout(gym.make("SpaceCapture-v0", scenario="training"), make_controller("zero"))
    assert not r.captured and r.capture_time_s is None and r.summary()["capture_time_s"] is None


def test_replay_rejects_histories_that_are_not_histories():
    with pytest.raises(SpaceCaptureError, match="increasing"):
        capture_time([0.0, float("nan"), 2.0], [0.0] * 3, [0.0] * 3)
    with pytest.raises(SpaceCaptureError, match="numbers"):
        capture_time(["a"], [0.0], [0.0])
    with pytest.raises(SpaceCaptureError, match="booleans"):
        capture_time([0.0, 0.1], [0.0] * 2, [0.0] * 2, failed=["False", "False"])
    with pytest.raises(SpaceCaptureError, match="tolerance"):
        CaptureCriterion(tolerance=True)
