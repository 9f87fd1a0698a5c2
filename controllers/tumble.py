"""Prediction of the target's torque-free tumble (eq. 20) from one observation.

Euler's equations ``I omega_dot = (I omega) x omega`` with the attitude kinematics
``q_dot = 1/2 q (0, omega)`` (body rates, quaternion (w, x, y, z)), integrated by classic
RK4 in plain floats: a 30 s horizon at 0.1 s costs about a millisecond, cheap enough to
re-plan whenever the prediction drifts. The principal moments are the controller's own
model of the target (:class:`~space_capture.controllers.kinematics.OwnModel`), so its
``model_error`` reaches the prediction too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from space_capture.errors import ControllerError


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


def _rhs(y, a, b, c):
    w0, w1, w2, qw, qx, qy, qz = y
    return (
        a * w1 * w2,
        b * w2 * w0,
        c * w0 * w1,
        -0.5 * (qx * w0 + qy * w1 + qz * w2),
        0.5 * (qw * w0 + qy * w2 - qz * w1),
        0.5 * (qw * w1 + qz * w0 - qx * w2),
        0.5 * (qw * w2 + qx * w1 - qy * w0),
    )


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
    h, h2 = dt, 0.5 * dt
    for k in range(1, n_steps + 1):
        k1 = _rhs(y, a, b, c)
        k2 = _rhs([yi + h2 * ki for yi, ki in zip(y, k1, strict=True)], a, b, c)
        k3 = _rhs([yi + h2 * ki for yi, ki in zip(y, k2, strict=True)], a, b, c)
        k4 = _rhs([yi + h * ki for yi, ki in zip(y, k3, strict=True)], a, b, c)
        y = [yi + h / 6.0 * (p + 2 * q + 2 * r + s) for yi, p, q, r, s in zip(y, k1, k2, k3, k4, strict=True)]
        norm = math.sqrt(y[3] ** 2 + y[4] ** 2 + y[5] ** 2 + y[6] ** 2)
        y[3:] = [v / norm for v in y[3:]]
        out[k] = y
    return TumblePrediction(t0=float(t0), dt=float(dt), quat=out[:, 3:], omega=out[:, :3])


def euler_acceleration(omega, inertia) -> np.ndarray:
    """``omega_dot`` of the torque-free body (eq. 20) [rad/s^2]."""
    w0, w1, w2 = (float(v) for v in omega)
    ix, iy, iz = (float(v) for v in inertia)
    return np.array([(iy - iz) / ix * w1 * w2, (iz - ix) / iy * w2 * w0, (ix - iy) / iz * w0 * w1])
