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
from space_capture.envs.model import load_model
from space_capture.errors import EnvError


def test_clearance_sensors_equal_mj_geom_distance(rng):
    m = load_model()
    d = mujoco.MjData(m)
    adr = core.clearance_sensors(m)
    pairs = [(m.geom(a).id, m.geom("target_collision").id) for a in ("link1_collision", "link2_collision")]
    for _ in range(200):
        d.qpos[:5] = rng.uniform(-3, 3, 5)
        quat = rng.normal(size=4)
        d.qpos[5:] = quat / np.linalg.norm(quat)
        mujoco.mj_forward(m, d)
        ref = [mujoco.mj_geomDistance(m, d, a, b, 10.0, None) for a, b in pairs]
        np.testing.assert_array_equal(d.sensordata[adr], ref)


def _reference_step(env, tau):
    """The per-physics-step loop the env used before the lockstep core."""
    m, d, idx = env.model, env.data, env.idx
    d.ctrl[idx.actuator] = tau
    dist = env.scenario.disturbance if env.scenario.disturbance.active else None
    clearance, violated = np.inf, False
    adr, lo, hi = core.limit_checks(m)
    pairs = [(int(a), int(b)) for a in idx.arm_geoms for b in idx.target_geoms]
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
