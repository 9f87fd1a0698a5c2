"""The seeded generator draws valid, reproducible tumbling scenarios."""

import numpy as np
import pytest

from space_capture.envs import random_suite
from space_capture.errors import ScenarioError


def test_same_seed_gives_the_same_suite_and_another_seed_differs():
    a, b, c = random_suite(10, seed=3), random_suite(10, seed=3), random_suite(10, seed=4)
    assert a == b
    assert a != c


def test_random_scenarios_respect_their_bounds():
    for s in random_suite(200, seed=0, max_tilt=0.25, max_rate=0.3, max_disturbance=0.003):
        assert np.all(np.abs(s.target_euler0) <= 0.25)
        assert np.linalg.norm(s.target_omega0) <= 0.3 + 1e-12
        assert s.target_inertia is not None
        a, b, c = s.target_inertia
        assert a + b >= c and b + c >= a and a + c >= b
        assert np.all(np.abs(s.disturbance.amplitude) <= 0.003)
        assert s.disturbance.amplitude[3:] == (0.0, 0.0)
    moments = np.array([s.target_inertia for s in random_suite(50, seed=1)])
    assert moments.std() > 0.5  # anisotropic by default


def test_isotropic_and_undisturbed_options():
    for s in random_suite(5, seed=2, anisotropic=False, max_disturbance=0.0):
        assert s.target_inertia == (18.0, 18.0, 18.0)
        assert not s.disturbance.active


def test_bad_generator_arguments_raise():
    with pytest.raises(ScenarioError, match="max_rate"):
        random_suite(3, seed=0, max_rate=-1.0)
    with pytest.raises(ScenarioError, match="n=0"):
        random_suite(0, seed=0)


def test_feasible_suite_keeps_the_capture_face_reachable_and_unfiltered_draws_do_not():
    from space_capture.envs.generator import _reach, is_feasible

    reach = _reach()
    assert reach == 2.5
    assert all(is_feasible(s, reach) for s in random_suite(10, seed=9))
    raw = random_suite(40, seed=9, feasible=False)
    assert not all(is_feasible(s, reach) for s in raw)


def test_paper_scenarios_are_feasible():
    from space_capture.envs import load_scenario
    from space_capture.envs.generator import _reach, is_feasible

    assert is_feasible(load_scenario("training"), _reach())
    assert is_feasible(load_scenario("testing"), _reach())
