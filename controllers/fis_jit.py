"""Optional numba kernel of :class:`~space_capture.controllers.fis.FISBank` (issue 8, item 5).

The same arithmetic as the numpy path of :mod:`~space_capture.controllers.fis`, one input
pair at a time in compiled loops: memberships, min/max rule strengths, the 20 kink points
of the aggregate (sorted by insertion) and the exact polyline centroid. Used when numba is
installed (``pip install "space-capture[numba]"``) and ``SPACE_CAPTURE_NUMBA`` is not
``0``; the numpy path is the fallback, and the tests check that both agree to 1e-12.
The first call compiles the kernel (about a second; ``benchmarks/controller_speed.py``
reports it).
"""

from __future__ import annotations

import math

import numpy as np

from space_capture.errors import ControllerError
from space_capture.jit import _c, jit, numba

LO, HI = -0.5, 1.5

#: whether :data:`kernel` is the compiled one
ENABLED = numba is not None


def _tri3(x, c, s, out):
    """S, M, L memberships of x (clipped to [0, 1]) into out[0:3]."""
    out[0] = min(max((c - x) / (c - LO), 0.0), 1.0)
    out[1] = min(max(1.0 - abs(x - c) / s, 0.0), 1.0)
    out[2] = min(max((x - c) / (HI - c), 0.0), 1.0)


def _infer_one(x1, x2, params, rules, r, w):
    """System r's crisp output for the inputs ``x1``, ``x2`` (scalars); ``w`` (5, 20) scratch."""
    m1, m2, st, y, mu = w[0], w[1], w[2], w[3], w[4]
    c1, s1, c2, s2, c, sp = params[r, 0], params[r, 1], params[r, 2], params[r, 3], params[r, 4], params[r, 5]
    _tri3(min(max(x1, LO), HI), c1, s1, m1)
    _tri3(min(max(x2, LO), HI), c2, s2, m2)
    st[0] = st[1] = st[2] = 0.0
    for a in range(3):
        for b in range(3):
            f = min(m1[a], m2[b])
            q = rules[r, 3 * a + b]
            if f > st[q]:
                st[q] = f
    y[0], y[1], y[2], y[3] = LO, c - sp, c, c + sp
    y[4] = HI
    y[5] = c - sp * (c - LO) / (c - LO + sp) * 1.0
    y[6] = c + sp * (HI - c) / (HI - c + sp)
    y[7] = c
    for lev in range(3):
        s = st[lev]
        y[8 + 4 * lev] = c + -(c - LO) * s
        y[9 + 4 * lev] = (c - sp) + sp * s
        y[10 + 4 * lev] = (c + sp) + -sp * s
        y[11 + 4 * lev] = c + (HI - c) * s
    for t in range(20):
        y[t] = min(max(y[t], LO), HI)
    for t in range(1, 20):  # insertion sort
        v = y[t]
        u = t - 1
        while u >= 0 and y[u] > v:
            y[u + 1] = y[u]
            u -= 1
        y[u + 1] = v
    for t in range(20):
        v = max(min(st[0], (c - y[t]) * (1.0 / (c - LO))), min(st[1], 1.0 - abs(y[t] - c) * (1.0 / sp)))
        v = max(v, min(st[2], (y[t] - c) * (1.0 / (HI - c))))
        mu[t] = max(v, 0.0)
    area = 0.0
    moment = 0.0
    for t in range(19):
        dx = y[t + 1] - y[t]
        ysum = mu[t] + mu[t + 1]
        area += dx * ysum
        moment += dx * ((y[t] + y[t + 1]) * ysum + y[t] * mu[t] + y[t + 1] * mu[t + 1])
    return moment / (3.0 * area)


def _infer(x1, x2, params, rules, out):
    """Outputs (n, k) for inputs (n, k); params (R, 6), rules (R, 9), R = 1 or n."""
    n, k = x1.shape
    w = np.empty((5, 20))
    for i in range(n):
        r = 0 if params.shape[0] == 1 else i
        for j in range(k):
            out[i, j] = _infer_one(x1[i, j], x2[i, j], params, rules, r, w)


def _sign(x):
    """``np.sign``: -1, 0 or 1, NaN for NaN."""
    if x > 0.0:
        return 1.0
    if x < 0.0:
        return -1.0
    return x  # 0.0 (its sign kept, as numpy's), or NaN


def _weights(q, qdot, q_mid, q_span, dist, drate, scales, par1, rules1, par2, rules2, p0, w0, p, w):
    """:meth:`~space_capture.controllers.fis_clik.FISCLIK.weights` of n rows: FIS1's inputs
    of each joint, FIS2's of each CP-OP pair (``scales``: rate_scale, safe_distance,
    velocity_scale), the two banks, and eqs. 32-33's ``p = p0 (y1 + 0.5)``, ``w = w0 (y2 +
    0.5)``; a row with a non-finite input gets NaN weights."""
    n, nq, m = q.shape[0], q.shape[1], dist.shape[1]
    ws = np.empty((5, 20))
    x = np.empty((2, nq + m))
    for i in range(n):
        finite = True
        for j in range(nq):
            offset = q[i, j] - q_mid[j]
            x[0, j] = 2.0 * abs(offset) / q_span[j]
            x[1, j] = 0.5 + 0.5 * qdot[i, j] * _sign(offset) / scales[0]
        for j in range(m):
            x[0, nq + j] = dist[i, j] / scales[1]
            x[1, nq + j] = 0.5 - 0.5 * drate[i, j] / scales[2]
        for j in range(nq + m):
            finite = finite and math.isfinite(x[0, j]) and math.isfinite(x[1, j])
        r1 = 0 if par1.shape[0] == 1 else i
        r2 = 0 if par2.shape[0] == 1 else i
        for j in range(nq):
            p[i, j] = p0[j] * (_infer_one(x[0, j], x[1, j], par1, rules1, r1, ws) + 0.5) if finite else np.nan
        for j in range(m):
            y = _infer_one(x[0, nq + j], x[1, nq + j], par2, rules2, r2, ws) if finite else np.nan
            w[i, j] = w0[j] * (y + 0.5)


if numba is not None:  # ENABLED
    _tri3 = jit(_tri3)
    _infer_one, _sign = jit(_infer_one), jit(_sign)
    _infer, _weights = jit(_infer), jit(_weights)


def infer(x1: np.ndarray, x2: np.ndarray, params: np.ndarray, rules: np.ndarray) -> np.ndarray:
    """The compiled FIS bank (``ENABLED``), else the same loops in plain Python (tests)."""
    out = np.empty(x1.shape)
    _infer(
        _c(x1),
        _c(x2),
        _c(params),
        np.ascontiguousarray(rules.reshape(len(rules), 9), dtype=np.int64),
        out,
    )
    return out


def weights(q, qdot, q_mid, q_span, distance, rate, scales, bank1, bank2, p0, w0) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_weights`' ``(p, w)``, (n, 5) and (n, 6), of n rows: ``q``, ``qdot`` (n, 5),
    ``distance`` and ``rate`` (n, 6) the CP-OP pairs' ``d_jk`` and its rate, ``bank1`` and
    ``bank2`` the :class:`~space_capture.controllers.fis.FISBank` of FIS1 and FIS2."""
    n = len(q)
    if np.shape(distance)[1:] != (len(w0),) or np.shape(q)[1:] != (len(p0),):  # the kernel would write past p, w
        raise ControllerError(
            f"FIS+CLIK weights: {np.shape(distance)[1]} CP-OP pairs and {np.shape(q)[1]} joints for base weights w "
            f"of {len(w0)} and p of {len(p0)} entries"
        )
    p, w = np.empty((n, len(p0))), np.empty((n, len(w0)))
    _weights(_c(q), _c(qdot), _c(q_mid), _c(q_span), _c(distance), _c(rate), scales, _c(bank1.params),
             bank1.kernel_rules, _c(bank2.params), bank2.kernel_rules, _c(p0), _c(w0), p, w)  # fmt: skip
    return p, w
