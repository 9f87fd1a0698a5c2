"""Episode semantics written once (envs/core.py): the rollout-based interval equals a plain
loop of ``mj_step`` with ``mj_geomDistance``, the reference it replaced."""

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from conftest import unwrapped

from space_capture.controllers import make_controller
from space_capture.envs import core
from space_capture.envs.generator import random_suite
from space_capture.envs.model import PAPER_JOINTS, Indices, load_model
from space_capture.errors import EnvError

#: the geom pairs whose clearance the env checks: the arm from the target, link 2 from the servicer
CLEARANCE_PAIRS = (
    ("link1_collision", "target_collision"),
    ("link2_collision", "target_collision"),
    ("link2_collision", "servicer_collision"),
    ("end_effector_tool", "servicer_collision"),
)


def _pairs(m) -> list:
    return [(m.geom(a).id, m.geom(b).id) for a, b in CLEARANCE_PAIRS]


def test_clearance_sensors_equal_mj_geom_distance(rng):
    m = load_model()
    d = mujoco.MjData(m)
    adr = core.clearance_sensors(m)
    pairs = _pairs(m)
    for _ in range(200):
        d.qpos[:5] = rng.uniform(-3, 3, 5)
        quat = rng.normal(size=4)
        d.qpos[5:] = quat / np.linalg.norm(quat)
        mujoco.mj_forward(m, d)
        ref = [mujoco.mj_geomDistance(m, d, a, b, 10.0, None) for a, b in pairs]
        np.testing.assert_array_equal(d.sensordata[adr], ref)


def test_start_checks_read_the_joint_ranges_and_geoms_from_the_model_by_name():
    m = load_model()
    checks = core.start_checks(m, Indices.from_model(m))
    assert checks.names == ("arm_joint1", "arm_joint2", "servicer_pitch")
    for k, name in enumerate(checks.names):
        assert (checks.lo[k], checks.hi[k]) == tuple(m.jnt_range[m.joint(name).id])
        assert PAPER_JOINTS[checks.paper[k]] == name
    assert [m.geom(g).name for g in checks.servicer_geoms] == ["servicer_collision"]
    assert [m.geom(g).name for g in checks.target_geoms] == ["target_collision"]
    m.jnt_range[m.joint("servicer_pitch").id] = (0.0, 0.0)  # an MJCF joint without a range
    assert core.start_checks(m, Indices.from_model(m)).names == ("arm_joint1", "arm_joint2")


@pytest.mark.parametrize(
    ("q", "bad"),
    [
        ((0.0, 0.0, 0.0, 0.0, 0.0), None),
        ((9.0, 0.0, -9.0, 0.0, 0.0), None),  # roll and yaw wrap
        ((0.0, 0.0, 0.0, np.pi / 2, 0.0), "arm_joint1"),  # on a bound is outside
        ((0.0, 0.0, 0.0, np.pi / 2 - 5e-4, 0.0), "arm_joint1"),  # so is within START_MARGIN of it
        ((0.0, 0.0, 0.0, np.pi / 2 - 2e-3, 0.0), None),
        ((0.0, 0.0, 0.0, 0.0, -3.2), "arm_joint2"),
        ((0.0, -np.pi / 2 - 1e-9, 0.0, 0.0, 0.0), "servicer_pitch"),
        ((0.0, np.nan, 0.0, 0.0, 0.0), "servicer_pitch"),
    ],
)
def test_outside_range_names_the_first_joint_not_strictly_inside(q, bad):
    m = load_model()
    checks = core.start_checks(m, Indices.from_model(m))
    k = core.outside_range(checks, np.array(q))
    assert (None if k is None else checks.names[k]) == bad


def test_target_gap_is_the_box_to_box_distance_negative_when_overlapping():
    m = load_model()
    d = mujoco.MjData(m)
    idx = Indices.from_model(m)
    checks = core.start_checks(m, idx)
    for x, expected in ((2.5, 1.5), (1.2, 0.2), (0.9, None)):
        m.body_pos[idx.target_body] = (x, 0.0, 0.0)
        d.qpos[idx.target_qpos : idx.target_qpos + 4] = (1.0, 0.0, 0.0, 0.0)
        mujoco.mj_forward(m, d)
        gap = core.target_gap(m, d, checks)
        if expected is None:
            assert gap < 0
        else:
            assert gap == pytest.approx(expected, abs=1e-9)


def _reference_step(env, tau):
    """The per-physics-step loop the env used before the lockstep core."""
    m, d, idx = env.model, env.data, env.idx
    d.ctrl[idx.actuator] = tau
    dist = env.scenario.disturbance if env.scenario.disturbance.active else None
    clearance, violated = np.inf, False
    adr, lo, hi = core.limit_checks(m)
    pairs = _pairs(m)
    for _ in range(env.frame_skip):
        if dist is not None:
            d.qfrc_applied[idx.dof] = dist(d.time)
        mujoco.mj_step(m, d)
        mujoco.mj_kinematics(m, d)
        clearance = min([clearance] + [mujoco.mj_geomDistance(m, d, a, b, 10.0, None) for a, b in pairs])
        violated |= bool(np.any((d.qpos[adr] <= lo) | (d.qpos[adr] >= hi)))
    mujoco.mj_forward(m, d)
    clearance = min([clearance] + [mujoco.mj_geomDistance(m, d, a, b, 10.0, None) for a, b in pairs])
    return d.qpos.copy(), d.qvel.copy(), clearance, violated


@pytest.mark.parametrize("scenario", ["training", "testing", "random"])
def test_lockstep_interval_equals_a_loop_of_mj_step(scenario):
    """Bit for bit over a whole episode, the disturbance of the testing scenario included."""
    s = random_suite(1, 7)[0] if scenario == "random" else scenario
    env = unwrapped(gym.make("SpaceCapture-v0", scenario=s))
    ref = unwrapped(gym.make("SpaceCapture-v0", scenario=s))
    ctrl = make_controller("clik")
    obs, _ = env.reset()
    ref.reset()
    ctrl.reset(env.scenario)
    for _ in range(env.scenario.n_steps):
        tau = ctrl(obs)
        obs, _, term, _, info = env.step(tau)
        qpos, qvel, clearance, violated = _reference_step(ref, tau)
        np.testing.assert_array_equal(env.data.qpos, qpos)
        np.testing.assert_array_equal(env.data.qvel, qvel)
        assert info["min_clearance"] == clearance and info["joint_limit_violated"] == violated
        if term:
            break


def test_interval_controls_hold_the_torques_and_sample_the_disturbance_at_each_physics_clock():
    env = unwrapped(gym.make("SpaceCapture-v0", scenario="testing"))
    env.reset()
    for _ in range(3):
        env.step(np.zeros(5))
    tau, dist = np.arange(1.0, 6.0), env.scenario.disturbance
    ctrl = env._lockstep.controls([0], tau[None], [dist])[0]
    nu, idx = env.model.nu, env.idx
    t, h = env.data.time, env.model.opt.timestep
    for k in range(env.frame_skip):
        np.testing.assert_array_equal(ctrl[k, idx.actuator], tau)
        np.testing.assert_array_equal(ctrl[k, nu + idx.dof], dist(t))
        t += h
    assert not np.any(np.delete(ctrl, np.concatenate([idx.actuator, nu + idx.dof]), axis=1))
    assert not np.any(env._lockstep.controls([0], tau[None], [None])[0, :, nu:])  # no disturbance


def test_a_diverging_row_goes_back_to_its_last_finite_state():
    env = unwrapped(gym.make("SpaceCapture-v0", divergence_speed=1.0))
    env.reset()
    q0 = env.data.qpos.copy()
    _, _, term, _, info = env.step(np.array([0, 0, 0, 0, 1000.0]))
    assert term and info["diverged"] and not info["joint_limit_violated"] and info["effort"] == 0.0
    np.testing.assert_array_equal(env.data.qpos, q0)


def test_lockstep_refuses_mismatched_rows():
    m = load_model()
    with pytest.raises(EnvError, match="models"):
        core.Lockstep([m, m], [mujoco.MjData(m)], None, core.Semantics(frame_skip=10))  # type: ignore[arg-type]  # the wrong type is the test


def _reference_observation(m, d, idx):
    """The observation as the env computed it row by row before the batched core."""
    from space_capture.envs.observation import OBS_DIM, SLICES
    from space_capture.rotations import cross3

    obs = np.empty(OBS_DIM)
    obs[SLICES["q"]], obs[SLICES["qdot"]] = d.qpos[idx.qpos], d.qvel[idx.dof]
    obs[SLICES["target_quat"]] = d.qpos[idx.target_qpos : idx.target_qpos + 4]
    w = d.qvel[idx.target_dof : idx.target_dof + 3]
    wdot = d.qacc[idx.target_dof : idx.target_dof + 3]
    obs[SLICES["target_omega"]], obs[SLICES["target_position"]] = w, d.xpos[idx.target_body]
    R, p = d.xmat[idx.target_body].reshape(3, 3), m.site_pos[idx.capture_site]
    wxp = cross3(w, p)
    obs[SLICES["capture_pos"]] = d.site_xpos[idx.capture_site]
    obs[SLICES["capture_vel"]], obs[SLICES["capture_acc"]] = R @ wxp, R @ (cross3(wdot, p) + cross3(w, wxp))
    jac = np.zeros((3, m.nv))
    mujoco.mj_jacSite(m, d, jac, None, idx.ee_site)
    obs[SLICES["ee_pos"]], obs[SLICES["ee_vel"]] = d.site_xpos[idx.ee_site], jac @ d.qvel
    return obs


@pytest.mark.parametrize("kernel", [False, True])
def test_batched_observations_equal_the_row_by_row_reference_bit_for_bit(rng, monkeypatch, kernel):
    """On the numpy path bit for bit; through the kernel (envs/core_jit.py; plain Python
    without numba) to 1e-12 of the numpy reference, and each row bit for bit its single
    observation."""
    from space_capture.envs import core_jit
    from space_capture.envs.model import Indices

    monkeypatch.setattr(core_jit, "ENABLED", kernel)

    m = load_model()
    idx = Indices.from_model(m)
    datas = []
    for _ in range(7):
        d = mujoco.MjData(m)
        d.qpos[:5], d.qvel[:] = rng.uniform(-1.5, 1.5, 5), rng.normal(size=m.nv)
        quat = rng.normal(size=4)
        d.qpos[5:] = quat / np.linalg.norm(quat)
        mujoco.mj_forward(m, d)
        datas.append(d)
    obs = core.observe_rows([m] * 7, datas, idx, np.zeros((7, 3, m.nv)))
    for j, d in enumerate(datas):
        if kernel:
            np.testing.assert_allclose(obs[j], _reference_observation(m, d, idx), rtol=1e-12, atol=1e-14)
        else:
            np.testing.assert_array_equal(obs[j], _reference_observation(m, d, idx))
        np.testing.assert_array_equal(obs[j], core.observe(m, d, idx, np.zeros((3, m.nv))))


def test_outcome_of_k_rows_equals_k_single_outcomes():
    """Each row's reward, flags and info are those it gets alone, failures included."""
    import copy

    from space_capture.envs.scenario import load_scenario

    sem = core.Semantics(frame_skip=10, terminate_on_violation=True)
    rng = np.random.default_rng(2)
    k = 6
    eps = [core.Episode(load_scenario("training"), step=3, J=float(j)) for j in range(k)]
    alone = copy.deepcopy(eps)
    obs, tau = rng.normal(size=(k, 35)), rng.normal(scale=900, size=(k, 5))
    lo, hi = np.full((k, 5), -1000.0), np.full((k, 5), 1000.0)
    tau[1, 2] = 5000.0  # saturated
    clearance = np.array([0.3, 0.2, -0.01, 0.1, 0.5, 0.4])  # row 2 collides
    violated = np.array([False, False, False, True, False, False])
    diverged = np.array([False, False, False, False, True, False])
    times, dt, horizons = np.full(k, 0.4), np.full(k, 0.1), np.full(k, 50)
    reward, term, trunc, info = core.outcome_rows(
        sem, eps, obs, times, tau, lo, hi, dt, clearance, violated, diverged, horizons, truncate=True
    )
    assert list(term) == [False, False, True, True, True, False] and info["saturated"][1]
    for j in range(k):
        m = type("D", (), {"time": 0.4})()
        r, t, tr, inf = core.outcome(
            sem, alone[j], m, obs[j], tau[j], lo[j], hi[j], 0.1, clearance[j], violated[j], diverged[j], 50, True
        )
        assert (r, t, tr) == (reward[j], term[j], trunc[j]) and inf == core.row_info(info, j)
        assert alone[j].J == eps[j].J and alone[j].step == eps[j].step == 4


def test_an_interval_writes_back_its_end_state_with_the_controls_held_and_observes_as_observe_rows():
    """One ``mj_setState`` per row (``_END``): the end state, the torques and the last
    physics step's disturbance; a diverged row gets its last finite state and no controls."""
    from space_capture.envs.vector_env import SpaceCaptureVectorEnv

    venv = SpaceCaptureVectorEnv(3, nthread=0, scenario="testing", divergence_speed=2.0)
    venv.reset(seed=0)
    lock, idx, nv = venv.lockstep, venv.envs[0].idx, venv.envs[0].model.nv
    good = [venv.envs[2].data.qpos.copy(), venv.envs[2].data.time]
    tau = np.array([[1.0, 2, 3, 4, 5], [-5.0, 4, -3, 2, -1], [0, 0, 0, 0, 1000.0]])  # row 2 runs away
    dist = venv.envs[0].scenario.disturbance
    last_clock = venv.envs[0].data.time + (venv.envs[0].frame_skip - 1) * venv.envs[0].model.opt.timestep
    _, _, diverged = lock.advance([0, 1, 2], tau, [dist, None, dist])
    assert list(diverged) == [False, False, True]
    for j, env in enumerate(venv.envs):
        d = env.data
        np.testing.assert_array_equal(d.ctrl[idx.actuator], tau[j] if j < 2 else 0.0)
        expected = dist(last_clock) if j == 0 else 0.0
        np.testing.assert_allclose(d.qfrc_applied[idx.dof], expected, rtol=0, atol=1e-9)
        assert not d.qfrc_applied[np.setdiff1d(np.arange(d.qfrc_applied.size), idx.dof)].any()
    np.testing.assert_array_equal(venv.envs[2].data.qpos, good[0])
    assert venv.envs[2].data.time == good[1]
    np.testing.assert_array_equal(lock.clock(3), [e.data.time for e in venv.envs])
    models, datas = [e.model for e in venv.envs], [e.data for e in venv.envs]
    np.testing.assert_array_equal(
        lock.observe([0, 1, 2], np.zeros((3, 3, nv))), core.observe_rows(models, datas, idx, np.zeros((3, 3, nv)))
    )
