"""Scenario files load into validated dataclasses; bad files fail with named errors."""

import math
import tomllib

import numpy as np
import pytest

from space_capture.envs import load_scenario, shipped_scenarios
from space_capture.envs.scenario import scenario_from_dict
from space_capture.errors import ScenarioError


def test_training_scenario_is_table4():
    s = load_scenario("training")
    assert s.q0 == (math.pi / 2, -math.pi / 3, 0.0, -0.3, -0.1)
    assert s.qdot0 == (0.0,) * 5
    assert s.target_euler0 == (0.0, 0.0, 0.0)
    assert s.target_omega0 == (0.0, -0.2, 0.2)
    assert s.n_steps == 50
    assert not s.disturbance.active


def test_testing_scenario_is_table5_with_cosines_as_shifted_sines():
    s = load_scenario("testing")
    assert s.target_euler0 == (0.0, -0.2, 0.0)
    assert s.target_omega0 == (0.1, -0.3, 0.25)
    for t in (0.0, 1.3, 4.9):
        d = s.disturbance(t)
        expected = [
            0.002 * math.sin(0.025 * t),
            0.002 * math.cos(0.02 * t),
            0.002 * math.cos(0.03 * t + math.pi / 3),
            0.0,
            0.0,
        ]
        assert d == pytest.approx(expected, abs=1e-15)


def test_shipped_names_and_paths_load_the_same(tmp_path):
    assert {"training", "testing"} <= set(shipped_scenarios())
    s = load_scenario("testing")
    path = tmp_path / "mine.toml"
    path.write_text(s.to_toml())
    again = load_scenario(path)
    assert again.with_(source=s.source) == s


def _base():
    return load_scenario("training").to_dict()


@pytest.mark.parametrize(
    "mutate, key, fragment",
    [
        (lambda d: d.pop("duration"), "duration", "missing"),
        (lambda d: d["servicer"].pop("q0"), "servicer.q0", "missing"),
        (lambda d: d.update(colour="red"), "colour", "unknown key"),
        (lambda d: d["target"].update(spin=1), "target.spin", "unknown key"),
        (lambda d: d["servicer"].update(q0=[0.0, 1.0]), "servicer.q0", "length 5"),
        (lambda d: d["target"].update(omega0=[0.0, float("nan"), 0.0]), "target.omega0", "finite"),
        (lambda d: d.update(control_dt=-0.1), "control_dt", "positive"),
        (lambda d: d.update(duration=5.05), "duration", "whole number"),
        (lambda d: d["target"].update(inertia=[1.0, 1.0, 5.0]), "target.inertia", "triangle"),
        (lambda d: d["servicer"].update(q0="zero"), "servicer.q0", "list"),
    ],
)
def test_bad_scenario_names_file_key_and_value(mutate, key, fragment):
    d = _base()
    mutate(d)
    with pytest.raises(ScenarioError) as err:
        scenario_from_dict(d, source="bad.toml")
    msg = str(err.value)
    assert "bad.toml" in msg and repr(key) in msg and fragment in msg


def test_invalid_toml_and_missing_file_fail_clearly(tmp_path):
    p = tmp_path / "broken.toml"
    p.write_text("name = [unclosed")
    with pytest.raises(ScenarioError, match=r"broken\.toml.*not valid TOML"):
        load_scenario(p)
    with pytest.raises(ScenarioError, match="unknown scenario 'nosuch'"):
        load_scenario("nosuch")
    with pytest.raises(ScenarioError, match="does not exist"):
        load_scenario(tmp_path / "absent.toml")
    deep = tmp_path / "deep.toml"
    deep.write_text("a = " + "[" * 5000 + "]" * 5000)  # tomllib recurses: a RecursionError before
    with pytest.raises(ScenarioError, match=r"deep\.toml.*nests too deeply"):
        load_scenario(deep)


def test_a_scenario_stores_its_vectors_as_tuples_of_floats_whatever_sequence_was_given():
    import numpy as np

    s = load_scenario("training")
    given = list(s.q0)
    listed, arrayed = s.with_(q0=given), s.with_(q0=np.array(s.q0), target_inertia=[18, 18, 18])
    given[0] = float("nan")  # the caller's list changes after the checks
    assert listed == s and listed.q0 == s.q0 and isinstance(listed.q0, tuple)
    assert arrayed == s.with_(target_inertia=(18.0, 18.0, 18.0)) and hash(arrayed) == hash(arrayed)
    assert arrayed.target_inertia is not None
    assert all(type(x) is float for x in arrayed.q0 + arrayed.target_inertia)


def test_a_changed_copy_is_named_as_such_in_its_errors_and_equals_by_content():
    import gymnasium as gym

    s = load_scenario("training")
    named = r"training\.toml, with_\(target_position\): key 'target.position'"
    with pytest.raises(ScenarioError, match=named):  # below the admissible range
        s.with_(target_position=(0.5, 0.0, 0.0))
    moved = s.with_(target_position=(1.0, 0.0, 0.0))  # in range, but on the servicer
    assert moved.source.endswith("training.toml, with_(target_position)")
    with pytest.raises(ScenarioError, match=named):
        gym.make("SpaceCapture-v0").reset(options={"scenario": moved})
    assert s.with_(name=s.name) == s and hash(s.with_(name=s.name)) == hash(s)  # the same scenario
    assert s.with_(source="elsewhere").source == "elsewhere"


def test_a_name_with_a_lone_surrogate_is_refused_naming_it():
    with pytest.raises(ScenarioError, match="lone surrogate"):
        load_scenario("training").with_(name="a\ud800b")


def test_scenario_is_frozen():
    s = load_scenario("training")
    with pytest.raises(AttributeError):
        s.duration = 1.0  # type: ignore[misc]  # frozen: the assignment is the test


@pytest.mark.parametrize(
    "changes, key",
    [
        (dict(target_omega0=(0.0, 1e300, 0.0)), "target.omega0"),
        (dict(duration=1e9), "duration"),
        (dict(target_position=(0.5, 0.0, 0.0)), "target.position"),
        (dict(target_inertia=(1e6, 1e6, 1e6)), "target.inertia"),
        (dict(qdot0=(0.0, 0.0, 0.0, 50.0, 0.0)), "servicer.qdot0"),
    ],
)
def test_fields_outside_their_physical_range_are_refused_by_name(changes, key):
    with pytest.raises(ScenarioError, match=f"'{key}'.*admissible range"):
        load_scenario("training").with_(**changes)


def test_an_integer_too_large_for_a_float_is_a_scenario_error(tmp_path):
    text = load_scenario("training").to_toml().replace("duration = 5.0", "duration = " + "9" * 400)
    path = tmp_path / "huge.toml"
    path.write_text(text)
    with pytest.raises(ScenarioError, match="too large for a float"):
        load_scenario(path)


def test_a_folder_that_hides_a_shipped_scenario_is_named_as_such(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "training").mkdir()
    with pytest.raises(ScenarioError, match="training: is a folder, not a scenario file \\(it hides the shipped"):
        load_scenario("training")
    with pytest.raises(ScenarioError, match=r"is a folder, not a scenario file$"):
        load_scenario(tmp_path)


def test_servicer_base_round_trips_through_toml_and_the_paper_files_omit_it():
    import tomllib

    s = load_scenario("training")
    assert s.base == "fixed" and "base" not in s.to_toml()
    f = s.with_(base="free-floating")
    assert 'base = "free-floating"' in f.to_toml()
    assert scenario_from_dict(tomllib.loads(f.to_toml())).base == "free-floating"


def test_unknown_servicer_base_is_a_one_line_error_naming_key_and_value():
    d = load_scenario("training").to_dict()
    d["servicer"]["base"] = "floating"
    with pytest.raises(ScenarioError, match=r"'servicer.base' = 'floating': unknown base") as err:
        scenario_from_dict(d)
    assert "\n" not in str(err.value)
    d["servicer"]["base"] = 1
    with pytest.raises(ScenarioError, match=r"'servicer.base' = 1"):
        scenario_from_dict(d)


def test_disturbance_at_many_times_equals_one_call_per_time_bit_for_bit():
    d = load_scenario("testing").disturbance
    times = np.cumsum(np.full(10, 0.01)) + 3.7
    np.testing.assert_array_equal(d.at(times), np.array([d(t) for t in times]))


def _one_line_error(call, error=ScenarioError) -> str:
    """The message of the ``error`` that ``call()`` raises, checked to be one line."""
    with pytest.raises(error) as err:
        call()
    msg = str(err.value)
    assert "\n" not in msg and "\r" not in msg, msg
    return msg


@pytest.mark.parametrize(
    "changes, key",
    [
        (dict(duration="5"), "duration"),
        (dict(duration=None), "duration"),
        (dict(duration=True), "duration"),
        (dict(control_dt=[0.1]), "control_dt"),
        (dict(control_dt=np.bool_(True)), "control_dt"),
        (dict(q0=None), "servicer.q0"),
        (dict(q0="abcde"), "servicer.q0"),
        (dict(q0=(1, 2, "a", 4, 5)), "servicer.q0"),
        (dict(q0=(True,) * 5), "servicer.q0"),
        (dict(q0=np.zeros((5, 1))), "servicer.q0"),
        (dict(qdot0=(0.0,) * 4), "servicer.qdot0"),
        (dict(target_position={"x": 1.0}), "target.position"),
        (dict(target_euler0=(0.0, None, 0.0)), "target.euler0"),
        (dict(target_omega0=(0.0, float("inf"), 0.0)), "target.omega0"),
        (dict(target_inertia=(1, 1, "x")), "target.inertia"),
        (dict(disturbance="x"), "disturbance"),
        (dict(disturbance=None), "disturbance"),
    ],
)
def test_a_scenario_built_directly_refuses_a_field_of_the_wrong_kind_by_name(changes, key):
    msg = _one_line_error(lambda: load_scenario("training").with_(**changes))
    assert f"key {key!r} = " in msg


@pytest.mark.parametrize(
    "fields, key",
    [
        (("abcde", "abcde", "abcde"), "disturbance.amplitude"),
        (((0.0,) * 5, None, (0.0,) * 5), "disturbance.frequency"),
        (((0.0,) * 5, (0.0,) * 5, (0.0,) * 4), "disturbance.phase"),
        (((True,) * 5, (0.0,) * 5, (0.0,) * 5), "disturbance.amplitude"),
        (((float("nan"),) * 5, (0.0,) * 5, (0.0,) * 5), "disturbance.amplitude"),
    ],
)
def test_a_disturbance_refuses_anything_but_sequences_of_five_real_numbers(fields, key):
    from space_capture.envs.scenario import Disturbance

    msg = _one_line_error(lambda: Disturbance(*fields))
    assert f"key {key!r} = " in msg


@pytest.mark.parametrize(
    "mutate, key",
    [
        (lambda d: d.update(name="two\nlines"), "name"),
        (lambda d: d.update(duration=600.0, control_dt=1e-7), "control_dt"),
        (
            lambda d: d.update(
                disturbance={"amplitude": [float("nan")] * 5, "frequency": [0.0] * 5, "phase": [0.0] * 5}
            ),
            "disturbance.amplitude",
        ),
        (lambda d: d["servicer"].update(q0=[0.0, 0.0, True, 0.0, 0.0]), "servicer.q0"),
    ],
)
def test_scenario_from_dict_refuses_what_a_scenario_refuses_naming_file_and_key(mutate, key):
    d = _base()
    mutate(d)
    msg = _one_line_error(lambda: scenario_from_dict(d, source="bad.toml"))
    assert msg.startswith("bad.toml: ") and f"key {key!r} = " in msg


@pytest.mark.parametrize(
    "changes, steps",
    [
        (dict(control_dt=1e-6), 5_000_000),
        (dict(duration=600.0, control_dt=1e-5), 60_000_000),
        (dict(duration=600.0, control_dt=5e-4), 1_200_000),
    ],
)
def test_an_episode_of_more_than_max_control_steps_is_refused_naming_duration_control_dt_and_count(changes, steps):
    from space_capture.envs.scenario import MAX_CONTROL_STEPS

    msg = _one_line_error(lambda: load_scenario("training").with_(**changes))
    assert "'control_dt'" in msg and "duration / control_dt" in msg and f"= {steps} control steps" in msg
    assert str(MAX_CONTROL_STEPS) in msg
    # at the bound an episode is still accepted
    assert load_scenario("training").with_(duration=500.0, control_dt=5e-4).n_steps == MAX_CONTROL_STEPS


@pytest.mark.parametrize("name", ["two\nlines", "tab\there", "cr\r", "nul\x00", "esc\x1b[31m", "ls\u2028", "del\x7f"])
def test_a_scenario_name_with_a_control_character_is_refused_naming_name(name):
    msg = _one_line_error(lambda: load_scenario("training").with_(name=name))
    assert "key 'name' = " in msg and "control characters" in msg


def test_names_with_a_pipe_and_every_shipped_and_generated_name_pass_the_name_check():
    from space_capture.envs import envelope_suite, random_suite

    assert load_scenario("training").with_(name="a | b, ü").name == "a | b, ü"
    assert all(load_scenario(n).name for n in shipped_scenarios())
    names = [s.name for s in random_suite(2, seed=0, feasible=False) + envelope_suite(2, seed=0)]
    assert names == ["random-0-000", "random-0-001", "envelope-0-000", "envelope-0-001"]


@pytest.mark.parametrize(
    "changes, shown",
    [
        (dict(target_omega0=tuple(np.array([3.0, 0.0, 0.0]))), "[3.0, 0.0, 0.0]"),
        (dict(duration=np.float64(5.05)), "= 5.05: "),
        (dict(target_inertia=np.array([1e6, 1e6, 1e6])), "[1000000.0, 1000000.0, 1000000.0]"),
    ],
)
def test_scenario_errors_show_numpy_values_as_plain_numbers_on_one_line(changes, shown):
    msg = _one_line_error(lambda: load_scenario("training").with_(**changes))
    assert shown in msg and "np." not in msg and "array" not in msg


def test_with_refuses_a_field_a_scenario_does_not_have_by_name():
    msg = _one_line_error(lambda: load_scenario("training").with_(durration=5.0))
    assert "'durration'" in msg and "'duration'" in msg


def test_to_toml_writes_numpy_numbers_as_plain_toml_floats():
    s = load_scenario("training").with_(duration=np.float64(5.0), control_dt=np.float64(0.1))
    text = s.to_toml()
    assert "duration = 5.0\n" in text and "control_dt = 0.1\n" in text
    assert scenario_from_dict(tomllib.loads(text)).to_dict() == load_scenario("training").to_dict()


@pytest.mark.parametrize("name", ["a" * 5000, "b" * 5000 + ".toml"])
def test_a_scenario_path_the_os_cannot_take_is_a_one_line_scenario_error(name):
    with pytest.raises(ScenarioError, match="not a usable scenario path") as err:
        load_scenario(name)
    assert "\n" not in str(err.value) and len(str(err.value)) < 400


def test_a_disturbance_is_amplitude_sin_frequency_t_plus_phase_at_a_time_and_a_column(rng):
    from space_capture.envs.scenario import Disturbance

    a, f, ph = (tuple(rng.normal(size=5).tolist()) for _ in range(3))
    d = Disturbance(a, f, ph)
    t = rng.uniform(0, 30, 10)
    for _ in range(2):  # the arrays made at the first call serve the next
        np.testing.assert_array_equal(d(1.25), np.array(a) * np.sin(np.array(f) * 1.25 + np.array(ph)))
        np.testing.assert_array_equal(d.at(t), np.array([d(x) for x in t]))
    assert d == Disturbance(a, f, ph) and hash(d) == hash(Disturbance(a, f, ph))  # the cache is no field
