"""3-2-1 Euler angles, direction cosine matrices and quaternions (w, x, y, z).

Conventions follow the paper: ``C_NS = Rz(psi) Ry(theta) Rx(phi)`` maps body-frame vectors
to the inertial frame N, with Euler angles ordered ``[phi, theta, psi]`` (eq. 9).
"""

from __future__ import annotations

import math

import numpy as np


def rot_x(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]], dtype=np.result_type(a, float))


def rot_y(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]], dtype=np.result_type(a, float))


def rot_z(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]], dtype=np.result_type(a, float))


def euler321_to_matrix(euler) -> np.ndarray:
    """DCM ``C_NB`` from 3-2-1 Euler angles ``[phi, theta, psi]`` [rad]."""
    phi, theta, psi = euler
    return rot_z(psi) @ rot_y(theta) @ rot_x(phi)


def euler321_to_quat(euler) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of the rotation ``Rz(psi) Ry(theta) Rx(phi)``."""
    phi, theta, psi = (0.5 * float(a) for a in euler)
    cr, sr = np.cos(phi), np.sin(phi)
    cp, sp = np.cos(theta), np.sin(theta)
    cy, sy = np.cos(psi), np.sin(psi)
    return np.array(
        [
            cy * cp * cr + sy * sp * sr,
            cy * cp * sr - sy * sp * cr,
            cy * sp * cr + sy * cp * sr,
            sy * cp * cr - cy * sp * sr,
        ]
    )


def quat_to_matrix(quat) -> np.ndarray:
    """DCM of a quaternion (w, x, y, z); the quaternion need not be normalised."""
    raw = np.asarray(quat)
    q = raw.astype(float, copy=False)
    # numpy's norm of another float type is computed in that type; norm3 equals its float64 bits
    size = np.linalg.norm(raw) if raw.dtype.kind == "f" and raw.dtype != np.float64 else norm3(q)
    # Python floats: the same IEEE operations as numpy's scalars, at a fraction of their cost
    w, x, y, z = (q / size).tolist()
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def euler321_rate_matrix(phi, theta):
    """Matrix ``E`` with body rates ``omega_B = E [psi_dot, theta_dot, phi_dot]`` (eq. 8).

    Eq. 8 of the paper prints the (3, 1) entry as ``cos(phi)``; the correct 3-2-1
    kinematics has ``cos(phi) cos(theta)`` there (the paper's typo), used here.
    """
    sphi, cphi = np.sin(phi), np.cos(phi)
    sth, cth = np.sin(theta), np.cos(theta)
    zero = 0.0 * phi
    return np.array(
        [
            [-sth, zero, 1.0 + zero],
            [sphi * cth, cphi, zero],
            [cphi * cth, -sphi, zero],  # paper: cos(phi) alone -- typo, see docstring
        ]
    )


def norm3(v) -> float:
    """``float(np.linalg.norm(v))`` bit for bit, for a real vector (or array: its Frobenius
    norm), at a fraction of its overhead: numpy's norm is ``sqrt(x.dot(x))`` of ``x`` raveled
    in memory order, which this computes with the same ``dot``."""
    x = np.asarray(v, dtype=float).ravel(order="K")
    return math.sqrt(float(x.dot(x)))


def cross3(a, b) -> np.ndarray:
    """Cross product of two 3-vectors (much faster than ``np.cross`` for single vectors)."""
    # float64 arrays as Python floats: the same IEEE operations as numpy's scalars, faster
    a0, a1, a2 = a.tolist() if type(a) is np.ndarray and a.dtype == np.float64 else a
    b0, b1, b2 = b.tolist() if type(b) is np.ndarray and b.dtype == np.float64 else b
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def quat_to_euler321(quat) -> np.ndarray:
    """3-2-1 Euler angles ``[phi, theta, psi]`` [rad] of a quaternion (w, x, y, z), the inverse
    of :func:`euler321_to_quat` (``theta`` in ``[-pi/2, pi/2]``)."""
    R = quat_to_matrix(quat)
    phi = np.arctan2(R[2, 1], R[2, 2])
    theta = -np.arcsin(np.clip(R[2, 0], -1.0, 1.0))
    psi = np.arctan2(R[1, 0], R[0, 0])
    return np.array([phi, theta, psi])
