"""The seeded generator draws valid, reproducible tumbling scenarios."""

import numpy as np
import pytest
from conftest import one_line_error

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
    from space_capture.envs.generator import MAX_SUITE

    with pytest.raises(ScenarioError, match=f"n={10**9} must be an integer in \\[1, {MAX_SUITE}\\]"):
        random_suite(10**9, seed=0)  # refused at once, not drawn for months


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


def _one_line_error(call) -> str:
    """The message of the ScenarioError that ``call()`` raises, checked to be one line."""
    return one_line_error(call, ScenarioError)


@pytest.mark.parametrize("n", [2.5, "3", None, True, False, 0, -1, np.float64(2.0)])
def test_random_suite_refuses_a_count_that_is_not_a_positive_integer(n):
    msg = _one_line_error(lambda: random_suite(n, 0))
    assert msg.startswith("random_suite: n=") and "must be an integer in [1, 100000]" in msg


@pytest.mark.parametrize("seed", [-1, 1.5, "0", None, True])
def test_random_suite_refuses_a_seed_that_is_not_a_non_negative_integer(seed):
    msg = _one_line_error(lambda: random_suite(1, seed))
    assert msg.startswith("random_suite: seed=") and "integer >= 0" in msg


@pytest.mark.parametrize("key", ["name", "max_rat", "rng"])
def test_random_suite_refuses_a_keyword_random_scenario_does_not_take_from_it(key):
    msg = _one_line_error(lambda: random_suite(1, 0, **{key: 0.1}))
    assert f"unknown keyword {key!r}" in msg


@pytest.mark.parametrize(
    "kwargs, key",
    [
        (dict(max_rate="x"), "max_rate"),
        (dict(max_rate=np.float64(5.0)), "max_rate"),
        (dict(max_tilt=-0.1), "max_tilt"),
        (dict(max_tilt=float("inf")), "max_tilt"),
        (dict(max_tilt=100.0), "max_tilt"),
        (dict(inertia_spread=1.0), "inertia_spread"),
        (dict(inertia_spread=None), "inertia_spread"),
        (dict(max_disturbance=1e6), "max_disturbance"),
        (dict(max_disturbance=True), "max_disturbance"),
        (dict(reach="x"), "reach"),
        (dict(reach=-1.0), "reach"),
        (dict(reach=0.0), "reach"),
        (dict(reach=float("nan")), "reach"),
        (dict(anisotropic="no"), "anisotropic"),
        (dict(feasible=None), "feasible"),
    ],
)
def test_random_scenario_refuses_a_bad_parameter_by_name_before_drawing(kwargs, key):
    from space_capture.envs import random_scenario

    rng = np.random.default_rng(0)
    state = rng.bit_generator.state
    msg = _one_line_error(lambda: random_scenario(rng, **kwargs))
    assert msg.startswith(f"random_scenario: {key}=") and "np." not in msg
    assert rng.bit_generator.state == state  # refused up front: no draw, no 10000 attempts


@pytest.mark.parametrize("rng", [3, None, "seed", np.random.RandomState(0)])
def test_random_scenario_refuses_an_rng_that_is_not_a_numpy_generator(rng):
    from space_capture.envs import random_scenario

    msg = _one_line_error(lambda: random_scenario(rng))
    assert msg.startswith("random_scenario: rng=") and "numpy.random.Generator" in msg


def test_random_scenario_names_its_parameters_when_no_draw_is_feasible(monkeypatch):
    from space_capture.envs import generator

    monkeypatch.setattr(generator, "MAX_ATTEMPTS", 2)
    msg = _one_line_error(lambda: generator.random_scenario(np.random.default_rng(0), reach=np.float64(0.5)))
    assert "no feasible scenario in 2 draws" in msg and "reach=0.5" in msg and "max_rate=0.4" in msg


def test_a_suite_is_its_draws_in_turn_and_bad_arguments_fail_before_the_first():
    from space_capture.envs.envelope import envelope_scenario, envelope_suite
    from space_capture.envs.generator import iter_suite, random_scenario

    for suite, draw, prefix in (
        (random_suite, random_scenario, "random"),
        (envelope_suite, envelope_scenario, "envelope"),
    ):
        drawn = iter_suite(f"{prefix}_suite", draw, prefix, 6, 4, {})
        assert list(drawn) == suite(6, 4)
        assert suite(6, 4)[:3] == suite(3, 4)  # the first k of n are the suite of k
    with pytest.raises(ScenarioError, match="n=0"):
        iter_suite("random_suite", random_scenario, "random", 0, 4, {})  # at the call, not at the first next()


def test_scenarios_writes_each_file_as_its_scenario_is_drawn(tmp_path, monkeypatch):
    from space_capture.cli import main
    from space_capture.fileio import write_atomic

    written: list[str] = []

    def counting(path, text, what="output"):
        written.append(str(path))
        if len(written) == 3:
            raise KeyboardInterrupt  # a Ctrl-C after the third file
        return write_atomic(path, text, what)

    monkeypatch.setattr("space_capture.cli.write_atomic", counting)
    assert main(["scenarios", "--n", "10", "--seed", "1", "--out", str(tmp_path)]) == 130
    assert sorted(p.name for p in tmp_path.iterdir()) == ["random-1-000.toml", "random-1-001.toml"]
