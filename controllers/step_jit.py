"""Optional numba kernel of a whole control step of CLIK and FIS+CLIK (issue 8, item 5).

With a fixed base and the direct trajectory (``x_d`` the capture point, as the paper's GA
and the benchmarks fly), :meth:`~space_capture.controllers.clik.CLIK._accelerations_rows`
calls five compiled kernels in turn: the own model's kinematics and eq. 10's ``H`` and
``C qdot`` (:mod:`~space_capture.controllers.chain_jit`), the CP-OP geometry
(:func:`~space_capture.controllers.clik_jit.proximity`), FIS+CLIK's weights (eqs. 32-33,
:func:`~space_capture.controllers.fis_jit.weights`), link 2's frames at ``q +- h qdot``, and
the law (:func:`~space_capture.controllers.clik_jit.law`), each through a Python wrapper
that checks, converts and allocates its arrays. :func:`step` makes the same calls, on the
same values and in the same order, from one compiled function, so its results are those
of the kernels called one by one, bit for bit; that path (and the numpy path behind it)
stays the reference, and every other case (a free-floating base, the predictive
trajectory, per-row base gains of FIS+CLIK, a subclass's own weights) takes it.

Used when numba is installed and ``SPACE_CAPTURE_NUMBA`` is not ``0``, like the kernels it
calls; without numba :func:`step` runs as plain Python (for the tests only).
"""

from __future__ import annotations

import numpy as np

from space_capture.controllers import chain_jit, clik_jit, fis_jit
from space_capture.controllers.objectives import N_NEAREST
from space_capture.jit import _c, jit, numba

ENABLED = clik_jit.ENABLED and chain_jit.ENABLED and fis_jit.ENABLED
#: the ``fis`` argument of a step without fuzzy weights (CLIK): unused, of the types FIS+CLIK's has
NO_FIS = (
    np.zeros(5), np.ones(5), np.ones(3), np.zeros((1, 6)), np.zeros((1, 9), dtype=np.int64), np.zeros((1, 6)),
    np.zeros((1, 9), dtype=np.int64),
)  # fmt: skip


def _step(q, qdot, tpos, tquat, tomega, x_d, xdot_d, xddot_d, chain, cp_local, op_local, fuzzy, fis, p0, w0, cfg,
          barrier, gains):  # fmt: skip
    """One control step of n rows: the kernels of the module docstring in turn. ``chain``
    is :meth:`~space_capture.controllers.kinematics.RowModels.constants`; ``fis`` holds
    FIS+CLIK's ``(q_mid, q_span, scales, params1, rules1, params2, rules2)``; ``p0``, ``w0``
    the base gains (1, 5) and (1, 6) where ``fuzzy``, else CLIK's weights (1 or n rows).
    Returns ``(H, bias, proximity, p, w, law)``: eq. 10's ``H`` and ``C qdot``, the seven
    proximity arrays, the weights (n, 5) and (n, ncp, 2) and the law's ``out`` (n, 5, nv)
    (:func:`~space_capture.controllers.clik_jit._law`)."""
    bodies, body_end, jtype, joints, cols, gravity, site_pos = chain
    n, nv = q.shape
    ncp = cp_local.shape[0]
    ee, J, Jdot = np.empty((n, 3)), np.empty((n, 3, nv)), np.empty((n, 3, nv))
    origin, laxis = np.empty((3 * n, 3)), np.empty((3 * n, 3))
    jp, jr = np.empty((3 * n, 3, nv)), np.empty((3 * n, 3, nv))
    H, bias = np.empty((n, nv, nv)), np.empty((n, nv))
    chain_jit._states(bodies, body_end, jtype, joints, cols, gravity, site_pos, q, qdot, ee, J, Jdot, origin[:n],
                      laxis[:n], jp[:n], jr[:n], H, bias)  # fmt: skip
    cps, cp_jac = np.empty((n, ncp, 3)), np.empty((n, ncp, 3, nv))
    op, op_vel = np.empty((n, ncp, N_NEAREST, 3)), np.empty((n, ncp, N_NEAREST, 3))
    index = np.empty((n, ncp, N_NEAREST), dtype=np.int64)
    dist, rate = np.empty((n, ncp, N_NEAREST)), np.empty((n, ncp, N_NEAREST))
    clik_jit._proximity(cp_local, op_local, tpos, tquat, tomega, origin[:n], laxis[:n], jp[:n], jr[:n], qdot, cps,
                        cp_jac, op, op_vel, index, dist, rate)  # fmt: skip
    p, w = np.empty((n, nv)), np.empty((n, ncp * N_NEAREST))
    if fuzzy:
        q_mid, q_span, scales, par1, rules1, par2, rules2 = fis
        fis_jit._weights(q, qdot, q_mid, q_span, dist.reshape(n, ncp * N_NEAREST), rate.reshape(n, ncp * N_NEAREST),
                         scales, par1, rules1, par2, rules2, p0[0], w0[0], p, w)  # fmt: skip
    else:
        for i in range(n):
            p[i] = p0[0 if p0.shape[0] == 1 else i]
            w[i] = w0[0 if w0.shape[0] == 1 else i]
    h = gains[3][0]
    qfb = np.empty((2 * n, nv))
    for i in range(n):
        for c in range(nv):
            qfb[i, c] = q[i, c] + h * qdot[i, c]
            qfb[n + i, c] = q[i, c] - h * qdot[i, c]
    chain_jit._frames(bodies, body_end, jtype, joints, cols, qfb, origin[n:], laxis[n:], jp[n:], jr[n:])
    out = np.empty((n, 5, nv))
    w3 = w.reshape(n, ncp, N_NEAREST)
    clik_jit._law(q, qdot, x_d, xdot_d, xddot_d, ee, J, Jdot, (origin, laxis, jp, jr), op, op_vel, p, w3,
                  np.zeros((3 * n, 3)), np.zeros(3 * n), np.zeros((3 * n, nv)), cfg, barrier, gains, out)  # fmt: skip
    return H, bias, (cps, cp_jac, op, op_vel, index, dist, rate), p, w3, out


if numba is not None and ENABLED:
    _step = jit(_step, error_model="numpy")  # IEEE results, as the kernels it calls


def active() -> bool:
    """Whether a step takes :func:`step` now: numba on, and each kernel it calls on (a test
    may turn one off to reach the path it replaces)."""
    return ENABLED and clik_jit.ENABLED and fis_jit.ENABLED and chain_jit.ENABLED


def step(ctrl, o, chain: tuple, weights: tuple) -> tuple:
    """:func:`_step` for controller ``ctrl`` on the n rows of observation ``o``: ``chain``
    the own model's constants, ``weights`` ``(fuzzy, fis, p0, w0)`` (:meth:`CLIK._fused_weights`)."""
    fuzzy, fis, p0, w0 = weights
    obj = ctrl.objectives
    cfg, barrier = clik_jit._constants(obj)
    gains = (_c(ctrl.kp), _c(ctrl.kd), _c(ctrl.kn), np.array([ctrl.fd_step, ctrl.damping, ctrl.singular_threshold]))
    return _step(_c(o.q), _c(o.qdot), _c(o.target_position), _c(o.target_quat), _c(o.target_omega),
                 _c(o.capture_pos), _c(o.capture_vel), _c(o.capture_acc), chain, _c(obj.cp_local), _c(obj.op_local),
                 fuzzy, fis, p0, w0, cfg, barrier, gains)  # fmt: skip
