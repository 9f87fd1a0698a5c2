"""The tumble predictor (controllers/tumble.py) against the env's own target motion."""

import gymnasium as gym
import numpy as np
from conftest import unwrapped

from space_capture.controllers.tumble import euler_acceleration, predict_tumble
from space_capture.envs.envelope import envelope_suite
from space_capture.envs.observation import SLICES


def test_prediction_matches_the_env_target_over_a_whole_episode():
    s = envelope_suite(1, 11, duration=20.0)[0]
    env = unwrapped(gym.make("SpaceCapture-v0", scenario=s))
    obs, _ = env.reset()
    pred = predict_tumble(
        obs[SLICES["target_quat"]], obs[SLICES["target_omega"]], s.target_inertia, s.control_dt, s.n_steps
    )
    worst = 0.0
    for k in range(1, s.n_steps + 1):
        obs, *_ = env.step(np.zeros(5))
        q = obs[SLICES["target_quat"]]
        worst = max(worst, 2 * np.arccos(min(1.0, abs(q @ pred.quat[k]))))
        np.testing.assert_allclose(pred.omega[k], obs[SLICES["target_omega"]], atol=1e-6)
    assert worst < 1e-5  # rad, over 20 s of an anisotropic tumble


def test_prediction_conserves_energy_and_angular_momentum():
    inertia = np.array([14.0, 18.0, 22.0])
    p = predict_tumble([1, 0, 0, 0], [0.1, -0.3, 0.25], inertia, 0.1, 300)
    energy = np.einsum("ki,i,ki->k", p.omega, inertia, p.omega)
    assert np.ptp(energy) < 1e-8 * energy[0]
    h_body = p.omega * inertia
    # the inertial angular momentum C_NT (I omega) stays fixed
    from space_capture.rotations import quat_to_matrix

    h = np.array([quat_to_matrix(q) @ hb for q, hb in zip(p.quat, h_body, strict=True)])
    assert np.abs(h - h[0]).max() < 1e-6


def test_euler_acceleration_is_eq_20():
    inertia, w = np.array([14.0, 18.0, 22.0]), np.array([0.1, -0.3, 0.25])
    np.testing.assert_allclose(euler_acceleration(w, inertia), np.cross(inertia * w, w) / inertia, atol=1e-15)


def test_degenerate_inputs_are_rejected_with_the_project_error():
    import pytest

    from space_capture.errors import ControllerError

    with pytest.raises(ControllerError, match="quat"):
        predict_tumble([0, 0, 0, 0], [0.1, 0, 0], [18, 18, 18], 0.1, 10)
    with pytest.raises(ControllerError, match="inertia"):
        predict_tumble([1, 0, 0, 0], [0.1, 0, 0], [0, 18, 18], 0.1, 10)


def test_the_compiled_propagation_equals_its_plain_python_source():
    """With numba on, the RK4 loop runs compiled; its source, run as plain Python (the
    default install's path), agrees to 1e-12 (numba's x**2 is x*x, libm's pow can differ
    by an ulp)."""
    import pytest

    from space_capture.controllers import fis_jit, tumble

    if not fis_jit.ENABLED:
        pytest.skip("needs numba (installed, and SPACE_CAPTURE_NUMBA not 0)")
    rng = np.random.default_rng(8)
    for _ in range(20):
        y = [*(rng.normal(size=3) * rng.uniform(0.01, 2.0)), *(q := rng.normal(size=4)) / np.linalg.norm(q)]
        ix, iy, iz = rng.uniform(0.5, 5.0, 3)
        a, b, c = (iy - iz) / ix, (iz - ix) / iy, (ix - iy) / iz
        compiled, plain = np.empty((300, 7)), np.empty((300, 7))
        compiled[0] = plain[0] = y
        w0, w1, w2, qw, qx, qy, qz = map(float, y)
        tumble._propagate(compiled, w0, w1, w2, qw, qx, qy, qz, a, b, c, 0.1)
        source = getattr(tumble._propagate, "py_func", tumble._propagate)  # the kernel's plain Python
        source(plain, w0, w1, w2, qw, qx, qy, qz, a, b, c, 0.1)
        np.testing.assert_allclose(compiled, plain, rtol=1e-12, atol=1e-12)
