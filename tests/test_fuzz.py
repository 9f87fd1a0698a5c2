"""Property tests (hypothesis): whatever a scenario file, a Lambda file, a checkpoint or an
action holds, it either loads -- and the result is valid -- or raises the project's own
error (a subclass of SpaceCaptureError); never a traceback of another type."""

from __future__ import annotations

import json
import math
import tempfile
import tomllib
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from space_capture.controllers import default_lambda
from space_capture.controllers.genes import GENES, LOWER, UPPER, load_lambda
from space_capture.envs.scenario import SCENARIO_DIR, Scenario, load_scenario, scenario_from_dict
from space_capture.errors import CheckpointError, LambdaError, ScenarioError, SpaceCaptureError

FUZZ = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])

#: JSON values of every kind: huge integers, NaN and infinities, deep and wide nesting
json_scalars = (
    st.none()
    | st.booleans()
    | st.integers()
    | st.integers(min_value=2**63, max_value=2**2000)
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=8)
)
json_values = st.recursive(
    json_scalars,
    lambda kids: st.lists(kids, max_size=6) | st.dictionaries(st.text(max_size=6), kids, max_size=4),
    max_leaves=30,
)


_TMP = tempfile.TemporaryDirectory(prefix="space-capture-fuzz-")  # removed at exit


def _in_tmp(data: bytes, suffix: str) -> Path:
    """The one scratch file of this suffix, overwritten by each example."""
    path = Path(_TMP.name) / f"input{suffix}"
    path.write_bytes(data)
    return path


def _loads_or_project_error(load, *args, error: type[SpaceCaptureError] = SpaceCaptureError):
    """Call ``load``; the loader's own project error is a valid outcome (None), anything else
    -- another exception type -- fails the test."""
    try:
        return load(*args)
    except error:
        return None


# -- scenario files ----------------------------------------------------------------------

TRAINING_TOML = (SCENARIO_DIR / "training.toml").read_text()
TRAINING = tomllib.loads(TRAINING_TOML)
#: TOML literals of every type and edge, to splice into a valid file
toml_literals = (
    st.sampled_from(
        [
            "nan",
            "inf",
            "-inf",
            "+nan",
            "0",
            "-0.0",
            "1e400",
            "-1e400",
            "1e-400",
            "9223372036854775807",
            "-9223372036854775808",
            "true",
            '"x"',
            "''",
            "[]",
            "[[]]",
            "[1, 2]",
            "[1, [2]]",
            "[1.0, 2.0, 3.0]",
            "[nan, 0.0, 0.0]",
            "[inf, 1, 1]",
            "{}",
            "{ a = 1 }",
            "1979-05-27",
            "07:32:00",
            "1979-05-27T07:32:00Z",
            "[true, false, true]",
            '["a", "b", "c"]',
            "[0.0, 0.0, 0.0, 0.0, 0.0]",
            "[1e308, 1e308, 1e308]",
            "0x10",
            "1_000",
        ]
    )
    | st.floats(allow_nan=False, allow_infinity=False).map(repr)
    | st.integers().map(str)
    | st.lists(st.floats(allow_nan=False, allow_infinity=False).map(repr) | st.integers().map(str), max_size=7).map(
        lambda v: "[" + ", ".join(v) + "]"
    )
)


def _assert_valid_scenario(s: Scenario) -> None:
    assert isinstance(s, Scenario) and s.n_steps >= 1
    assert all(math.isfinite(x) for x in (*s.q0, *s.qdot0, *s.target_omega0, *s.target_position))
    path = _in_tmp(s.to_toml().encode(), ".toml")
    again = load_scenario(path)  # a loaded scenario round-trips through its own format
    assert again.with_(source=s.source) == s


@FUZZ
@given(st.binary(max_size=300))
def test_any_bytes_as_a_scenario_file_load_or_raise_a_scenario_error(data):
    s = _loads_or_project_error(load_scenario, _in_tmp(data, ".toml"), error=ScenarioError)
    if s is not None:
        _assert_valid_scenario(s)


@FUZZ
@given(st.lists(st.tuples(st.integers(0, 40), toml_literals), min_size=1, max_size=4))
def test_a_valid_scenario_file_with_any_values_spliced_in_loads_or_raises_a_scenario_error(edits):
    lines = [ln.split("#")[0] for ln in TRAINING_TOML.splitlines()]
    keyed = [i for i, ln in enumerate(lines) if "=" in ln]
    for where, literal in edits:
        i = keyed[where % len(keyed)]
        lines[i] = lines[i].split("=")[0] + "= " + literal
    s = _loads_or_project_error(load_scenario, _in_tmp("\n".join(lines).encode(), ".toml"), error=ScenarioError)
    if s is not None:
        _assert_valid_scenario(s)


def _paths(d, prefix=()):
    for k, v in d.items():
        yield (*prefix, k)
        if isinstance(v, dict):
            yield from _paths(v, (*prefix, k))


SCENARIO_PATHS = list(_paths(TRAINING))


@FUZZ
@given(
    st.lists(
        st.tuples(st.sampled_from(SCENARIO_PATHS), json_values | st.lists(json_scalars, min_size=3, max_size=5)),
        min_size=1,
        max_size=3,
    ),
    st.dictionaries(st.text(max_size=5), json_values, max_size=2),
)
def test_a_scenario_dict_with_any_field_values_or_extra_keys_builds_or_raises(edits, extra):
    data = json.loads(json.dumps(TRAINING))
    for path, value in edits:
        node = data
        for k in path[:-1]:
            if not isinstance(node.get(k), dict):  # an earlier edit replaced the section
                node[k] = {}
            node = node[k]
        node[path[-1]] = value
    data.update(extra)
    s = _loads_or_project_error(scenario_from_dict, data, error=ScenarioError)
    if s is not None:
        _assert_valid_scenario(s)


@FUZZ
@given(json_values)
def test_any_json_value_as_a_scenario_dict_builds_or_raises(value):
    s = _loads_or_project_error(scenario_from_dict, value, error=ScenarioError)
    if s is not None:
        _assert_valid_scenario(s)


# -- Lambda files ------------------------------------------------------------------------

VALID_LAMBDA = {
    "lambda": [int(v) if g.integer else float(v) for g, v in zip(GENES, default_lambda(), strict=True)],
    "gene_names": [g.name for g in GENES],
    "meta": {},
}


def _assert_valid_lambda(loaded) -> None:
    lam, meta = loaded
    assert lam.shape == (30,) and lam.dtype == np.float64 and np.all(np.isfinite(lam))
    assert np.all(lam >= LOWER) and np.all(lam <= UPPER) and isinstance(meta, dict)


@FUZZ
@given(st.binary(max_size=300) | json_values.map(lambda v: json.dumps(v).encode()))
def test_any_bytes_or_json_as_a_lambda_file_load_or_raise_a_lambda_error(data):
    loaded = _loads_or_project_error(load_lambda, _in_tmp(data, ".json"), error=LambdaError)
    if loaded is not None:
        _assert_valid_lambda(loaded)


@FUZZ
@given(st.sampled_from(["lambda", "gene_names", "meta"]), json_values, st.booleans(), st.integers(0, 29), json_values)
def test_a_valid_lambda_file_with_any_key_or_gene_changed_loads_or_raises(key, value, change_key, gene, gene_value):
    payload = json.loads(json.dumps(VALID_LAMBDA))
    payload["lambda"][gene] = gene_value
    if change_key:
        payload[key] = value
    loaded = _loads_or_project_error(load_lambda, _in_tmp(json.dumps(payload).encode(), ".json"), error=LambdaError)
    if loaded is not None:
        _assert_valid_lambda(loaded)


@FUZZ
@given(st.integers(1, 3000))
def test_deeply_nested_lambda_json_raises_a_lambda_error(depth):
    payload = {"lambda": json.loads("[" * min(depth, 900) + "]" * min(depth, 900))}
    text = json.dumps(payload) if depth <= 900 else '{"lambda": ' + "[" * depth + "]" * depth + "}"
    assert _loads_or_project_error(load_lambda, _in_tmp(text.encode(), ".json"), error=LambdaError) is None


# -- checkpoints -------------------------------------------------------------------------


@pytest.fixture(scope="module")
def checkpoint_state(tmp_path_factory):
    """A real checkpoint: one generation of a 4-member GA on a 0.5 s scenario."""
    from space_capture.train import GASettings, Trainer

    d = tmp_path_factory.mktemp("ckpt")
    scen = d / "short.toml"
    scen.write_text(load_scenario("training").with_(name="short", duration=0.5).to_toml())
    settings = GASettings(scenario=str(scen), population=4, generations=2)
    Trainer(settings, d / "run", workers=1, progress=False, video=False).run()
    return json.loads((d / "run" / "checkpoint.json").read_text())


def _resume(state_or_bytes) -> object:
    from space_capture.train import Trainer
    from space_capture.train.checkpoint import _digest

    d = Path(_TMP.name) / "run"
    d.mkdir(exist_ok=True)
    if isinstance(state_or_bytes, bytes):
        (d / "checkpoint.json").write_bytes(state_or_bytes)
    else:
        state = dict(state_or_bytes)
        if isinstance(state, dict) and "digest" in state:
            state["digest"] = _digest(state)  # re-signed: the structure checks must catch it
        (d / "checkpoint.json").write_text(json.dumps(state))
    return _loads_or_project_error(
        lambda: Trainer.resume(d, workers=1, progress=False, video=False), error=CheckpointError
    )


def _assert_valid_trainer(t, settings_cls) -> None:
    assert isinstance(t.settings, settings_cls) and 0 <= t.generation <= t.settings.generations
    pop = np.array(t._state["population"], dtype=float)
    assert pop.shape == (t.settings.population, len(t.problem.genes))
    if t.best["genes"] is not None:
        t.problem.validate(np.array(t.best["genes"], dtype=float))
    assert all(math.isfinite(v) or v == math.inf for v in t.cache.values())


def _state_paths(state):
    for k, v in state.items():
        if k in ("digest",):
            continue
        yield (k,)
        if isinstance(v, dict):
            yield from ((k, kk) for kk in list(v)[:20])
        elif isinstance(v, list) and v:
            yield (k, 0)
            yield (k, len(v) - 1)
            if isinstance(v[0], (list, dict)) and v[0]:
                yield (k, 0, 0 if isinstance(v[0], list) else next(iter(v[0])))


def test_the_checkpoint_fixture_resumes(checkpoint_state):
    from space_capture.train import GASettings, Trainer

    t = _resume(checkpoint_state)
    assert isinstance(t, Trainer) and t.generation == 2
    _assert_valid_trainer(t, GASettings)


@FUZZ
@given(st.binary(max_size=300) | json_values.map(lambda v: json.dumps(v).encode()))
def test_any_bytes_or_json_as_a_checkpoint_resume_or_raise_a_checkpoint_error(data):
    assert _resume(data) is None  # nothing random is one of our checkpoints


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.data())
def test_a_checkpoint_with_any_field_changed_resumes_or_raises_a_checkpoint_error(checkpoint_state, data):
    from space_capture.train import GASettings

    state = json.loads(json.dumps(checkpoint_state))
    paths = list(_state_paths(state))
    for _ in range(data.draw(st.integers(1, 3))):
        path = data.draw(st.sampled_from(paths))
        node = state
        try:
            for k in path[:-1]:
                node = node[k]
            node[path[-1]]  # the place still exists after the earlier changes
        except (KeyError, IndexError, TypeError):
            continue
        if isinstance(node, dict if isinstance(path[-1], str) else list):
            node[path[-1]] = data.draw(json_values | st.sampled_from([-1, 0, 1, 2, 3, 4, 5, 10**30, 0.5, "4"]))
    t = _resume(state)
    if t is not None:
        _assert_valid_trainer(t, GASettings)


# -- actions -----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def action_env():
    env = gym.make("SpaceCapture-v0", scenario="training")
    env.reset(seed=0)
    yield env
    env.close()


dtypes = (
    hnp.floating_dtypes()
    | hnp.integer_dtypes()
    | hnp.unsigned_integer_dtypes()
    | hnp.boolean_dtypes()
    | hnp.complex_number_dtypes()
    | hnp.byte_string_dtypes(max_len=4)
    | hnp.unicode_string_dtypes(max_len=4)
    | hnp.datetime64_dtypes()
    | hnp.timedelta64_dtypes()
)
arrays = dtypes.flatmap(
    lambda dt: hnp.arrays(dt, st.sampled_from([(5,), (5,), (), (4,), (6,), (5, 1), (1, 5), (0,), (2, 5)]))
)
odd_actions = (
    arrays
    | json_values
    | st.lists(st.floats() | st.integers(-(2**70), 2**70) | st.none() | st.text(max_size=3), min_size=5, max_size=5)
)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(odd_actions)
def test_any_action_steps_or_raises_an_action_error(action_env, action):
    from space_capture.errors import ActionError

    try:
        obs, reward, terminated, truncated, _info = action_env.step(action)
    except ActionError:
        return
    assert np.all(np.isfinite(obs)) and math.isfinite(reward)
    if terminated or truncated:
        action_env.reset(seed=0)
