"""MuJoCo's dynamics of the MJCF equal the paper's Lagrangian model (eqs. 1-19)."""

import mujoco
import numpy as np
import pytest
from conftest import full_mass_matrix

from space_capture.envs import Indices, PhysicalParameters, load_model
from space_capture.envs.paper_dynamics import PaperDynamics
from space_capture.rotations import euler321_rate_matrix


@pytest.fixture(scope="module")
def sim():
    m = load_model(scene=False)
    return m, mujoco.MjData(m), Indices.from_model(m), PaperDynamics(PhysicalParameters.from_model(m))


def _random_state(rng):
    # Pitch away from the 3-2-1 gimbal lock at +-pi/2, where H_s is singular.
    q = np.concatenate(
        [
            rng.uniform(-np.pi, np.pi, 1),
            rng.uniform(-1.4, 1.4, 1),
            rng.uniform(-np.pi, np.pi, 1),
            rng.uniform(-1.5, 1.5, 1),
            rng.uniform(-3.0, 3.0, 1),
        ]
    )
    return q, rng.normal(scale=0.5, size=5)


def _set(sim, q, qd):
    m, d, idx, _ = sim
    d.qpos[idx.qpos], d.qvel[idx.dof] = q, qd
    mujoco.mj_forward(m, d)


def test_mujoco_mass_matrix_equals_eq17_at_random_states(sim, rng):
    m, d, idx, pd = sim
    M = np.zeros((m.nv, m.nv))
    for _ in range(200):
        q, qd = _random_state(rng)
        _set(sim, q, qd)
        full_mass_matrix(m, d, M)
        H = pd.mass_matrix(q)
        np.testing.assert_allclose(M[np.ix_(idx.dof, idx.dof)], H, rtol=1e-6, atol=1e-6 * np.abs(H).max())


def test_mujoco_bias_force_equals_christoffel_coriolis_eqs18_19(sim, rng):
    _m, d, idx, pd = sim
    for _ in range(100):
        q, qd = _random_state(rng)
        _set(sim, q, qd)
        c = pd.bias(q, qd)
        np.testing.assert_allclose(d.qfrc_bias[idx.dof], c, rtol=1e-6, atol=1e-6 * np.abs(c).max())


def test_coriolis_matrix_makes_hdot_minus_2c_skew_symmetric(sim, rng):
    _, _, _, pd = sim
    q, qd = _random_state(rng)
    Hdot = np.einsum("kij,k->ij", pd.mass_matrix_derivatives(q), qd)
    N = Hdot - 2 * pd.coriolis_matrix(q, qd)
    np.testing.assert_allclose(N, -N.T, atol=1e-10)


def test_paper_positions_match_mujoco_sites_and_centres(sim, rng):
    m, d, idx, pd = sim
    for _ in range(20):
        q, qd = _random_state(rng)
        _set(sim, q, qd)
        r1, r2, ee = pd.positions(q)
        np.testing.assert_allclose(r1, d.xipos[m.body("link1").id], atol=1e-12)
        np.testing.assert_allclose(r2, d.xipos[m.body("link2").id], atol=1e-12)
        np.testing.assert_allclose(ee, d.site_xpos[idx.ee_site], atol=1e-12)


def test_servicer_angular_velocity_uses_corrected_eq8(sim, rng):
    m, d, _idx, _ = sim
    q, qd = _random_state(rng)
    _set(sim, q, qd)
    phi, theta = q[0], q[1]
    rates = qd[[2, 1, 0]]  # [psi_dot, theta_dot, phi_dot]
    w_local = np.zeros(6)
    mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, m.body("servicer").id, w_local, 1)
    np.testing.assert_allclose(w_local[:3], euler321_rate_matrix(phi, theta) @ rates, atol=1e-12)
    # The paper's printed third row (cos(phi) without cos(theta)) does not match:
    printed = euler321_rate_matrix(phi, theta)
    printed[2, 0] = np.cos(phi)
    assert not np.allclose(w_local[:3], printed @ rates, atol=1e-6)


def test_frame_points_end_at_the_end_effector_site(sim, rng):
    m, d, idx, pd = sim
    q, qd = _random_state(rng)
    _set(sim, q, qd)
    pts = pd.frame_points(q)
    np.testing.assert_allclose(pts[1], d.xpos[m.body("link1").id], atol=1e-12)
    np.testing.assert_allclose(pts[2], d.xpos[m.body("link2").id], atol=1e-12)
    np.testing.assert_allclose(pts[3], d.site_xpos[idx.ee_site], atol=1e-12)


# -- the free-floating base: the 8-DOF system (envs.floating, FreeFloatingDynamics) ----------
from space_capture.envs.floating import BaseIndices  # noqa: E402
from space_capture.envs.paper_dynamics import FreeFloatingDynamics  # noqa: E402


@pytest.fixture(scope="module")
def ff_sim():
    m = load_model(scene=False, base="free-floating")
    return (
        m,
        mujoco.MjData(m),
        Indices.from_model(m),
        BaseIndices.from_model(m),
        FreeFloatingDynamics(PhysicalParameters.from_model(m)),
    )


def _ff_state(ff_sim, rng):
    m, d, idx, b, _ = ff_sim
    q, qd = _random_state(rng)
    q8 = np.concatenate([q, rng.uniform(-3.0, 3.0, 3)])
    qd8 = np.concatenate([qd, rng.normal(scale=0.5, size=3)])
    d.qpos[idx.qpos], d.qpos[b.qpos] = q8[:5], q8[5:]
    d.qvel[idx.dof], d.qvel[b.dof] = qd8[:5], qd8[5:]
    mujoco.mj_forward(m, d)
    return q8, qd8, np.concatenate([idx.dof, b.dof])


def test_free_floating_mass_matrix_equals_the_8dof_derivation_at_300_random_states(ff_sim, rng):
    m, d, _, _, ffd = ff_sim
    M = np.zeros((m.nv, m.nv))
    for _ in range(300):
        q8, _, dof = _ff_state(ff_sim, rng)
        full_mass_matrix(m, d, M)
        H = ffd.mass_matrix(q8)
        np.testing.assert_allclose(M[np.ix_(dof, dof)], H, rtol=1e-6, atol=1e-6 * np.abs(H).max())


def test_free_floating_bias_force_equals_the_8dof_christoffel_terms(ff_sim, rng):
    _, d, _, _, ffd = ff_sim
    for _ in range(100):
        q8, qd8, dof = _ff_state(ff_sim, rng)
        c = ffd.bias(q8, qd8)
        np.testing.assert_allclose(d.qfrc_bias[dof], c, rtol=1e-6, atol=1e-6 * np.abs(c).max())


def test_free_floating_base_block_is_the_system_mass_and_the_actuated_block_is_eq17(ff_sim, sim, rng):
    _, _, _, _, ffd = ff_sim
    pd = sim[3]
    M_sys = sum(PhysicalParameters.from_model(sim[0]).mass[:3])
    q8, _, _ = _ff_state(ff_sim, rng)
    H = ffd.mass_matrix(q8)
    np.testing.assert_allclose(H[5:, 5:], M_sys * np.eye(3), atol=1e-12)
    np.testing.assert_allclose(H[:5, :5], pd.mass_matrix(q8[:5]), atol=1e-12)
    assert np.abs(H[5:, :5]).max() > 1.0  # the arm and the base are coupled


def test_free_floating_positions_translate_with_the_base(ff_sim, rng):
    m, d, idx, _, ffd = ff_sim
    q8, _, _ = _ff_state(ff_sim, rng)
    _r1, r2, ee = ffd.positions(q8)
    np.testing.assert_allclose(ee, d.site_xpos[idx.ee_site], atol=1e-12)
    np.testing.assert_allclose(r2, d.xipos[m.body("link2").id], atol=1e-12)
    np.testing.assert_allclose(ffd.frame_points(q8)[0], q8[5:], atol=1e-12)
