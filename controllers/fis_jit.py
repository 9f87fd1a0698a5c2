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

import numpy as np

from space_capture.jit import _c, jit, numba

LO, HI = -0.5, 1.5

#: whether :data:`kernel` is the compiled one
ENABLED = numba is not None


def _tri3(x, c, s, out):
    """S, M, L memberships of x (clipped to [0, 1]) into out[0:3]."""
    out[0] = min(max((c - x) / (c - LO), 0.0), 1.0)
    out[1] = min(max(1.0 - abs(x - c) / s, 0.0), 1.0)
    out[2] = min(max((x - c) / (HI - c), 0.0), 1.0)


def _infer(x1, x2, params, rules, out):
    """Outputs (n, k) for inputs (n, k); params (R, 6), rules (R, 9), R = 1 or n."""
    n, k = x1.shape
    m1, m2, st = np.empty(3), np.empty(3), np.empty(3)
    y, mu = np.empty(20), np.empty(20)
    for i in range(n):
        r = 0 if params.shape[0] == 1 else i
        c1, s1, c2, s2, c, sp = params[r, 0], params[r, 1], params[r, 2], params[r, 3], params[r, 4], params[r, 5]
        for j in range(k):
            _tri3(min(max(x1[i, j], LO), HI), c1, s1, m1)
            _tri3(min(max(x2[i, j], LO), HI), c2, s2, m2)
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
            out[i, j] = moment / (3.0 * area)


if numba is not None:  # ENABLED
    _tri3 = jit(_tri3)
    _infer = jit(_infer)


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
