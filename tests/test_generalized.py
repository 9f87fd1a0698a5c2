"""The Generalized Jacobian, the reduced inverse dynamics and CLIK on the free-floating base."""

import mujoco
import numpy as np
import pytest

from space_capture.controllers import CLIK, FISCLIK, SingularJacobianError, make_controller
from space_capture.controllers.generalized import (
    DynamicSingularityError,
    FloatingOwnModel,
    make_own_model,
)
from space_capture.controllers.kinematics import OwnModel
from space_capture.envs import SpaceCaptureEnv, load_model
from space_capture.envs.floating import BaseIndices, zero_momentum_base_velocity
from space_capture.envs.model import Indices, PhysicalParameters
from space_capture.envs.observation import Observation
from space_capture.envs.paper_dynamics import FreeFloatingDynamics
from space_capture.errors import ControllerError
from space_capture.rollout import rollout


@pytest.fixture(scope="module")
def plant():
    """A bare free-floating plant (no controller) and its index maps."""
    m = load_model(scene=False, base="free-floating")
    return m, mujoco.MjData(m), Indices.from_model(m), BaseIndices.from_model(m)


def _state(plant, rng):
    """A random state with zero linear momentum; returns q_a, qdot_a, the base position."""
    m, d, idx, b = plant
    q = np.array(
        [rng.uniform(-2, 2), rng.uniform(-1.2, 1.2), rng.uniform(-2, 2), rng.uniform(-1.3, 1.3), rng.uniform(-2.5, 2.5)]
    )
    qd = rng.normal(scale=0.4, size=5)
    rb = rng.uniform(-0.5, 0.5, 3)
    mujoco.mj_resetData(m, d)
    d.qpos[idx.qpos], d.qpos[b.qpos], d.qvel[idx.dof] = q, rb, qd
    mujoco.mj_forward(m, d)
    d.qvel[b.dof] = zero_momentum_base_velocity(m, d, b)
    mujoco.mj_forward(m, d)
    return q, qd, rb


def _own(q, qd, rb, **kw) -> FloatingOwnModel:
    own = FloatingOwnModel(**kw)
    z = np.zeros(3)
    fields = dict(
        q=q,
        qdot=qd,
        target_quat=np.array([1.0, 0, 0, 0]),
        target_omega=z,
        target_position=z,
        capture_pos=z,
        capture_vel=z,
        capture_acc=z,
        ee_pos=z,
        ee_vel=z,
        base_pos=rb,
        base_vel=z,
    )
    own.observe(Observation(**fields))
    own.set_state(q, qd)
    return own


def _ee_after(plant, h, sign):
    """End-effector position after a torque-free RK4 step h from the state, rates times sign."""
    m, d, idx, _ = plant
    d2 = mujoco.MjData(m)
    d2.qpos[:], d2.qvel[:] = d.qpos, sign * d.qvel
    m.opt.timestep = h
    mujoco.mj_step(m, d2)
    mujoco.mj_kinematics(m, d2)
    return d2.site_xpos[idx.ee_site].copy(), d2.qpos.copy()


def test_generalized_jacobian_predicts_the_simulated_end_effector_motion(plant, rng):
    """Central difference of the torque-free motion (time-reversible: -qdot runs it back)."""
    h = 1e-3
    for _ in range(10):
        q, qd, rb = _state(plant, rng)
        xf, _ = _ee_after(plant, h, +1)
        xb, _ = _ee_after(plant, h, -1)
        fd = (xf - xb) / (2 * h)
        own = _own(q, qd, rb)
        np.testing.assert_allclose(own.ee_jacobian() @ qd, fd, atol=1e-6 * max(1.0, np.abs(fd).max()))
        fixed = OwnModel()
        fixed.set_state(q, qd)
        assert np.linalg.norm(fixed.ee_jacobian() @ qd - fd) > 1e-3  # the fixed-base J misses


def test_generalized_jacobian_equals_the_independent_8dof_derivation(plant, rng):
    m = plant[0]
    ffd = FreeFloatingDynamics(PhysicalParameters.from_model(m))
    for _ in range(20):
        q, qd, rb = _state(plant, rng)
        np.testing.assert_allclose(
            _own(q, qd, rb).ee_jacobian(), ffd.generalized_jacobian(np.concatenate([q, rb])), atol=1e-10
        )


def test_generalized_jacobian_rate_equals_its_finite_difference_along_the_motion(plant, rng):
    h = 1e-6
    q, qd, rb = _state(plant, rng)
    own = _own(q, qd, rb)
    jd = own.ee_jacobian_dot()
    own.set_positions(q + h * qd)
    jp = own.ee_jacobian()
    own.set_positions(q - h * qd)
    jm = own.ee_jacobian()
    np.testing.assert_allclose(jd, (jp - jm) / (2 * h), atol=1e-6)


def test_positions_keep_the_centre_of_mass_where_it_was_observed(plant, rng):
    q, qd, rb = _state(plant, rng)
    own = _own(q, qd, rb)
    com = own.com.copy()
    np.testing.assert_allclose(own.data.qpos[own.bidx.qpos], rb, atol=1e-12)
    own.set_positions(q + 0.3)
    np.testing.assert_allclose(own.data.subtree_com[own.bidx.body], com, atol=1e-12)
    assert np.linalg.norm(own.data.qpos[own.bidx.qpos] - rb) > 1e-3  # the base moved instead


def test_inverse_dynamics_with_the_base_unactuated_gives_the_desired_accelerations(plant, rng):
    m, d, idx, b = plant
    for _ in range(10):
        q, qd, rb = _state(plant, rng)
        qdd = rng.normal(size=5)
        own = _own(q, qd, rb)
        tau = own.inverse_dynamics(qdd)
        d.qfrc_applied[:] = 0.0
        d.qfrc_applied[idx.dof] = tau  # the base gets no force
        mujoco.mj_forward(m, d)
        np.testing.assert_allclose(d.qacc[idx.dof], qdd, atol=1e-8)
        np.testing.assert_allclose(d.qacc[b.dof], own.base_acceleration, atol=1e-8)
        d.qfrc_applied[:] = 0.0


def test_inverse_dynamics_is_the_reduced_inertia_form(plant, rng):
    """tau = H* qdd + c*, H* = H_aa - H_ab H_bb^-1 H_ba, c* = c_a - H_ab H_bb^-1 c_b."""
    ffd = FreeFloatingDynamics(PhysicalParameters.from_model(plant[0]))
    q, qd, rb = _state(plant, rng)
    qdd = rng.normal(size=5)
    own = _own(q, qd, rb)
    q8 = np.concatenate([q, rb])
    qd8 = np.concatenate([qd, own.data.qvel[own.bidx.dof]])
    H, c = ffd.mass_matrix(q8), ffd.bias(q8, qd8)
    K = H[:5, 5:] @ np.linalg.inv(H[5:, 5:])
    H_star, c_star = H[:5, :5] - K @ H[5:, :5], c[:5] - K @ c[5:]
    np.testing.assert_allclose(own.inverse_dynamics(qdd), H_star @ qdd + c_star, rtol=1e-8, atol=1e-8)
    assert np.all(np.linalg.eigvalsh(H_star) > 0)


def test_a_dynamic_singularity_is_reported_as_its_own_singular_jacobian_error():
    env = SpaceCaptureEnv("training", base="free-floating")
    obs, _ = env.reset()
    ctrl = CLIK(base="free-floating", singular_threshold=10.0)
    ctrl.reset(env.scenario)
    with pytest.raises(DynamicSingularityError, match="generalized Jacobian J\\* \\(dynamic singularity\\)"):
        ctrl(obs)
    assert issubclass(DynamicSingularityError, SingularJacobianError)
    ablation = CLIK(base="free-floating", jacobian="fixed", singular_threshold=10.0)
    with pytest.raises(SingularJacobianError, match="fixed-base end-effector Jacobian"):
        ablation(obs)


def test_a_free_floating_controller_refuses_the_fixed_base_observation():
    obs, _ = SpaceCaptureEnv("training").reset()
    with pytest.raises(ControllerError, match="free-floating observation"):
        CLIK(base="free-floating")(obs)


def test_a_fixed_base_controller_refuses_the_free_floating_observation_one_row_or_many():
    obs, _ = SpaceCaptureEnv("training", base="free-floating").reset()
    for ctrl in (CLIK(), make_controller("fis-clik")):
        for batch in (obs, np.stack([obs, obs])):
            with pytest.raises(ControllerError, match="fixed-base controller got the free-floating observation") as err:
                ctrl(batch)
            assert "base='free-floating'" in str(err.value) and "\n" not in str(err.value)


def test_unknown_base_or_jacobian_is_refused_by_name():
    with pytest.raises(ControllerError, match="jacobian='exact'"):
        make_own_model("free-floating", "exact")
    with pytest.raises(ValueError, match="controller base='wobbly'"):
        make_controller("clik", base="wobbly")


@pytest.fixture(scope="module")
def paper_runs():
    out = {}
    for scenario in ("training", "testing"):
        env = SpaceCaptureEnv(scenario, base="free-floating")
        for name in ("clik", "fis-clik"):
            for jac in ("generalized", "fixed"):
                ctrl = make_controller(name, base="free-floating", jacobian=jac)
                out[scenario, name, jac] = rollout(env, ctrl)
    return out


@pytest.mark.parametrize("scenario", ["training", "testing"])
@pytest.mark.parametrize("name", ["clik", "fis-clik"])
def test_clik_and_fis_clik_capture_the_paper_scenarios_on_the_free_floating_base(paper_runs, scenario, name):
    r = paper_runs[scenario, name, "generalized"]
    assert r.success and r.captured and not r.collided and not r.joint_limit_violated


@pytest.mark.parametrize("name", ["clik", "fis-clik"])
def test_the_fixed_base_jacobian_on_the_free_floating_plant_misses(paper_runs, name):
    for scenario in ("training", "testing"):
        good, bad = paper_runs[scenario, name, "generalized"], paper_runs[scenario, name, "fixed"]
        assert bad.final_error_m > 5 * good.final_error_m
    assert not paper_runs["testing", name, "fixed"].captured


def test_fis_clik_on_the_free_floating_base_keeps_its_fuzzy_weights():
    ctrl = make_controller("fis-clik", base="free-floating")
    assert isinstance(ctrl, FISCLIK) and isinstance(ctrl.own, FloatingOwnModel)
    env = SpaceCaptureEnv("testing", base="free-floating")
    obs, _ = env.reset()
    ctrl.reset(env.scenario)
    ctrl(obs)
    assert not np.allclose(ctrl.diagnostics["w"], ctrl.w)  # FIS2 scaled the nominal weights


def test_the_predictive_trajectory_runs_on_the_free_floating_base():
    from space_capture.envs.envelope import envelope_suite

    s = envelope_suite(1, 0)[0].with_(duration=4.0)
    env = SpaceCaptureEnv(s, base="free-floating")
    r = rollout(env, make_controller("clik", base="free-floating", trajectory="predictive"))
    assert r.failure is None and not r.diverged and not r.collided
    assert r.phase and r.phase[0] != "direct"
