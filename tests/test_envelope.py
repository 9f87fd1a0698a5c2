"""The envelope's generator refuses bad arguments by name, in one line, before drawing."""

import numpy as np
import pytest
from conftest import one_line_error

from space_capture.envs.envelope import envelope_scenario, envelope_suite
from space_capture.errors import ScenarioError


def _one_line_error(call) -> str:
    """The message of the ScenarioError that ``call()`` raises, checked to be one line."""
    return one_line_error(call, ScenarioError)


@pytest.mark.parametrize("rng", [None, 3, "seed", np.random.RandomState(0)])
def test_envelope_scenario_refuses_an_rng_that_is_not_a_numpy_generator(rng):
    msg = _one_line_error(lambda: envelope_scenario(rng))
    assert msg.startswith("envelope_scenario: rng=") and "numpy.random.Generator" in msg


@pytest.mark.parametrize(
    "kwargs, key, shown",
    [
        (dict(max_disturbance=1e6), "max_disturbance", "1000000.0"),
        (dict(max_rate=np.float64(-1.0)), "max_rate", "-1.0"),
        (dict(max_rate=3.0), "max_rate", "3.0"),
        (dict(min_rate=None), "min_rate", "None"),
        (dict(min_rate=0.3, max_rate=np.float64(0.2)), "min_rate", "0.3"),
        (dict(duration="x"), "duration", "'x'"),
        (dict(duration=1e4), "duration", "10000.0"),
        (dict(inertia_spread=1.0), "inertia_spread", "1.0"),
        (dict(inertia_spread=True), "inertia_spread", "True"),
    ],
)
def test_envelope_scenario_refuses_a_bad_parameter_by_name_with_plain_numbers(kwargs, key, shown):
    rng = np.random.default_rng(0)
    state = rng.bit_generator.state
    msg = _one_line_error(lambda: envelope_scenario(rng, **kwargs))
    assert msg.startswith(f"envelope_scenario: {key}={shown} ") and "np." not in msg
    assert rng.bit_generator.state == state  # refused before any draw


@pytest.mark.parametrize(
    "n, seed, field", [(2.5, 0, "n"), (True, 0, "n"), (0, 0, "n"), (1, -1, "seed"), (1, "0", "seed")]
)
def test_envelope_suite_refuses_a_count_or_seed_that_is_not_an_integer(n, seed, field):
    msg = _one_line_error(lambda: envelope_suite(n, seed))
    assert msg.startswith(f"envelope_suite: {field}=")


@pytest.mark.parametrize("key", ["name", "max_tilt"])
def test_envelope_suite_refuses_a_keyword_envelope_scenario_does_not_take_from_it(key):
    msg = _one_line_error(lambda: envelope_suite(1, 0, **{key: 0.1}))
    assert f"unknown keyword {key!r}" in msg


def test_envelope_suite_draws_the_same_tumbles_per_seed_with_valid_arguments():
    a, b = envelope_suite(3, 7, min_rate=np.float64(0.1)), envelope_suite(3, 7, min_rate=0.1)
    assert a == b and [s.name for s in a] == ["envelope-7-000", "envelope-7-001", "envelope-7-002"]
