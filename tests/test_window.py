"""Capture windows (envs/window.py) and the envelope oracle (envs/envelope.py)."""

import math
from typing import Any

import mujoco
import numpy as np
import pytest

from space_capture.envs.envelope import CLEAR_SPEC, envelope_suite, oracle, window_track
from space_capture.envs.model import Indices, PhysicalParameters, load_model
from space_capture.envs.window import WindowSpec, find_window, geometry
from space_capture.errors import ScenarioError, SpaceCaptureError
from space_capture.rotations import euler321_to_quat


def test_geometry_of_a_face_looking_at_the_servicer():
    dist, facing = geometry(np.array([[2.0, 0.0, 0.0]]), np.array([[-1.0, 0.0, 0.0]]))
    assert dist[0] == pytest.approx(2.0) and facing[0] == pytest.approx(0.0)
    _, edge_on = geometry(np.array([[2.0, 0.0, 0.0]]), np.array([[0.0, 1.0, 0.0]]))
    assert edge_on[0] == pytest.approx(math.pi / 2)


def test_window_needs_the_whole_approach_and_tracking_time():
    spec = WindowSpec(transfer_time=1.0, dock_time=0.5, track_time=1.0)
    t = np.round(np.arange(0, 10.01, 0.1), 10)
    facing = np.where((t >= 4.0) & (t <= 6.0), 0.1, 2.0)
    w = find_window(t, np.full_like(t, 2.0), facing, 2.5, spec)
    assert w is None  # 2 s of window, 2.5 s of transfer, docking and tracking
    facing = np.where((t >= 3.0) & (t <= 6.5), 0.1, 2.0)
    w = find_window(t, np.full_like(t, 2.0), facing, 2.5, spec)
    assert w is not None
    assert (w.start, w.dock, w.open, w.close) == pytest.approx((3.0, 4.0, 3.0, 6.5))
    assert find_window(t, np.full_like(t, 2.4), facing, 2.5, spec) is None  # out of reach


def test_a_dock_mask_moves_the_docking_to_the_first_admitted_time():
    spec = WindowSpec(transfer_time=1.0, dock_time=0.5, track_time=1.0)
    t = np.round(np.arange(0, 10.01, 0.1), 10)
    facing = np.where((t >= 3.0) & (t <= 8.0), 0.1, 2.0)
    args = (t, np.full_like(t, 2.0), facing, 2.5, spec)
    first = find_window(*args)
    assert first is not None and first.dock == pytest.approx(4.0)
    w = find_window(*args, dock_mask=t >= 5.0)
    assert w is not None
    assert (w.start, w.dock, w.open, w.close) == pytest.approx((4.0, 5.0, 3.0, 8.0))
    assert find_window(*args, dock_mask=t >= 7.0) is None  # 7.0 + 1.5 of docking and tracking > 8
    with pytest.raises(SpaceCaptureError, match="dock_mask"):
        find_window(*args, dock_mask=np.ones(3, dtype=bool))


_Track = tuple[np.ndarray, np.ndarray, np.ndarray, float, WindowSpec]


def _dock_predicate_case(seed: int) -> tuple[_Track, dict[str, Any], np.ndarray]:
    """A random track with windows of seconds, its transfers and start mask, and a dock mask."""
    rng = np.random.default_rng(seed)
    spec = WindowSpec(transfer_time=1.0, dock_time=0.5, track_time=1.0)
    t = np.round(np.arange(0, 20.01, 0.1), 10)
    facing = np.where(rng.random(len(t)) < 0.985, 0.1, 2.0)
    kw = {
        "t_from": float(rng.uniform(0, 5)),
        "transfer_time": rng.uniform(1.0, 3.0, len(t)),
        "start_mask": rng.random(len(t)) < 0.8,
    }
    return (t, np.full_like(t, 2.0), facing, 2.5, spec), kw, rng.random(len(t)) < rng.uniform(0.0, 0.3)


@pytest.mark.parametrize("seed", range(12))
def test_a_dock_predicate_gives_the_window_of_its_answers_asking_each_index_once_in_order(seed):
    track, kw, mask = _dock_predicate_case(seed)
    asked: list[int] = []

    def dockable(i):
        asked.append(i)
        return bool(mask[i])

    expected = find_window(*track, dock_mask=mask, **kw)
    assert find_window(*track, dock_mask=dockable, **kw) == expected
    assert len(asked) == len(set(asked))  # each index at most once
    assert not any(mask[i] for i in asked[:-1])  # it stops at the first admitted index
    if expected is not None:
        assert track[0][asked[-1]] == expected.dock


def test_the_dock_predicate_cases_find_windows_and_none():
    found = [find_window(*tr, dock_mask=m, **kw) is not None for tr, kw, m in map(_dock_predicate_case, range(12))]
    assert any(found) and not all(found)


def test_a_start_mask_moves_the_approach_to_the_first_admitted_start():
    spec = WindowSpec(transfer_time=1.0, dock_time=0.5, track_time=1.0)
    t = np.round(np.arange(0, 10.01, 0.1), 10)
    facing = np.where((t >= 3.0) & (t <= 8.0), 0.1, 2.0)
    args = (t, np.full_like(t, 2.0), facing, 2.5, spec)
    w = find_window(*args, start_mask=t >= 4.5)
    assert w is not None and (w.start, w.dock) == pytest.approx((4.5, 5.5))
    both = find_window(*args, start_mask=t >= 4.5, dock_mask=t >= 6.0)
    assert both is not None and (both.start, both.dock) == pytest.approx((5.0, 6.0))
    assert find_window(*args, start_mask=t >= 6.0) is None  # 6.0 + 1 + 1.5 > 8
    with pytest.raises(SpaceCaptureError, match="start_mask"):
        find_window(*args, start_mask=np.ones(3, dtype=bool))


def test_transfer_steps_round_a_transfer_up_to_whole_grid_steps():
    from space_capture.envs.window import transfer_steps

    t = np.round(np.arange(0, 1.01, 0.1), 10)
    steps = transfer_steps(t, np.array([0.0, 0.1, 0.15, 0.3, 1.0, 0.2, 0.25, 0.05, 0.4, 0.5, 0.6]))
    assert steps.tolist() == [0, 1, 2, 3, 10, 2, 3, 1, 4, 5, 6]


def _brute_force_start(t, dist, facing, reach, spec):
    """Earliest feasible start by explicit loops over every candidate."""
    dt = t[1] - t[0]
    n1 = math.ceil(spec.transfer_time / dt - 1e-9)
    n2 = math.ceil((spec.dock_time + spec.track_time) / dt - 1e-9)
    for i in range(len(t) - n1 - n2):
        if all(facing[j] <= spec.transfer_facing for j in range(i, i + n1 + 1)) and all(
            facing[j] <= spec.max_facing and dist[j] <= spec.reach_fraction * reach
            for j in range(i + n1, i + n1 + n2 + 1)
        ):
            return t[i]
    return None


def _mujoco_track(scenario):
    """The env model's own target motion (MuJoCo RK4 at 1 ms), sampled every control step."""
    m = load_model(scene=False)
    m.opt.timestep = 0.001
    idx, p = Indices.from_model(m), PhysicalParameters.from_model(m)
    m.body_inertia[idx.target_body] = scenario.target_inertia
    d = mujoco.MjData(m)
    mujoco.mj_setConst(m, d)
    d.qpos[idx.target_qpos : idx.target_qpos + 4] = euler321_to_quat(scenario.target_euler0)
    d.qvel[idx.target_dof : idx.target_dof + 3] = scenario.target_omega0
    times = np.round(np.arange(scenario.n_steps + 1) * scenario.control_dt, 10)
    r_c, normals = [], []
    for k in range(len(times)):
        if k:
            mujoco.mj_step(m, d, round(scenario.control_dt / m.opt.timestep))
        mujoco.mj_kinematics(m, d)
        normals.append(d.xmat[idx.target_body].reshape(3, 3)[:, 2].copy())
        r_c.append(d.site_xpos[idx.capture_site].copy())
    dist, facing = geometry(np.array(r_c), np.array(normals))
    return times, dist, facing, p.reach


def test_oracle_agrees_with_a_brute_force_check_on_mujoco_motion():
    labels = set()
    for s in envelope_suite(12, 7, duration=12.0):
        t, dist, facing, reach = _mujoco_track(s)
        clear = _brute_force_start(t, dist, facing, reach, CLEAR_SPEC)
        nominal = _brute_force_start(t, dist, facing, reach, WindowSpec())
        expect = "clear" if clear is not None else "marginal" if nominal is not None else "none"
        got = oracle(s)
        labels.add(got.label)
        assert got.label == expect, s.name
        if got.window is not None:
            assert got.window.start == pytest.approx(clear if clear is not None else nominal, abs=0.11)
    assert labels == {"clear", "none"} or len(labels) >= 2  # the sample holds both kinds


def test_window_track_is_independent_of_mujoco_but_agrees_with_it():
    s = envelope_suite(1, 3, duration=10.0)[0]
    _t, dist, facing = window_track(s)
    _t2, dist2, facing2, _ = _mujoco_track(s)
    np.testing.assert_allclose(dist, dist2, atol=1e-6)
    np.testing.assert_allclose(facing, facing2, atol=1e-5)


def test_envelope_suite_is_deterministic_and_spans_the_envelope():
    a, b = envelope_suite(30, 5), envelope_suite(30, 5)
    assert [s.to_toml() for s in a] == [s.to_toml() for s in b]
    assert envelope_suite(1, 6)[0] != a[0]
    rates = [np.linalg.norm(s.target_omega0) for s in a]
    assert min(rates) >= 0.05 and max(rates) <= 0.4 and all(s.duration == 30.0 for s in a)
    assert all(s.target_inertia is not None and len(set(s.target_inertia)) == 3 and s.disturbance.active for s in a)


def test_bad_arguments_are_rejected_with_their_name():
    with pytest.raises(ScenarioError, match="min_rate"):
        envelope_suite(2, 0, min_rate=0.5, max_rate=0.4)
    with pytest.raises(ScenarioError, match="n="):
        envelope_suite(0, 0)
    with pytest.raises(SpaceCaptureError, match="max_facing"):
        WindowSpec(max_facing=-1.0)


@pytest.mark.parametrize(
    "bad",
    [
        dict(max_facing=None),
        dict(dock_time=0.0),
        dict(track_time=True),
        dict(reach_fraction=1.5),
        dict(transfer_facing="1"),
    ],
)
def test_window_spec_rejects_each_bad_field_by_name(bad):
    (key,) = bad
    with pytest.raises(SpaceCaptureError, match=key):
        WindowSpec(**bad)


def test_find_window_checks_its_grid_and_arrays():
    t = np.arange(10) * 0.1
    with pytest.raises(SpaceCaptureError, match="shape of times"):
        find_window(t, np.zeros(5), np.zeros(10), 2.5, WindowSpec())
    with pytest.raises(SpaceCaptureError, match="uniform grid"):
        find_window(np.zeros(10), np.zeros(10), np.zeros(10), 2.5, WindowSpec())
    with pytest.raises(SpaceCaptureError, match="transfer_time"):
        find_window(t, np.zeros(10), np.zeros(10), 2.5, WindowSpec(), transfer_time=0.5)
    with pytest.raises(SpaceCaptureError, match="spec"):
        find_window(t, np.zeros(10), np.zeros(10), 2.5, None)  # type: ignore[arg-type]  # the wrong type is the test


def test_suites_reject_a_negative_or_non_integer_seed():
    from space_capture.envs.generator import random_suite

    with pytest.raises(ScenarioError, match="seed=-1"):
        envelope_suite(2, -1)
    with pytest.raises(ScenarioError, match="seed='a'"):
        envelope_suite(2, "a")  # type: ignore[arg-type]  # the wrong type is the test
    with pytest.raises(ScenarioError, match="seed=-1"):
        random_suite(2, -1)
