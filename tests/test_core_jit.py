"""The compiled interval checks (envs/core_jit.py) against their numpy reference
(core.interval_checks): the same flags and clearances, on every install (without numba the
kernel runs as plain Python)."""

from __future__ import annotations

import numpy as np
import pytest

from space_capture.envs import core, core_jit

NQ, NV, FS, N = 7, 6, 4, 6
QPOS_QVEL = slice(1, 1 + NQ + NV)


def _case(rng, fs=FS, k=N):
    """Recorded states and sensors of k rows that are all fine: the clock advancing by h,
    the coordinates inside the limits and the bounds, the clearances positive."""
    h = 0.01
    advance = np.tile(h * np.arange(1, fs + 1), (N, 1))
    tol = np.full((N, 1), 1e-6 * h + 1e-12)
    t0 = rng.uniform(0.0, 5.0, k)
    states = np.zeros((k, fs, 1 + NQ + NV + 3))  # 3 more columns, as a state's act and the like
    states[:, :, 0] = t0[:, None] + advance[:k]
    states[:, :, 1:] = rng.uniform(-0.5, 0.5, (k, fs, NQ + NV + 3))
    sensors = rng.uniform(0.01, 1.0, (k, fs, 6))
    limits = {
        "limit_adr": np.array([2, 3, 4], dtype=np.int32),
        "limit_lo": np.array([-1.0, -2.0, -0.7]),
        "limit_hi": np.array([1.0, 2.0, 0.7]),
    }
    return {
        "states": states,
        "sensors": sensors,
        "rows": np.arange(k, dtype=np.int64),
        "state0_time": t0,
        "advance_s": advance,
        "clock_tol": tol,
        "qpos_qvel": QPOS_QVEL,
        "runaway": np.full(NQ + NV, 10.0),
        **limits,
        "sensor_adr": np.array([0, 2, 5]),
    }


def _both(case: dict) -> tuple:
    ref = core.interval_checks(**case)
    args = list(case.values())
    kernel = getattr(core_jit._interval, "py_func", core_jit._interval)
    out = [core_jit.interval(*args)]
    if kernel is not core_jit._interval:  # compiled: its plain Python too
        saved = core_jit._interval
        try:
            core_jit._interval = kernel
            out.append(core_jit.interval(*args))
        finally:
            core_jit._interval = saved
    return ref, out


def _assert_same(ref, outs):
    for got in outs:
        for a, b in zip(ref, got, strict=True):
            assert a.shape == b.shape
            np.testing.assert_array_equal(a, b)


def _spoil(case: dict, rng) -> dict:
    """Each row its own defect (or none): NaN, inf, a runaway, a reset clock, a limit left,
    a NaN or negative clearance, at a random physics state."""
    st, se = case["states"], case["sensors"]
    for j in range(len(st)):
        s, c = rng.integers(FS), rng.integers(1, 1 + NQ + NV)
        kind = rng.integers(9)
        if kind == 0:
            st[j, s, c] = np.nan
        elif kind == 1:
            st[j, s, c] = -np.inf
        elif kind == 2:
            st[j, -1, c] = 11.0  # a runaway at the end
        elif kind == 3:
            st[j, s, c] = 11.0  # beyond the bound inside the interval: not a runaway
        elif kind == 4:
            st[j, s:, 0] = 0.0  # MuJoCo reset it
        elif kind == 5:
            st[j, s, 1 + case["limit_adr"][rng.integers(3)]] = 1.5 * rng.choice([-1, 1]) * 2.1
        elif kind == 6:
            se[j, s, case["sensor_adr"][rng.integers(3)]] = np.nan
        elif kind == 7:
            se[j, s, case["sensor_adr"][rng.integers(3)]] = -0.02
            st[j, s, 1 + case["limit_adr"][0]] = case["limit_hi"][0]  # on the range's edge: left
    return case


def test_fine_rows_give_the_references_clearances_and_no_flags():
    rng = np.random.default_rng(0)
    case = _case(rng)
    ref, outs = _both(case)
    assert not ref[1].any() and not ref[2].any()
    _assert_same(ref, outs)


@pytest.mark.parametrize("seed", range(25))
def test_every_defect_gives_the_references_flags_and_clearances(seed):
    rng = np.random.default_rng(seed)
    case = _spoil(_case(rng), rng)
    ref, outs = _both(case)
    _assert_same(ref, outs)


def test_the_defects_are_caught():
    """Not only the same answers: a NaN, an inf, a runaway and a reset clock diverge; a left
    range violates; a NaN clearance propagates."""
    rng = np.random.default_rng(1)
    case = _case(rng)
    st, se = case["states"], case["sensors"]
    st[0, 1, 3] = np.nan
    st[1, 2, 9] = np.inf
    st[2, -1, 5] = 10.5
    st[3, 2:, 0] = 0.0
    st[4, 0, 1 + 2] = -1.0  # on the low edge of the first limit
    se[5, 2, 2] = np.nan
    ref, outs = _both(case)
    _assert_same(ref, outs)
    clearance, violated, diverged = ref
    assert diverged.tolist() == [True, True, True, True, False, False]
    assert violated.tolist() == [False, False, False, False, True, False]
    assert np.isnan(clearance[5]) and np.isfinite(clearance[:5]).all()


def test_a_subset_of_rows_reads_its_own_clock_constants():
    rng = np.random.default_rng(2)
    case = _case(rng, k=3)
    case["rows"] = np.array([4, 1, 5], dtype=np.int64)
    case["advance_s"][4] *= 2.0  # row 4's timestep is twice the others': its states reset-flag
    ref, outs = _both(case)
    _assert_same(ref, outs)
    assert ref[2].tolist() == [True, False, False]


def test_one_physics_step_has_no_inner_state_and_infinite_clearance():
    rng = np.random.default_rng(3)
    case = _case(rng, fs=1)
    case["advance_s"] = case["advance_s"][:, :1]
    ref, outs = _both(case)
    _assert_same(ref, outs)
    assert np.isinf(ref[0]).all()


@pytest.mark.parametrize("enabled", [True, False])
def test_an_env_step_checks_through_the_kernel_where_it_is_enabled(monkeypatch, enabled):
    import gymnasium as gym

    calls = []

    def spy(name, fn):
        def wrapped(*args):
            calls.append(name)
            return fn(*args)

        return wrapped

    monkeypatch.setattr(core_jit, "ENABLED", enabled)
    monkeypatch.setattr(core_jit, "interval", spy("kernel", core_jit.interval))
    monkeypatch.setattr(core, "interval_checks", spy("numpy", core.interval_checks))
    env = gym.make("SpaceCapture-v0", scenario="training")
    env.reset(seed=0)
    env.step(np.zeros(5))
    env.close()
    assert calls == ["kernel" if enabled else "numpy"]


def _terms_case(rng, k: int) -> tuple:
    from space_capture.envs.core import Semantics
    from space_capture.envs.observation import OBS_DIM

    sem = Semantics(frame_skip=10, divergence_speed=100.0, collision_margin=0.01, tracking_weight=1.0,
                    effort_weight=1e-6, violation_penalty=1e3, terminate_on_violation=True,
                    terminate_on_capture=False)  # fmt: skip
    lo, hi = np.full((k, 5), -50.0), np.full((k, 5), 50.0)
    tau = rng.uniform(-80.0, 80.0, (k, 5))  # some clipped
    tau[0] = rng.uniform(-40.0, 40.0, 5)  # within the range: not saturated
    clearance = rng.choice([0.005, 0.01, 0.5, -0.1], k)
    diverged = rng.random(k) < 0.3
    obs = rng.normal(size=(k, OBS_DIM))
    return sem, obs, tau, lo, hi, rng.uniform(0.01, 0.2, k), clearance, diverged


@pytest.mark.parametrize("k", [1, 2, 9])
def test_step_terms_kernel_agrees_with_the_numpy_reference(k):
    rng = np.random.default_rng(k)
    for _ in range(20):
        args = _terms_case(rng, k)
        ref = core.step_terms(*args)
        for got in (core_jit.step_terms(*args),):
            for name, a, b in zip(("effort", "error", "speed", "collided", "saturated"), ref, got, strict=True):
                assert a.shape == b.shape == (k,), name
                if a.dtype == bool:
                    np.testing.assert_array_equal(a, b, err_msg=name)
                else:
                    np.testing.assert_allclose(a, b, rtol=1e-13, atol=0.0, err_msg=name)
        effort, _, _, collided, saturated = ref
        diverged, clearance = args[7], args[6]
        assert (effort[diverged] == 0.0).all() and (effort[~diverged] > 0.0).all()
        assert np.array_equal(collided, (clearance < 0.01) & ~diverged)
        assert not saturated[0]
