"""Optional numba kernels of the env's step (issue 8, item 5), one row at a time in compiled
loops: one call instead of tens of numpy operations on small arrays, whose fixed costs
dominated a single env's step beside its physics.

* :func:`interval` is :func:`~space_capture.envs.core.interval_checks`: the clearance,
  eq. 35 limit and divergence checks over every physics state of an interval;
* :func:`observation` is :func:`~space_capture.envs.core._observation_numpy`: the
  observation vectors (:mod:`~space_capture.envs.observation`) of forwarded rows;
* :func:`step_terms` is :func:`~space_capture.envs.core.step_terms`: a step's effort, the
  capture test's distance and speed, collision and saturation.

Used when numba is on (:mod:`space_capture.jit`); the numpy functions stay the reference
and the fallback. The tests check on every install (without numba these kernels run as
plain Python) that both give the same flags and clearances, and observations and efforts
to 1e-12 (a sum of products may round in another order).
"""

from __future__ import annotations

import math

import numpy as np

from space_capture.envs.observation import FIELDS, SLICES
from space_capture.jit import cross, jit, numba

#: the observation's fixed-base fields in the order :func:`_observation` writes them, and
#: their first columns
_KERNEL_FIELDS = ("q", "qdot", "target_quat", "target_omega", "target_position", "capture_pos", "capture_vel",
                  "capture_acc", "ee_pos", "ee_vel")  # fmt: skip
assert set(_KERNEL_FIELDS) == {f[0] for f in FIELDS}, "a field of the observation that the kernel does not write"
_FIELD_STARTS = np.array([SLICES[name].start for name in _KERNEL_FIELDS], dtype=np.int64)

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


def _observation(qpos, qvel, wdot, R, centre, sites, p, jacs, qidx, didx, tq, td, cap, ee, start, obs):
    """Rows of ``obs`` from the forwarded rows' arrays, the fields at ``start`` (their first
    columns, in :data:`_KERNEL_FIELDS`' order)."""
    t = np.empty((4, 3))
    wxp, a, b, w = t[0], t[1], t[2], t[3]
    for j in range(qpos.shape[0]):
        o = obs[j]
        for i in range(qidx.shape[0]):
            o[start[0] + i] = qpos[j, qidx[i]]
            o[start[1] + i] = qvel[j, didx[i]]
        for i in range(4):
            o[start[2] + i] = qpos[j, tq + i]
        for i in range(3):
            w[i] = qvel[j, td + i]
            o[start[3] + i] = w[i]
            o[start[4] + i] = centre[j, i]
            o[start[5] + i] = sites[j, cap, i]
            o[start[8] + i] = sites[j, ee, i]
        cross(w, p[j], wxp)
        cross(wdot[j], p[j], a)
        cross(w, wxp, b)
        for i in range(3):
            a[i] += b[i]
        for i in range(3):
            o[start[6] + i] = R[j, i, 0] * wxp[0] + R[j, i, 1] * wxp[1] + R[j, i, 2] * wxp[2]
            o[start[7] + i] = R[j, i, 0] * a[0] + R[j, i, 1] * a[1] + R[j, i, 2] * a[2]
            acc = 0.0
            for c in range(qvel.shape[1]):
                acc += jacs[j, i, c] * qvel[j, c]
            o[start[9] + i] = acc


if numba is not None:  # ENABLED
    _observation = jit(_observation)


def observation(idx, qpos, qvel, wdot, R, centre, sites, p, jacs, dim: int) -> np.ndarray:
    """:func:`~space_capture.envs.core._observation_numpy`' first
    :data:`~space_capture.envs.observation.OBS_DIM` columns (the fixed-base fields) of k
    rows, by the kernel, in an array (k, ``dim``)."""
    k = len(qpos)
    obs = np.empty((k, dim))
    _observation(qpos, qvel, wdot, R, centre, sites, p, jacs[:k], idx.qpos, idx.dof, idx.target_qpos,
                 idx.target_dof, idx.capture_site, idx.ee_site, _FIELD_STARTS, obs)  # fmt: skip
    return obs


def _terms(obs, tau, lo, hi, dt, clearance, diverged, starts, margin, f, b):
    """Rows of ``f`` (3, k): effort, error, speed; of ``b`` (2, k): collided, saturated."""
    pos, ee, vel, ee_vel = starts[0], starts[1], starts[2], starts[3]
    for j in range(tau.shape[0]):
        effort, saturated = 0.0, False
        for i in range(tau.shape[1]):
            a = min(max(tau[j, i], lo[j, i]), hi[j, i])
            saturated = saturated or a != tau[j, i]
            effort += a * a
        f[0, j] = 0.0 if diverged[j] else effort * dt[j]
        e2, s2 = 0.0, 0.0
        for i in range(3):
            e = obs[j, pos + i] - obs[j, ee + i]
            s = obs[j, vel + i] - obs[j, ee_vel + i]
            e2 += e * e
            s2 += s * s
        f[1, j], f[2, j] = math.sqrt(e2), math.sqrt(s2)
        b[0, j] = clearance[j] < margin and not diverged[j]
        b[1, j] = saturated


if numba is not None:  # ENABLED
    _terms = jit(_terms)

#: the capture test's columns of the observation: capture point, end effector, their velocities
_CAPTURE_STARTS = np.array([SLICES[n].start for n in ("capture_pos", "ee_pos", "capture_vel", "ee_vel")])


def step_terms(sem, obs, tau, lo, hi, dt, clearance, diverged) -> tuple:
    """:func:`~space_capture.envs.core.step_terms` by the kernel."""
    k = len(obs)
    f, b = np.empty((3, k)), np.empty((2, k), dtype=np.bool_)
    _terms(obs, np.asarray(tau, dtype=np.float64), lo, hi, np.asarray(dt, dtype=np.float64), clearance, diverged,
           _CAPTURE_STARTS, float(sem.collision_margin), f, b)  # fmt: skip
    return f[0], f[1], f[2], b[0], b[1]
