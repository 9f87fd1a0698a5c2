"""Secondary-task objectives of CLIK: gamma = gamma_1 + gamma_2 (eqs. 31-33).

* gamma_1 (eq. 32), the joint-limit objective over all five coordinates, normalised by the
  ranges stored in the MJCF: eq. 35 for the arm; ``(-pi, pi)`` for roll and yaw and
  ``(-pi/2, pi/2)`` for pitch (the 3-2-1 gimbal lock) for the servicer.
* gamma_2 (eq. 33), the collision objective: ``sum_j sum_k w_jk / d_jk^2`` between three
  critical points (CPs) on link 2 and, for each, its two nearest obstacle points (OPs).

CPs sit on link 2's axis at 1/4, 1/2 and 3/4 of its length ``2 rho_2`` (Fig. 5a): the
end-effector itself must reach the target, so it is not a CP. OPs are the target cube's
5 face centres without the capture face, its 12 edge centres and 8 vertices (Fig. 5b),
25 in all. The two nearest OPs of each CP are chosen again at each control step.

Beyond the paper, gamma_3 is a barrier at the edges of the coordinate ranges, for the
coordinates where leaving the range is a failure: the servicer's pitch, whose 3-2-1 gimbal
lock at ``|theta| = pi/2`` makes the mass matrix H_s of eq. 17 singular (the simulation
diverges), and the arm joints (eq. 35). With ``c_i`` the centre and ``h_i`` the half-width
of coordinate i's range, ``a_i = |q_i - c_i|``, onset ``o_i h_i``:
``gamma_3 = k_b sum_i u_i^2 / (h_i - a_i)``, ``u_i = a_i - o_i h_i`` beyond the onset and
0 before it (C1 there); its gradient saturates smoothly at 5 rad/s. It is off
(``barrier_onset=None``) for the paper's direct trajectory, so those runs are exactly the
paper's, and on for the predictive one
(:attr:`~space_capture.controllers.trajectory.Trajectory.barrier_onset`), whose long holds
and approaches otherwise drift into the lock or a joint limit.

The predictive trajectory adds two more while it drives: gamma_4, link 2 onto the docking
axis (:meth:`Objectives.grad_gamma4`), and gamma_5, the arm towards a docking pose
(:meth:`Objectives.grad_aim_rows`); the direct trajectory asks for neither.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from space_capture.controllers.kinematics import OwnModel, full_turns, pose_difference
from space_capture.rotations import cross3

CP_FRACTIONS = (0.25, 0.5, 0.75)
N_NEAREST = 2


def obstacle_points(half_size: float) -> np.ndarray:
    """The 25 OPs of Fig. 5b in the target frame [m]: faces, edges, vertices."""
    h = half_size
    faces = [v for v in (np.eye(3) * h).tolist() + (-np.eye(3) * h).tolist() if v != [0, 0, h]]
    edges = []
    for axis in range(3):  # edges parallel to `axis`: the other two coordinates are +-h
        for s1, s2 in itertools.product((-h, h), repeat=2):
            p = [0.0, 0.0, 0.0]
            others = [a for a in range(3) if a != axis]
            p[others[0]], p[others[1]] = s1, s2
            edges.append(p)
    vertices = [list(v) for v in itertools.product((-h, h), repeat=3)]
    return np.array(faces + edges + vertices, dtype=float)


def alignment_arrays(aligns: list) -> tuple[np.ndarray, np.ndarray]:
    """gamma_4's normals (n, 3) and weights (n,) from n ``(normal, weight)`` or ``None``
    (0 for those rows)."""
    if all(a is None for a in aligns):  # no row aligns (the direct trajectory)
        return np.zeros((len(aligns), 3)), np.zeros(len(aligns))
    normal = np.array([np.zeros(3) if a is None else a[0] for a in aligns], dtype=float).reshape(len(aligns), 3)
    weight = np.array([0.0 if a is None else a[1] for a in aligns], dtype=float)
    return normal, weight


@dataclass(frozen=True)
class Proximity:
    """CP-OP geometry at one instant: the two nearest OPs of each CP."""

    cp: np.ndarray  # (3, 3) CP positions [m]
    cp_jac: np.ndarray  # (3, 3, 5) CP Jacobians
    op: np.ndarray  # (3, 2, 3) nearest OP positions [m]
    op_vel: np.ndarray  # (3, 2, 3) their velocities [m/s]
    op_index: np.ndarray  # (3, 2) indices into the 25 OPs
    distance: np.ndarray  # (3, 2) d_jk [m]
    rate: np.ndarray  # (3, 2) d(d_jk)/dt [m/s], negative when approaching


class Objectives:
    """gamma_1, gamma_2 and their gradients on a controller's :class:`OwnModel`."""

    def __init__(self, own: OwnModel, barrier_onset=None, barrier_weight: float = 0.25):
        self.own = own
        self.barrier_weight = float(barrier_weight)  # k_b [rad^2/s]
        self.barrier_max = 5.0  # [rad/s], the barrier gradient's saturation
        half = (own.params.q_range[:, 1] - own.params.q_range[:, 0]) / 2
        onset = [math.inf if o is None else float(o) for o in (barrier_onset or (None,) * 5)]
        self.barrier_half = half
        self.barrier_start = np.asarray(onset) * half  # [rad], inf = no barrier
        self._barrier_off = not np.isfinite(self.barrier_start).any()
        p = own.params
        self.q_range = p.q_range
        self.q_mid = p.q_range.mean(axis=1)
        self.q_span = p.q_range[:, 1] - p.q_range[:, 0]
        self._g1 = 2.0 / (self.q_span**2) / 5.0
        self._full_turn = full_turns(p)
        self.cp_local = np.array(CP_FRACTIONS) * 2 * p.rho[2]
        self.op_local = obstacle_points(p.rho[3])

    # -- gamma_1 ----------------------------------------------------------------------------
    def gamma1(self, q, p) -> float:
        """Eq. 32: ``1/5 sum_i p_i ((q_i - qbar_i) / (max_i - min_i))^2``."""
        u = (np.asarray(q) - self.q_mid) / self.q_span
        return float(np.sum(p * u * u) / 5.0)

    def grad_gamma1(self, q, p) -> np.ndarray:
        """``d gamma_1 / dq = 2/5 p_i (q_i - qbar_i) / (max_i - min_i)^2``."""
        return p * (np.asarray(q) - self.q_mid) * self._g1

    # -- gamma_3 (beyond the paper) ------------------------------------------------------------
    def _barrier(self, q):
        if self._barrier_off:
            return None
        a = np.abs(np.asarray(q, dtype=float) - self.q_mid)
        on = a > self.barrier_start
        if not on.any():
            return None
        u = np.where(on, a - self.barrier_start, 0.0)
        b = np.maximum(self.barrier_half - a, 1e-6)
        return u, b

    def grad_gamma3(self, q) -> np.ndarray | None:
        """``d gamma_3 / dq``, or ``None`` where no coordinate is past its onset (so that
        nothing is added)."""
        parts = self._barrier(q)
        if parts is None:
            return None
        u, b = parts
        raw = self.barrier_weight * (2 * u * b + u * u) / (b * b)
        # saturated smoothly at barrier_max: as a null-space velocity (eq. 28) an unbounded
        # barrier gradient next to the limit would demand unbounded accelerations
        return np.sign(np.asarray(q) - self.q_mid) * self.barrier_max * np.tanh(raw / self.barrier_max)

    # -- gamma_2 ----------------------------------------------------------------------------
    def target_ops(self, target_pos, R, omega_body) -> tuple[np.ndarray, np.ndarray]:
        """World positions and velocities of the 25 OPs, (25, 3) each; with a leading axis
        on every argument ((n, 3), (n, 3, 3), (n, 3)), (n, 25, 3) each."""
        R = np.asarray(R, dtype=float)
        arm = self.op_local @ np.swapaxes(R, -1, -2)  # OP offsets from the target centre, in N
        w = (R @ np.asarray(omega_body, dtype=float)[..., None])[..., 0]
        wx, wy, wz = w[..., 0:1], w[..., 1:2], w[..., 2:3]
        ax, ay, az = arm[..., 0], arm[..., 1], arm[..., 2]
        vel = np.empty_like(arm)  # omega x arm
        vel[..., 0], vel[..., 1], vel[..., 2] = wy * az - wz * ay, wz * ax - wx * az, wx * ay - wy * ax
        return np.asarray(target_pos, dtype=float)[..., None, :] + arm, vel

    def proximity(self, qdot, op_pos, op_vel, points=None) -> Proximity:
        """Nearest-OP geometry. Single: at the positions last written to the own model.
        Rows: ``qdot`` (n, 5), ``op_pos``/``op_vel`` (n, 25, 3) and ``points``, the CPs and
        their Jacobians ((n, 3, 3), (n, 3, 3, 5)) from
        :meth:`~space_capture.controllers.kinematics.Link2Frames.points`; every field of the
        result then has a leading n axis."""
        if points is None:
            cps, jac = self.own.link2_points(self.cp_local)
            prox = self.proximity(
                np.asarray(qdot)[None], np.asarray(op_pos)[None], np.asarray(op_vel)[None], (cps[None], jac[None])
            )
            return Proximity(*(np.asarray(getattr(prox, f))[0] for f in Proximity.__dataclass_fields__))
        cps, jac = points
        diff = cps[:, :, None, :] - op_pos[:, None, :, :]  # (n, 3, 25, 3)
        dist = np.sqrt(np.einsum("njox,njox->njo", diff, diff))
        # the nearer first and, between OPs at the same distance, the lower index (a stable
        # sort: the default one's order of ties depends on the CPU's sorting kernel)
        nearest = np.argsort(dist, axis=2, kind="stable")[:, :, :N_NEAREST]  # (n, 3, 2)
        rows, cp = np.arange(len(cps))[:, None, None], np.arange(3)[None, :, None]
        d, delta = dist[rows, cp, nearest], diff[rows, cp, nearest]  # (n, 3, 2), (n, 3, 2, 3)
        op, opv = op_pos[rows, nearest], op_vel[rows, nearest]
        cp_vel = (jac @ qdot[:, None, :, None])[..., 0]  # (n, 3, 3)
        rel = cp_vel[:, :, None, :] - opv
        rate = np.einsum("njkx,njkx->njk", delta, rel) / d
        return Proximity(cps, jac, op, opv, nearest, d, rate)

    @staticmethod
    def gamma2(prox: Proximity, w) -> float:
        """Eq. 33: ``sum_j sum_k w_jk / d_jk^2``."""
        return float(np.sum(w / prox.distance**2))

    def grad_gamma2_at(self, q, op_positions, w) -> np.ndarray:
        """d gamma_2 / dq at configuration ``q`` for fixed OP positions (3, 2, 3) and weights
        (the one-row case of :meth:`grad_gamma2_rows`)."""
        self.own.set_positions(q)
        return self.grad_gamma2_rows(
            self.own_frames(), np.asarray(op_positions)[None], np.asarray(w, dtype=float)[None]
        )[0]

    def grad_gamma2_rows(self, frames, op_positions, w) -> np.ndarray:
        """d gamma_2 / dq (n, 5) with link 2's ``frames`` at n configurations, fixed OP
        positions (n, 3, 2, 3) and weights (n, 3, 2).

        ``d(1/d^2)/dq = -2 / d^4 (x_CP - x_OP)^T J_CP``; the OPs do not depend on q. With
        the CPs at ``s_j`` along link 2's axis, ``J_CP_j = jp + s_j da/dq``, so the sum over
        the CPs needs only two products: ``(sum_j f_j) jp + (sum_j s_j f_j) da/dq``.
        """
        s = self.cp_local
        cps = frames.origin[:, None, :] + s[None, :, None] * frames.axis[:, None, :]
        delta = cps[:, :, None, :] - op_positions  # (n, 3, 2, 3)
        d2 = np.einsum("njkx,njkx->njk", delta, delta)
        force = np.einsum("njk,njkx->njx", -2.0 * w / d2**2, delta)  # (n, 3, 3)
        return (force.sum(axis=1)[:, None, :] @ frames.jp)[:, 0] + ((s @ force)[:, None, :] @ frames.axis_jac)[:, 0]

    # -- gamma_4 (beyond the paper) ------------------------------------------------------------
    def grad_gamma4(self, normal, weight: float) -> np.ndarray:
        """``d gamma_4 / dq`` of the docking-axis alignment ``gamma_4 = k_a (1 + a . n)``: 0 when
        link 2's axis ``a`` points into the capture face along its normal ``n``, so that the
        arm comes down the docking axis rather than across the face. With
        ``da/dq_i = omega_i x a``: ``d gamma_4/dq = k_a J_rot^T (a x n)``. Uses the positions
        last written to the own model."""
        axis, jr = self.own.link2_axis()
        return weight * (jr.T @ cross3(axis, np.asarray(normal, dtype=float)))

    @staticmethod
    def grad_gamma4_rows(frames, normal, weight) -> np.ndarray:
        """:meth:`grad_gamma4` for n rows: link 2's frames, normals (n, 3), weights (n,)."""
        a, c = frames.axis, np.empty_like(normal)
        c[:, 0] = a[:, 1] * normal[:, 2] - a[:, 2] * normal[:, 1]
        c[:, 1] = a[:, 2] * normal[:, 0] - a[:, 0] * normal[:, 2]
        c[:, 2] = a[:, 0] * normal[:, 1] - a[:, 1] * normal[:, 0]
        return weight[:, None] * (np.swapaxes(frames.jr, 1, 2) @ c[:, :, None])[..., 0]

    # -- gamma_5 (beyond the paper) ------------------------------------------------------------
    def grad_aim_rows(self, q, aims) -> np.ndarray:
        """``d gamma_5 / dq`` (n, 5) of the attraction to an aim pose,
        ``gamma_5 = k/2 |q - q_aim|^2``: ``k (q - q_aim)``, the difference of each coordinate
        whose range is a full turn (roll, yaw, joint 2) wrapped to ``[-pi, pi)``, the whole
        vector capped at the norm ``speed`` [rad/s] (as a null-space velocity, eq. 28, an
        aim far away must not demand unbounded rates). ``aims`` is a list of n
        ``(q_aim, k [1/s], speed)`` or ``None``: 0 for those rows."""
        out = np.zeros((len(q), 5))
        for i, aim in enumerate(aims):
            if aim is None:
                continue
            target, k, speed = aim
            v = k * pose_difference(q[i], target, self._full_turn)
            size = float(np.linalg.norm(v))
            out[i] = v if size <= speed else v * (speed / size)
        return out

    def gradient(self, q, p, op_positions, w, align=None) -> np.ndarray:
        """``d gamma / dq`` (eq. 30's ``-lambda``) with the weights held fixed; ``align``
        ``(normal, weight)`` adds gamma_4 (the one-row case of :meth:`gradient_rows`)."""
        self.own.set_positions(q)
        frames = self.own_frames()
        return self.gradient_rows(
            np.asarray(q, dtype=float)[None],
            np.asarray(p, dtype=float)[None],
            np.asarray(op_positions)[None],
            np.asarray(w, dtype=float)[None],
            frames,
            [align],
        )[0]

    def own_frames(self):
        """Link 2's frame at the positions last written to the own model, as one row."""
        from space_capture.controllers.kinematics import Link2Frames

        origin = self.own.data.xpos[self.own.link2].copy()
        axis, jr = self.own.link2_axis()
        return Link2Frames(origin[None], axis[None], self.own._jacp[:, self.own.idx.dof][None], jr[None])

    def gradient_rows(self, q, p, op_positions, w, frames, aligns=None, aims=None) -> np.ndarray:
        """``d gamma / dq`` (n, 5) at configurations ``q`` (n, 5) with link 2's ``frames``
        there, weights ``p`` (n, 5), ``w`` (n, 3, 2) and OP positions (n, 3, 2, 3) held
        fixed; ``aligns``, a list of n ``(normal, weight)`` or ``None``, adds gamma_4, and
        ``aims``, a list of n ``(q_aim, k, speed)`` or ``None``, gamma_5."""
        g = self.grad_gamma1(q, p) + self.grad_gamma2_rows(frames, op_positions, w)
        g3 = self.grad_gamma3(q)
        if aligns is not None and any(a is not None for a in aligns):
            g = g + self.grad_gamma4_rows(frames, *alignment_arrays(aligns))
        if aims is not None and any(a is not None for a in aims):
            g = g + self.grad_aim_rows(q, aims)
        return g if g3 is None else g + g3
