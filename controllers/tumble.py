"""Prediction of the target's torque-free tumble (eq. 20) from one observation.

Euler's equations ``I omega_dot = (I omega) x omega`` with the attitude kinematics
``q_dot = 1/2 q (0, omega)`` (body rates, quaternion (w, x, y, z)), integrated by classic
RK4 in plain floats (:func:`_propagate`, compiled by numba where it is on, to 1e-12 of
its plain Python): a 30 s horizon at 0.1 s takes a millisecond or two in Python and far
less compiled, cheap enough to re-plan whenever the prediction drifts. The principal
moments are the controller's own model of the target (:class:`~space_capture.controllers.kinematics.OwnModel`), so its
``model_error`` reaches the prediction too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from space_capture.errors import ControllerError
from space_capture.jit import jit, numba


@dataclass(frozen=True)
class TumblePrediction:
    """Predicted target motion on a uniform grid ``t0 + k dt``."""

    t0: float  # [s]
    dt: float  # [s]
    quat: np.ndarray  # (n+1, 4) attitude C_NT (w, x, y, z)
    omega: np.ndarray  # (n+1, 3) body rates [rad/s]

    @property
    def times(self) -> np.ndarray:
        return self.t0 + self.dt * np.arange(len(self.quat))

    def normals(self) -> np.ndarray:
        """The capture face's outward normal, the target's body z axis in N, (n+1, 3)."""
        w, x, y, z = self.quat.T
        return np.stack([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)], axis=1)

    def quat_at(self, t: float) -> np.ndarray:
        """The predicted attitude at ``t`` (nearest grid sample at or before ``t``)."""
        k = min(max(math.floor((t - self.t0) / self.dt + 1e-9), 0), len(self.quat) - 1)
        return self.quat[k]


def _rhs(w0, w1, w2, qw, qx, qy, qz, a, b, c):
    """Euler's equations and the quaternion kinematics: the rates of (omega, quat)."""
    return (
        a * w1 * w2,
        b * w2 * w0,
        c * w0 * w1,
        -0.5 * (qx * w0 + qy * w1 + qz * w2),
        0.5 * (qw * w0 + qy * w2 - qz * w1),
        0.5 * (qw * w1 + qz * w0 - qx * w2),
        0.5 * (qw * w2 + qx * w1 - qy * w0),
    )


def _propagate(out, w0, w1, w2, qw, qx, qy, qz, a, b, c, h):
    """Classic RK4 steps of ``h`` [s] from ``(omega, quat)`` into the rows of ``out`` (n+1,
    7) after its first, the quaternion renormalised after each step. Plain floats: numba
    compiles it where it is on (:mod:`~space_capture.jit`), to 1e-12 of the
    plain Python (numba's ``x**2`` is ``x*x``; libm's ``pow`` can differ by an ulp)."""
    h2 = 0.5 * h
    for k in range(1, out.shape[0]):
        p = _rhs(w0, w1, w2, qw, qx, qy, qz, a, b, c)
        q = _rhs(w0 + h2 * p[0], w1 + h2 * p[1], w2 + h2 * p[2], qw + h2 * p[3], qx + h2 * p[4], qy + h2 * p[5],
                 qz + h2 * p[6], a, b, c)  # fmt: skip
        r = _rhs(w0 + h2 * q[0], w1 + h2 * q[1], w2 + h2 * q[2], qw + h2 * q[3], qx + h2 * q[4], qy + h2 * q[5],
                 qz + h2 * q[6], a, b, c)  # fmt: skip
        s = _rhs(w0 + h * r[0], w1 + h * r[1], w2 + h * r[2], qw + h * r[3], qx + h * r[4], qy + h * r[5],
                 qz + h * r[6], a, b, c)  # fmt: skip
        w0 = w0 + h / 6.0 * (p[0] + 2 * q[0] + 2 * r[0] + s[0])
        w1 = w1 + h / 6.0 * (p[1] + 2 * q[1] + 2 * r[1] + s[1])
        w2 = w2 + h / 6.0 * (p[2] + 2 * q[2] + 2 * r[2] + s[2])
        qw = qw + h / 6.0 * (p[3] + 2 * q[3] + 2 * r[3] + s[3])
        qx = qx + h / 6.0 * (p[4] + 2 * q[4] + 2 * r[4] + s[4])
        qy = qy + h / 6.0 * (p[5] + 2 * q[5] + 2 * r[5] + s[5])
        qz = qz + h / 6.0 * (p[6] + 2 * q[6] + 2 * r[6] + s[6])
        norm = math.sqrt(qw**2 + qx**2 + qy**2 + qz**2)
        qw, qx, qy, qz = qw / norm, qx / norm, qy / norm, qz / norm
        out[k, 0], out[k, 1], out[k, 2] = w0, w1, w2
        out[k, 3], out[k, 4], out[k, 5], out[k, 6] = qw, qx, qy, qz


if numba is not None:
    _rhs = jit(_rhs)
    _propagate = jit(_propagate)


def predict_tumble(quat, omega, inertia, dt: float, n_steps: int, t0: float = 0.0) -> TumblePrediction:
    """Propagate the torque-free target ``n_steps`` steps of ``dt`` [s] from ``(quat, omega)``.

    ``inertia`` holds the principal moments (I_x, I_y, I_z) [kg m^2] of the body frame.
    """
    ix, iy, iz = (float(v) for v in inertia)
    if not (min(ix, iy, iz) > 0 and math.isfinite(ix + iy + iz)):
        raise ControllerError(f"predict_tumble: inertia={tuple(inertia)!r} must be 3 positive moments")
    a, b, c = (iy - iz) / ix, (iz - ix) / iy, (ix - iy) / iz
    y = [float(v) for v in omega] + [float(v) for v in quat]
    norm = math.sqrt(y[3] ** 2 + y[4] ** 2 + y[5] ** 2 + y[6] ** 2)
    if not (norm > 0 and math.isfinite(norm) and all(math.isfinite(v) for v in y[:3])):
        raise ControllerError(
            f"predict_tumble: quat={tuple(quat)!r} and omega={tuple(omega)!r} must "
            "be a non-zero quaternion and finite rates"
        )
    y[3:] = [v / norm for v in y[3:]]
    out = np.empty((n_steps + 1, 7))
    out[0] = y
    _propagate(out, y[0], y[1], y[2], y[3], y[4], y[5], y[6], a, b, c, float(dt))
    return TumblePrediction(t0=float(t0), dt=float(dt), quat=out[:, 3:], omega=out[:, :3])


def euler_acceleration(omega, inertia) -> np.ndarray:
    """``omega_dot`` of the torque-free body (eq. 20) [rad/s^2]."""
    w0, w1, w2 = np.asarray(omega, dtype=float).tolist()
    ix, iy, iz = np.asarray(inertia, dtype=float).tolist()
    return np.array([(iy - iz) / ix * w1 * w2, (iz - ix) / iy * w2 * w0, (ix - iy) / iz * w0 * w1])
