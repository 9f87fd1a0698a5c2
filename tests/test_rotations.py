"""3-2-1 Euler angles, quaternions and DCMs agree with each other and with scipy."""

import numpy as np
from scipy.spatial.transform import Rotation

from space_capture.rotations import (
    cross3,
    euler321_rate_matrix,
    euler321_to_matrix,
    euler321_to_quat,
    norm3,
    quat_to_matrix,
)


def test_euler_quaternion_and_matrix_agree_with_scipy(rng):
    for _ in range(50):
        phi, theta, psi = rng.uniform(-3, 3), rng.uniform(-1.5, 1.5), rng.uniform(-3, 3)
        ref = Rotation.from_euler("ZYX", [psi, theta, phi]).as_matrix()  # intrinsic z-y'-x''
        np.testing.assert_allclose(euler321_to_matrix([phi, theta, psi]), ref, atol=1e-12)
        np.testing.assert_allclose(quat_to_matrix(euler321_to_quat([phi, theta, psi])), ref, atol=1e-12)


def test_rate_matrix_maps_euler_rates_to_body_rates(rng):
    e, rates, h = rng.uniform(-1, 1, 3), rng.normal(size=3), 1e-6  # rates: [phi, theta, psi] dots
    R0 = euler321_to_matrix(e)
    dR = (euler321_to_matrix(e + h * rates) - euler321_to_matrix(e - h * rates)) / (2 * h)
    W = R0.T @ dR  # skew matrix of the body rates
    omega = np.array([W[2, 1], W[0, 2], W[1, 0]])
    np.testing.assert_allclose(euler321_rate_matrix(e[0], e[1]) @ rates[::-1], omega, atol=1e-8)


def test_cross3_equals_numpy_cross_bit_for_bit(rng):
    """The hot paths (the predictive trajectory's docking poses) use cross3 in place of
    np.cross: the same products and differences, so the same bits."""
    for scale in (1e-6, 1.0, 1e6):
        for _ in range(200):
            a, b = scale * rng.normal(size=3), rng.normal(size=3)
            np.testing.assert_array_equal(cross3(a, b), np.cross(a, b))
            np.testing.assert_array_equal(cross3(a.tolist(), b), np.cross(a, b))  # a list, an array
    a32, b32 = rng.normal(size=3).astype(np.float32), rng.normal(size=3).astype(np.float32)
    assert cross3(a32, b32).dtype == np.float32  # other dtypes keep numpy's arithmetic
    np.testing.assert_array_equal(cross3(a32, b32), np.cross(a32, b32))


def _quat_to_matrix_numpy(quat):
    """quat_to_matrix's formula on numpy's scalars (as it was computed before Python floats)."""
    w, x, y, z = np.asarray(quat, dtype=float) / np.linalg.norm(quat)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def test_quat_to_matrix_on_python_floats_keeps_numpys_bits(rng):
    for scale in (1e-3, 1.0, 1e3):
        for _ in range(200):
            q = scale * rng.normal(size=4)
            for given in (q, q.tolist(), q.astype(np.float32), np.rint(q).astype(int) + 1):
                np.testing.assert_array_equal(quat_to_matrix(given), _quat_to_matrix_numpy(given))


def test_norm3_equals_numpy_norm_bit_for_bit(rng):
    """norm3 replaces float(np.linalg.norm(x)) in the hot paths: vectors of any length,
    strided views, a matrix (its Frobenius norm), integers and lists give numpy's bits."""
    cases = [rng.normal(size=n) * 10.0 ** rng.integers(-8, 8) for n in (1, 2, 3, 5, 17) for _ in range(50)]
    cases += [rng.normal(size=(6, 3))[:, 1], rng.normal(size=(3, 3)), rng.normal(size=(4, 5)).T]
    cases += [[3, 4], (1.0, 2.0, 2.0), np.arange(7), np.zeros(3)]
    for x in cases:
        assert norm3(x) == float(np.linalg.norm(x)), x
