"""Optional numba kernel of the lockstep's checks (issue 8, item 5).

:func:`interval` is :func:`~space_capture.envs.core.interval_checks` -- the clearance,
eq. 35 limit and divergence checks over every physics state of an interval -- one row at a
time in compiled loops: one call instead of about twenty numpy operations on small arrays,
whose fixed costs dominated a single env's step beside its physics. Used when numba is on
(:mod:`space_capture.jit`); ``interval_checks`` stays the reference and the fallback, and
the tests check that both give the same flags and clearances on every install (without
numba, :func:`interval` runs as plain Python).
"""

from __future__ import annotations

import math

import numpy as np

from space_capture.jit import jit, numba

#: whether :func:`interval` is the compiled kernel (and the lockstep uses it)
ENABLED = numba is not None


def _interval(states, sensors, rows, t0, advance_s, clock_tol, qa, qb, runaway, limit_adr, lo, hi, sens, out, flags):
    """Per row j: ``out[j]`` the least clearance over the interval's inner states, and
    ``flags[j]`` ``(violated, diverged)``, as :func:`~space_capture.envs.core.interval_checks`."""
    k, fs = states.shape[0], states.shape[1]
    for j in range(k):
        r = rows[j]
        diverged = False
        for s in range(fs):
            if abs(states[j, s, 0] - (t0[j] + advance_s[r, s])) > clock_tol[r, 0]:
                diverged = True  # MuJoCo reset a bad state
            for c in range(qa, qb):
                if not math.isfinite(states[j, s, c]):
                    diverged = True
        for c in range(qa, qb):
            if abs(states[j, fs - 1, c]) > runaway[c - qa]:
                diverged = True
        violated = False
        for s in range(fs):
            for i in range(limit_adr.shape[0]):
                v = states[j, s, qa + limit_adr[i]]
                if v <= lo[i] or v >= hi[i]:
                    violated = True
        flags[j, 0], flags[j, 1] = violated and not diverged, diverged
        least, nan = np.inf, False
        for s in range(1, fs):
            for i in range(sens.shape[0]):
                x = sensors[j, s, sens[i]]
                if x != x:
                    nan = True
                elif x < least:
                    least = x
        out[j] = np.nan if nan else least


if numba is not None:  # ENABLED
    _interval = jit(_interval)


def interval(states, sensors, rows, state0_time, advance_s, clock_tol, qpos_qvel, runaway, limit_adr, lo, hi, sens):
    """:func:`~space_capture.envs.core.interval_checks`' ``(clearance, violated, diverged)``
    of the k rows ``rows`` (int64 array), by the kernel."""
    k = states.shape[0]
    out, flags = np.empty(k), np.empty((k, 2), dtype=np.bool_)
    qa, qb = qpos_qvel.start, qpos_qvel.stop
    _interval(states, sensors, rows, state0_time, advance_s, clock_tol, qa, qb, runaway, limit_adr, lo, hi, sens, out,
              flags)  # fmt: skip
    return out, flags[:, 0], flags[:, 1]
