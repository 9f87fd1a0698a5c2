"""Optional numba kernels of CLIK's control law (issue 8, item 5), for n rows at once.

:meth:`~space_capture.controllers.clik.CLIK._accelerations_rows` reads the kinematics
from MuJoCo (``J_e``, ``dJ_e/dt`` and link 2's frames at ``q`` and ``q +- h qdot``) and the
inverse dynamics too; everything between them is the same arithmetic as its numpy path,
one row at a time in compiled loops:

* :func:`proximity` -- the target's DCM, its 25 OPs and their velocities, the CPs on link 2,
  each CP's two nearest OPs, ``d_jk`` and ``d(d_jk)/dt`` (eq. 33's geometry);
* :func:`law` -- ``J+`` (eq. 25, or damped) and its rate, ``qdd_P`` (eq. 26), the gradients
  of gamma (eqs. 30-33 and the terms beyond the paper) at the three configurations of the
  central difference, ``lambda``, ``lambda_dot`` and ``qdd_S`` (eqs. 28-29).

Used when numba is installed (``pip install "space-capture[numba]"``) and
``SPACE_CAPTURE_NUMBA`` is not ``0``, like :mod:`~space_capture.controllers.fis_jit`. The
numpy path stays the reference; without numba these functions run as plain Python (far
too slow for control), so that the tests compare the two paths to 1e-12 on every install.
The kernels are cached on disk (numba's ``cache=True``, where it finds a writable place): a
process after the first loads them instead of compiling. Ties in the nearest-OP choice go to
the lower OP index on both paths; OPs whose distances differ only in the last bit (the two
paths round the OP positions differently) may be chosen apart.
"""

from __future__ import annotations

import math

import numpy as np

from space_capture.controllers.chain_jit import _dcm, _mat
from space_capture.controllers.objectives import N_NEAREST, Proximity, alignment_arrays
from space_capture.jit import _c, jit, numba

#: whether the kernels are the compiled ones (and the controllers use them)
ENABLED = numba is not None


def _axis_jac(axis, jr, K):
    """``d a / dq`` (3, 5) of link 2's unit axis ``a``: ``-[a]x J_rot``."""
    for c in range(jr.shape[1]):
        K[0, c] = axis[2] * jr[1, c] - axis[1] * jr[2, c]
        K[1, c] = axis[0] * jr[2, c] - axis[2] * jr[0, c]
        K[2, c] = axis[1] * jr[0, c] - axis[0] * jr[1, c]


def _proximity(
    cp_local, op_local, tpos, quat, omega, origin, axis, jp, jr, qdot, cps, cp_jac, op, op_vel, index, dist, rate
):
    n, nop, nv = tpos.shape[0], op_local.shape[0], qdot.shape[1]
    R, w = np.empty((3, 3)), np.empty(3)
    arm, pos, vel = np.empty((nop, 3)), np.empty((nop, 3)), np.empty((nop, 3))
    K, d, cpv = np.empty((3, nv)), np.empty(nop), np.empty(3)
    for i in range(n):
        _dcm(quat[i], R)
        for a in range(3):
            w[a] = R[a, 0] * omega[i, 0] + R[a, 1] * omega[i, 1] + R[a, 2] * omega[i, 2]
        for o in range(nop):
            for a in range(3):
                arm[o, a] = op_local[o, 0] * R[a, 0] + op_local[o, 1] * R[a, 1] + op_local[o, 2] * R[a, 2]
                pos[o, a] = tpos[i, a] + arm[o, a]
            vel[o, 0] = w[1] * arm[o, 2] - w[2] * arm[o, 1]
            vel[o, 1] = w[2] * arm[o, 0] - w[0] * arm[o, 2]
            vel[o, 2] = w[0] * arm[o, 1] - w[1] * arm[o, 0]
        _axis_jac(axis[i], jr[i], K)
        for j in range(cp_local.shape[0]):
            s = cp_local[j]
            for a in range(3):
                cps[i, j, a] = origin[i, a] + s * axis[i, a]
                for c in range(nv):
                    cp_jac[i, j, a, c] = jp[i, a, c] + s * K[a, c]
                cpv[a] = 0.0
                for c in range(nv):
                    cpv[a] += cp_jac[i, j, a, c] * qdot[i, c]
            for o in range(nop):
                dx, dy, dz = cps[i, j, 0] - pos[o, 0], cps[i, j, 1] - pos[o, 1], cps[i, j, 2] - pos[o, 2]
                d[o] = math.sqrt(dx * dx + dy * dy + dz * dz)
            first = 0  # the two nearest OPs, the nearer first (the lower index on a tie)
            for o in range(1, nop):
                if d[o] < d[first]:
                    first = o
            second = 1 if first == 0 else 0
            for o in range(nop):
                if o != first and d[o] < d[second]:
                    second = o
            index[i, j, 0], index[i, j, 1] = first, second
            for k in range(2):
                o = index[i, j, k]
                dist[i, j, k] = d[o]
                r = 0.0
                for a in range(3):
                    op[i, j, k, a], op_vel[i, j, k, a] = pos[o, a], vel[o, a]
                    r += (cps[i, j, a] - pos[o, a]) * (cpv[a] - vel[o, a])
                rate[i, j, k] = r / d[o]


def _mv(A, x, out):
    for r in range(A.shape[0]):
        acc = 0.0
        for k in range(A.shape[1]):
            acc += A[r, k] * x[k]
        out[r] = acc


def _gradient(qc, p, opc, w, origin, axis, jp, jr, normal, aweight, extra, cfg, g):
    """``d gamma / dq`` (nv,) at one configuration, into ``g``: gamma_1 (eq. 32), gamma_2
    (eq. 33, the OPs ``opc`` (3, 2, 3) held), gamma_4 (weight ``aweight`` along ``normal``),
    ``extra`` (gamma_5, computed outside), then gamma_3 (the barrier, when on)."""
    q_mid, g1, cp_local = cfg[0], cfg[1], cfg[2]
    nv = qc.shape[0]
    K, F, S = np.empty((3, nv)), np.zeros(3), np.zeros(3)
    _axis_jac(axis, jr, K)
    for j in range(cp_local.shape[0]):
        s = cp_local[j]
        force = np.zeros(3)
        for k in range(opc.shape[1]):
            dx = origin[0] + s * axis[0] - opc[j, k, 0]
            dy = origin[1] + s * axis[1] - opc[j, k, 1]
            dz = origin[2] + s * axis[2] - opc[j, k, 2]
            d2 = dx * dx + dy * dy + dz * dz
            f = -2.0 * w[j, k] / (d2 * d2)
            force[0] += f * dx
            force[1] += f * dy
            force[2] += f * dz
        for a in range(3):
            F[a] += force[a]
            S[a] += s * force[a]
    c0 = axis[1] * normal[2] - axis[2] * normal[1]
    c1 = axis[2] * normal[0] - axis[0] * normal[2]
    c2 = axis[0] * normal[1] - axis[1] * normal[0]
    for c in range(nv):
        g[c] = p[c] * (qc[c] - q_mid[c]) * g1[c]
        g[c] += F[0] * jp[0, c] + F[1] * jp[1, c] + F[2] * jp[2, c] + S[0] * K[0, c] + S[1] * K[1, c] + S[2] * K[2, c]
        g[c] += aweight * (jr[0, c] * c0 + jr[1, c] * c1 + jr[2, c] * c2)
        g[c] += extra[c]


def _barrier(qc, barrier, q_mid, g):
    """Add gamma_3's gradient (``barrier`` rows: start, half-width [rad]; weight, saturation)."""
    weight, top = barrier[2, 0], barrier[2, 1]
    for c in range(qc.shape[0]):
        off = qc[c] - q_mid[c]
        a = abs(off)
        u = a - barrier[0, c] if a > barrier[0, c] else 0.0
        b = max(barrier[1, c] - a, 1e-6)
        raw = weight * (2 * u * b + u * u) / (b * b)
        sign = 1.0 if off > 0 else (-1.0 if off < 0 else 0.0)
        g[c] += sign * top * math.tanh(raw / top)


def _definite(M, shift):
    """Whether ``M - shift I`` (3, 3, symmetric) is positive definite: its Cholesky pivots."""
    a = M[0, 0] - shift
    if not a > 0:
        return False
    l10, l20 = M[1, 0] / math.sqrt(a), M[2, 0] / math.sqrt(a)
    b = M[1, 1] - shift - l10 * l10
    if not b > 0:
        return False
    l21 = (M[2, 1] - l20 * l10) / math.sqrt(b)
    return M[2, 2] - shift - l20 * l20 - l21 * l21 > 0


def _inverse3(M, out):
    """``out = M^-1`` (3, 3) by the adjugate."""
    c00 = M[1, 1] * M[2, 2] - M[1, 2] * M[2, 1]
    c01 = M[1, 2] * M[2, 0] - M[1, 0] * M[2, 2]
    c02 = M[1, 0] * M[2, 1] - M[1, 1] * M[2, 0]
    inv_det = 1.0 / (M[0, 0] * c00 + M[0, 1] * c01 + M[0, 2] * c02)
    out[0, 0], out[1, 0], out[2, 0] = c00 * inv_det, c01 * inv_det, c02 * inv_det
    out[0, 1] = (M[0, 2] * M[2, 1] - M[0, 1] * M[2, 2]) * inv_det
    out[0, 2] = (M[0, 1] * M[1, 2] - M[0, 2] * M[1, 1]) * inv_det
    out[1, 1] = (M[0, 0] * M[2, 2] - M[0, 2] * M[2, 0]) * inv_det
    out[1, 2] = (M[0, 2] * M[1, 0] - M[0, 0] * M[1, 2]) * inv_det
    out[2, 1] = (M[0, 1] * M[2, 0] - M[0, 0] * M[2, 1]) * inv_det
    out[2, 2] = (M[0, 0] * M[1, 1] - M[0, 1] * M[1, 0]) * inv_det


def _law(
    q,
    qdot,
    x_d,
    xdot_d,
    xddot_d,
    ee,
    J,
    Jdot,
    frames,
    op,
    op_vel,
    p,
    w,
    normal,
    aweight,
    extra,
    cfg,
    barrier,
    gains,
    out,
):
    """Rows of ``out`` (n, 5, nv): qdd_P, qdd_S, lambda, lambda_dot and, in ``out[:, 4, 0]``,
    the smallest singular value of J [m] where it may be below the threshold (else inf, and
    inf when damped); ``gains`` holds kp, kd, kn and
    (h [s], damping [m], singular threshold [m])."""
    n, nv = q.shape
    origin, axis, jp, jr = frames
    kp, kd, kn, const = gains[0], gains[1], gains[2], gains[3]
    h, damping, threshold = const[0], const[1], const[2]
    JJt, A, Jt = np.empty((3, 3)), np.empty((3, 3)), np.empty((nv, 3))
    pinv, pinv_dot, tmp3, tmp53 = np.empty((nv, 3)), np.empty((nv, 3)), np.empty((3, 3)), np.empty((nv, 3))
    M, P, Nm = np.empty((nv, nv)), np.empty((nv, nv)), np.empty((nv, nv))
    v3, G, opc = np.empty(3), np.empty((3, nv)), np.empty((op.shape[1], op.shape[2], 3))
    qc, vec, err, lam, lam_dot = np.empty(nv), np.empty(nv), np.empty(nv), np.empty(nv), np.empty(nv)
    for i in range(n):
        Ji, Jd = J[i], Jdot[i]
        _mat(Ji, Ji.T, JJt)
        smin = np.inf
        if damping > 0:
            for a in range(3):
                JJt[a, a] += damping * damping
        elif not _definite(JJt, threshold * threshold * (1.0 + 1e-6)):
            # within 1e-6 of the threshold or below: decided as the numpy path decides, by
            # the smallest eigenvalue of J J^T (LAPACK's)
            smin = math.sqrt(max(np.linalg.eigvalsh(JJt)[0], 0.0))
            if not smin >= threshold:  # a singular row is reported, not inverted
                JJt[:] = 0.0
                JJt[0, 0] = JJt[1, 1] = JJt[2, 2] = 1.0
        _inverse3(JJt, A)
        for r in range(nv):
            for c in range(3):
                Jt[r, c] = Ji[c, r]
        _mat(Jt, A, pinv)
        # pinv_dot = Jdot^T A - pinv (Jdot J^T + J Jdot^T) A
        _mat(Jd, Ji.T, tmp3)
        _mat(Ji, Jd.T, JJt)
        for a in range(3):
            for b in range(3):
                JJt[a, b] += tmp3[a, b]
        _mat(pinv, JJt, tmp53)
        _mat(tmp53, A, pinv_dot)
        _mat(Jd.T, A, tmp53)
        for r in range(nv):
            for c in range(3):
                pinv_dot[r, c] = tmp53[r, c] - pinv_dot[r, c]
        # eq. 26
        _mv(Ji, qdot[i], v3)
        for a in range(3):
            acc = 0.0
            for c in range(nv):
                acc += Jd[a, c] * qdot[i, c]
            v3[a] = xddot_d[i, a] + kd[a] * (xdot_d[i, a] - v3[a]) + kp[a] * (x_d[i, a] - ee[i, a]) - acc
        _mv(pinv, v3, out[i, 0])
        # gamma's gradient at q, q + h qdot, q - h qdot (the OPs moved by +- h v_OP)
        for cfg_k in range(3):
            r, step = cfg_k * n + i, (0.0, h, -h)[cfg_k]
            for c in range(nv):
                qc[c] = q[i, c] + step * qdot[i, c] if cfg_k else q[i, c]
            for j in range(op.shape[1]):
                for k in range(op.shape[2]):
                    for a in range(3):
                        opc[j, k, a] = op[i, j, k, a] + step * op_vel[i, j, k, a] if cfg_k else op[i, j, k, a]
            g = G[cfg_k]
            _gradient(qc, p[i], opc, w[i], origin[r], axis[r], jp[r], jr[r], normal[r], aweight[r], extra[r], cfg, g)
            if barrier[2, 0] > 0:
                _barrier(qc, barrier, cfg[0], g)
        for c in range(nv):
            lam[c] = -G[0, c]
            lam_dot[c] = -(G[1, c] - G[2, c]) / (2 * h)
            vec[c] = lam[c] - qdot[i, c]
        # eqs. 28-29: N = I - J+ J; qdd_S = N (lambda_dot + K_N N v) - (J+ Jdot J+ + Jdot+) J v
        _mat(pinv, Ji, Nm)
        for r in range(nv):
            for c in range(nv):
                Nm[r, c] = (1.0 if r == c else 0.0) - Nm[r, c]
        _mv(Nm, vec, err)
        for c in range(nv):
            err[c] = lam_dot[c] + kn[c] * err[c]
        _mat(pinv, Jd, M)
        _mat(M, pinv, tmp53)
        for r in range(nv):
            for c in range(3):
                tmp53[r, c] += pinv_dot[r, c]
        _mat(tmp53, Ji, P)
        _mv(Nm, err, qc)
        _mv(P, vec, G[0])
        for c in range(nv):
            out[i, 1, c] = qc[c] - G[0, c]
            out[i, 2, c] = lam[c]
            out[i, 3, c] = lam_dot[c]
        out[i, 4, 0] = smin


if numba is not None:  # ENABLED

    def _jit(fn):
        return jit(fn, error_model="numpy")  # IEEE results (inf, NaN), as numpy's, not ZeroDivisionError

    _axis_jac, _mv = _jit(_axis_jac), _jit(_mv)
    _gradient, _barrier = _jit(_gradient), _jit(_barrier)
    _definite, _inverse3 = _jit(_definite), _jit(_inverse3)
    _proximity, _law = _jit(_proximity), _jit(_law)


def proximity(objectives, o, link2):
    """:meth:`~space_capture.controllers.objectives.Objectives.proximity` of the n rows of
    observation ``o`` with link 2's frames ``link2`` (n rows), by :func:`_proximity`."""
    n, nv = o.qdot.shape
    ncp = len(objectives.cp_local)
    out = (
        np.empty((n, ncp, 3)),
        np.empty((n, ncp, 3, nv)),
        np.empty((n, ncp, N_NEAREST, 3)),
        np.empty((n, ncp, N_NEAREST, 3)),
        np.empty((n, ncp, N_NEAREST), dtype=np.int64),
        np.empty((n, ncp, N_NEAREST)),
        np.empty((n, ncp, N_NEAREST)),
    )
    _proximity(
        _c(objectives.cp_local),
        _c(objectives.op_local),
        _c(o.target_position),
        _c(o.target_quat),
        _c(o.target_omega),
        _c(link2.origin),
        _c(link2.axis),
        _c(link2.jp),
        _c(link2.jr),
        _c(o.qdot),
        *out,
    )
    return Proximity(*out)


def law(ctrl, q, qdot, kin, frames, refs, prox, p, w, aligns, extra) -> tuple:
    """``(qdd_P, qdd_S, lambda, lambda_dot, smallest singular value)`` of n rows (n, 5) each
    but the last (n,), by :func:`_law`, for controller ``ctrl``: ``kin`` the rows'
    :class:`~space_capture.controllers.kinematics.RowKinematics` at ``(q, qdot)`` (n, 5)
    each, ``frames`` link 2's frames at ``q``, ``q + h qdot`` and ``q - h qdot`` (3n rows),
    ``refs`` the trajectory's ``(x_d, xdot_d, xddot_d)`` (n, 3) each, ``aligns`` gamma_4's 3n
    ``(normal, weight)`` or None, ``extra`` gamma_5's gradient (3n, 5) or None."""
    n, nv = qdot.shape
    normal, weight = alignment_arrays(aligns)
    cfg, barrier = _constants(ctrl.objectives)
    gains = (_c(ctrl.kp), _c(ctrl.kd), _c(ctrl.kn), np.array([ctrl.fd_step, ctrl.damping, ctrl.singular_threshold]))
    out = np.empty((n, 5, nv))
    x_d, xdot_d, xddot_d = refs
    _law(
        _c(q),
        _c(qdot),
        _c(x_d),
        _c(xdot_d),
        _c(xddot_d),
        _c(kin.ee),
        _c(kin.J),
        _c(kin.Jdot),
        tuple(_c(getattr(frames, k)) for k in ("origin", "axis", "jp", "jr")),
        _c(prox.op),
        _c(prox.op_vel),
        _c(p),
        _c(w),
        normal,
        weight,
        np.zeros((3 * n, nv)) if extra is None else _c(extra),
        cfg,
        barrier,
        gains,
        out,
    )
    return out[:, 0], out[:, 1], out[:, 2], out[:, 3], out[:, 4, 0].copy()


def _constants(obj) -> tuple:
    """The kernel's constants of an :class:`~space_capture.controllers.objectives.Objectives`,
    read at each call (an attribute set since is honoured, as on the numpy path):
    ``(q_mid, gamma_1's factors, CP offsets)`` and the barrier's rows (start, half-width;
    weight, saturation; all 0 when it is off)."""
    nv = len(obj.q_mid)
    barrier = np.zeros((3, nv))
    if not obj._barrier_off:
        barrier[0], barrier[1] = obj.barrier_start, obj.barrier_half
        barrier[2, 0], barrier[2, 1] = obj.barrier_weight, obj.barrier_max
    return (_c(obj.q_mid), _c(obj._g1), _c(obj.cp_local)), barrier
