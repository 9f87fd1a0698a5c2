"""Scenario files load into validated dataclasses; bad files fail with named errors."""

import math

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
