"""The paper's Lagrangian model of the SMS (eqs. 1-8, 13-19), derived in numpy.

This is an independent derivation that never calls MuJoCo's dynamics: positions from
eqs. 1-2, angular velocities from eqs. 6-8, the inertia matrix from eq. 17 and the
Coriolis/centrifugal matrix from the Christoffel symbols of eqs. 18-19. The tests check
MuJoCo's ``mj_fullM`` and ``qfrc_bias`` against it. Only the constants (Table 3) are read
from the MJCF, through :class:`~space_capture.envs.model.PhysicalParameters`.

All functions accept complex ``q`` so that derivatives can be taken by complex step.
Coordinates are in the paper's order ``q = [phi, theta, psi, theta1, theta2]`` [rad].
"""

from __future__ import annotations

import numpy as np

from space_capture.envs.model import PhysicalParameters
from space_capture.rotations import euler321_rate_matrix, rot_x, rot_y, rot_z


def _drot_x(a):
    c, s = np.cos(a), np.sin(a)
    z = 0.0 * a
    return np.array([[z, z, z], [z, -s, -c], [z, c, -s]])


def _drot_y(a):
    c, s = np.cos(a), np.sin(a)
    z = 0.0 * a
    return np.array([[-s, z, c], [z, z, z], [-c, z, -s]])


def _drot_z(a):
    c, s = np.cos(a), np.sin(a)
    z = 0.0 * a
    return np.array([[-s, -c, z], [c, -s, z], [z, z, z]])


class PaperDynamics:
    """H_s(q) and C_s(q, qdot) qdot of eq. 10 for the constants of a compiled model."""

    n = 5  # generalised coordinates

    def __init__(self, params: PhysicalParameters):
        rho0, rho1, rho2, _ = params.rho
        self.a = np.array([rho0, 0.0, 0.0])  # servicer centre -> joint 1, frame S (eq. 1)
        self.b1 = np.array([rho1, 0.0, 0.0])  # joint 1 -> link-1 centre, frame B1
        self.b2 = np.array([rho2, 0.0, 0.0])  # joint 2 -> link-2 centre, frame B2
        self.mass = np.array(params.mass[:3])
        self.inertia = [np.diag(params.inertia[i]) for i in range(3)]

    # -- kinematics -------------------------------------------------------------------------
    def _rotations(self, q):
        phi, theta, psi, t1, t2 = q
        Rz, Ry, Rx = rot_z(psi), rot_y(theta), rot_x(phi)
        C = Rz @ Ry @ Rx  # C_NS
        # dC/dq for the three Euler angles, in paper order [phi, theta, psi]
        dC = [Rz @ Ry @ _drot_x(phi), Rz @ _drot_y(theta) @ Rx, _drot_z(psi) @ Ry @ Rx]
        return C, dC, rot_z(t1), _drot_z(t1), rot_z(t2), _drot_z(t2)

    def positions(self, q):
        """Centres of link 1 and link 2 (eqs. 1-2) and the end-effector, in N [m]."""
        C, _, R1, _, R2, _ = self._rotations(q)
        r1 = C @ (self.a + R1 @ self.b1)
        r2 = r1 + C @ R1 @ (self.b1 + R2 @ self.b2)
        ee = r1 + C @ R1 @ (self.b1 + R2 @ (2 * self.b2))
        return r1, r2, ee

    def frame_points(self, q):
        """Servicer centre, joint 1, joint 2 and end-effector in N (eqs. 1-2) [m], (4, 3)."""
        C, _, R1, _, R2, _ = self._rotations(q)
        j1 = C @ self.a
        j2 = j1 + C @ R1 @ (2 * self.b1)
        return np.array([np.zeros(3), j1, j2, j2 + C @ R1 @ R2 @ (2 * self.b2)])

    def linear_jacobians(self, q):
        """``L_J_i`` of eq. 15 for bodies 0, 1, 2 and the end-effector, each (3, 5)."""
        C, dC, R1, dR1, R2, dR2 = self._rotations(q)
        inner1 = self.a + R1 @ self.b1
        tip2 = lambda b: self.a + R1 @ (2 * self.b1) + R1 @ R2 @ b  # noqa: E731
        out = []
        for vec, d1, d2 in (
            (inner1, C @ dR1 @ self.b1, None),
            (tip2(self.b2), C @ dR1 @ (2 * self.b1 + R2 @ self.b2), C @ R1 @ dR2 @ self.b2),
            (tip2(2 * self.b2), C @ dR1 @ (2 * self.b1 + R2 @ (2 * self.b2)), C @ R1 @ dR2 @ (2 * self.b2)),
        ):
            J = np.zeros((3, 5), dtype=np.result_type(q, float))
            for k in range(3):
                J[:, k] = dC[k] @ vec
            J[:, 3] = d1
            if d2 is not None:
                J[:, 4] = d2
            out.append(J)
        J0 = np.zeros((3, 5), dtype=np.result_type(q, float))  # r_S = 0 (3-DOF servicer)
        return [J0, out[0], out[1]], out[2]

    def angular_jacobians(self, q):
        """``A_J_i`` of eq. 16 from eqs. 6-8, for bodies 0, 1, 2, each (3, 5)."""
        phi, theta = q[0], q[1]
        C, _, _, _, _, _ = self._rotations(q)
        E = euler321_rate_matrix(phi, theta)  # acts on [psi_dot, theta_dot, phi_dot]
        J0 = np.zeros((3, 5), dtype=np.result_type(q, float))
        J0[:, 0], J0[:, 1], J0[:, 2] = C @ E[:, 2], C @ E[:, 1], C @ E[:, 0]
        ez = np.array([0.0, 0.0, 1.0])
        J1 = J0.copy()
        J1[:, 3] = C @ ez  # eq. 6: C_NS C_SB1 [0 0 1]; Rz(theta1) leaves z unchanged
        J2 = J1.copy()
        J2[:, 4] = C @ ez  # eq. 7
        return [J0, J1, J2]

    def body_rotations(self, q):
        C, _, R1, _, R2, _ = self._rotations(q)
        return [C, C @ R1, C @ R1 @ R2]

    # -- dynamics ---------------------------------------------------------------------------
    def mass_matrix(self, q) -> np.ndarray:
        """``H_s(q)`` of eq. 17, (5, 5) [kg m^2]."""
        LJ, _ = self.linear_jacobians(q)
        AJ = self.angular_jacobians(q)
        H = np.zeros((len(q), len(q)))
        for m, Jl, Ja, R, inertia in zip(self.mass, LJ, AJ, self.body_rotations(q), self.inertia, strict=True):
            H = H + m * Jl.T @ Jl + Ja.T @ (R @ inertia @ R.T) @ Ja
        return H

    def mass_matrix_derivatives(self, q, h: float = 1e-20) -> np.ndarray:
        """``dH/dq_k`` stacked as (n, n, n) [k, i, j], by complex step (exact to rounding)."""
        q = np.asarray(q, dtype=float)
        n = self.n
        out = np.empty((n, n, n))
        for k in range(n):
            qc = q.astype(complex)
            qc[k] += 1j * h
            out[k] = self.mass_matrix(qc).imag / h
        return out

    def coriolis_matrix(self, q, qdot) -> np.ndarray:
        """``C_s(q, qdot)`` of eq. 18 with the Christoffel symbols of eq. 19."""
        dH = self.mass_matrix_derivatives(q)  # dH[k, i, j] = dH_ij / dq_k
        # Z_ijk = 1/2 (dH_ij/dq_k + dH_ik/dq_j - dH_jk/dq_i)
        Z = 0.5 * (np.einsum("kij->ijk", dH) + np.einsum("jik->ijk", dH) - np.einsum("ijk->ijk", dH))
        return Z @ np.asarray(qdot, dtype=float)

    def bias(self, q, qdot) -> np.ndarray:
        """``C_s(q, qdot) qdot`` [N m]."""
        return self.coriolis_matrix(q, qdot) @ np.asarray(qdot, dtype=float)


class FreeFloatingDynamics(PaperDynamics):
    """The 8-DOF servicer-arm system of the free-floating base (beyond the paper).

    Coordinates ``q = [phi, theta, psi, theta1, theta2, x, y, z]``: the paper's eq. 9, then
    the servicer centre ``r_S = [x, y, z]`` [m] that eq. 1 fixes at 0. Every body's centre
    becomes ``r_S`` plus its eq. 1-2 position, so its linear Jacobian (eq. 15) is
    ``[L_J_i, 1]`` (the identity on ``r_S``), and its angular Jacobian (eq. 16)
    ``[A_J_i, 0]`` (a translation turns nothing). Eq. 17 then gives the (8, 8) inertia
    matrix in the partitioned form

    ``H = [[H_s, (sum_i m_i L_J_i)^T], [sum_i m_i L_J_i, M 1]]``, ``M = m_0 + m_1 + m_2``,

    whose lower-right block is the system's mass and whose off-diagonal block is ``M``
    times the Jacobian of the centre of mass: the base rows of ``H qdot`` are the linear
    momentum. Eqs. 18-19 give the Coriolis terms as before (``H`` does not depend on
    ``r_S``).
    """

    n = 8

    def _split(self, q):
        return q[:5], q[5:]

    def positions(self, q):
        rs = self._split(q)[1]
        return tuple(r + rs for r in super().positions(q[:5]))

    def frame_points(self, q):
        return super().frame_points(q[:5]) + q[5:]

    def linear_jacobians(self, q):
        LJ, Je = super().linear_jacobians(q[:5])
        eye = np.eye(3, dtype=np.result_type(q, float))
        return [np.hstack([J, eye]) for J in LJ], np.hstack([Je, eye])

    def angular_jacobians(self, q):
        zero = np.zeros((3, 3), dtype=np.result_type(q, float))
        return [np.hstack([J, zero]) for J in super().angular_jacobians(q[:5])]

    def body_rotations(self, q):
        return super().body_rotations(q[:5])

    def generalized_jacobian(self, q) -> np.ndarray:
        """Umetani & Yoshida's Generalized Jacobian (3, 5) under ``p = 0``:
        ``J* = J_a - J_b H_bb^-1 H_ba`` with ``J_b = 1``, ``H_bb = M 1``."""
        H = self.mass_matrix(q)
        _, Je = self.linear_jacobians(q)
        return Je[:, :5] - Je[:, 5:] @ np.linalg.solve(H[5:, 5:], H[5:, :5])
