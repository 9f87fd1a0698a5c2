"""Closed-loop inverse kinematics (CLIK) as a torque policy (eqs. 24-33).

Primary task (eq. 26): ``qdd_P = J+ (xdd_d + K_D edot + K_P e - Jdot qdot)`` with
``J+ = J^T (J J^T)^-1`` (eq. 25) and ``e = x_d - x_e``. In the paper ``x_d`` is the capture
point; here a :mod:`~space_capture.controllers.trajectory` supplies ``x_d`` and its rates
(``"direct"``, the default, is the paper's).

Secondary task (eq. 29), exactly as printed:
``qdd_S = (I - J+ J)(lambda_dot + K_N edot_N) - (J+ Jdot J+ + Jdot+) J (lambda - qdot)``
with ``edot_N = (I - J+ J)(lambda - qdot)`` (eq. 28) and ``lambda = -d gamma / dq`` (eq. 30).
``Jdot+`` is the exact derivative of ``J+``; then ``J qdd_S = 0`` identically (the first
term lies in the null space, the second vanishes because ``Jdot J+ + J Jdot+ = 0``).

``lambda_dot`` is a central difference along the current motion: ``lambda`` at
``q +- h qdot`` with the obstacle points moved by ``+- h v_OP``, the weights and the
nearest-OP choice held (``h = fd_step`` [s]). The joint torques follow by inverse dynamics
on the controller's own model, ``tau = H (qdd_P + qdd_S) + C qdot``.

Near a singular ``J`` the paper's plain pseudo-inverse is used by default; when the
smallest singular value of ``J`` falls below ``singular_threshold`` the controller raises
:class:`SingularJacobianError` rather than return huge or NaN torques. ``damping > 0``
switches to damped least squares, ``J+ = J^T (J J^T + damping^2 I)^-1`` (then
``J qdd_S = 0`` holds only approximately).
"""

from __future__ import annotations

import numpy as np

from space_capture.controllers.base import Controller
from space_capture.controllers.kinematics import OwnModel
from space_capture.controllers.objectives import Objectives, Proximity
from space_capture.controllers.trajectory import make_trajectory
from space_capture.envs.observation import Observation
from space_capture.errors import ControllerError
from space_capture.rotations import quat_to_matrix


class SingularJacobianError(ControllerError):
    """The end-effector Jacobian is (near) singular and no damping was requested."""


def _gain(name: str, value, size: int, allow_zero: bool = False) -> np.ndarray:
    arr = np.broadcast_to(np.asarray(value, dtype=float), (size,)).copy() \
        if np.ndim(value) == 0 else np.asarray(value, dtype=float)
    if arr.shape != (size,) or not np.all(np.isfinite(arr)) or \
            np.any(arr < 0 if allow_zero else arr <= 0):
        sign = ">= 0" if allow_zero else "> 0"
        raise ControllerError(f"{name}={value!r} must be a finite scalar or {size} values {sign}")
    return arr


class CLIK(Controller):
    """Conventional CLIK with constant secondary-task weights.

    Args:
        kp: ``K_P`` [1/s^2], scalar or 3 values (diagonal).
        kd: ``K_D`` [1/s], scalar or 3 values.
        kn: ``K_N`` [1/s], null-space gain, scalar or 5 values.
        p: the joint-limit weights ``p_i`` of eq. 32 (scalar or 5 values, > 0).
        w: the collision weights ``w_jk`` of eq. 33 [m^2] (scalar or 3x2 values, > 0).
        damping: damped-least-squares factor [m]; 0 = the paper's plain pseudo-inverse.
        singular_threshold: smallest admissible singular value of ``J`` [m] when
            ``damping == 0``.
        fd_step: time step [s] of the central difference for ``lambda_dot``.
        model_error, model_error_seed, mass_scale: see :class:`OwnModel`.
        trajectory: the primary task's reference, ``"direct"`` (the paper: the capture
            point), ``"predictive"`` or a :class:`~space_capture.controllers.trajectory.Trajectory`.
        base: the servicer's base in the controller's model, ``"fixed"`` (the paper) or
            ``"free-floating"`` (:mod:`~space_capture.controllers.generalized`: the
            Generalized Jacobian and the reduced inverse dynamics replace ``J``, ``Jdot`` and
            eq. 10's ``H``, ``C``; the rest of the law is unchanged).
        jacobian: on the free-floating base, ``"generalized"`` or ``"fixed"`` (the ablation:
            the fixed-base model at the observed base position).
    """

    name = "clik"

    def __init__(self, kp=4.0, kd=4.0, kn=2.0, p=1.0, w=0.05, damping: float = 0.0,
                 singular_threshold: float = 1e-3, fd_step: float = 1e-4,
                 model_error: float = 0.0, model_error_seed: int = 0, mass_scale=None,
                 trajectory="direct", base: str = "fixed", jacobian: str = "generalized"):
        from space_capture.controllers.generalized import make_own_model

        self.kp = _gain("kp", kp, 3)
        self.kd = _gain("kd", kd, 3, allow_zero=True)
        self.kn = _gain("kn", kn, 5, allow_zero=True)
        self.p = _gain("p", p, 5)
        self.w = _gain("w", np.asarray(w, dtype=float).reshape(-1) if np.ndim(w) else w, 6).reshape(3, 2)
        for name, v in (("damping", damping), ("singular_threshold", singular_threshold)):
            if not (np.isfinite(v) and v >= 0):
                raise ControllerError(f"{name}={v!r} must be finite and >= 0")
        if not (np.isfinite(fd_step) and 0 < fd_step <= 0.01):
            raise ControllerError(f"fd_step={fd_step!r} must be in (0, 0.01] s")
        self.damping = float(damping)
        self.singular_threshold = float(singular_threshold)
        self.fd_step = float(fd_step)
        self.own: OwnModel = make_own_model(base, jacobian, model_error=model_error,
                                            model_error_seed=model_error_seed, mass_scale=mass_scale)
        self.trajectory = make_trajectory(trajectory)
        self.objectives = Objectives(self.own, barrier_onset=self.trajectory.barrier_onset)
        self.diagnostics: dict = {}

    def reset(self, scenario=None) -> None:
        """Start an episode: the trajectory re-plans from the first observation."""
        self.trajectory.reset(scenario, self.own)

    @classmethod
    def from_weights(cls, path, **kwargs) -> "CLIK":
        """CLIK with tuned constant weights from a file written by ``train --problem clik-weights``."""
        from space_capture.controllers.genes import load_clik_weights

        p, w, meta = load_clik_weights(path)
        ctrl = cls(p=p, w=w, **kwargs)
        ctrl.name, ctrl.meta = "clik-tuned", meta
        return ctrl

    # -- weights: constant here, fuzzy in FISCLIK --------------------------------------------
    def weights(self, obs: Observation, prox: Proximity) -> tuple[np.ndarray, np.ndarray]:
        """``(p, w)``: the weights of eqs. 32-33 for this step."""
        return self.p, self.w

    # -- the control law --------------------------------------------------------------------
    def pseudo_inverse(self, J: np.ndarray, Jdot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``J+`` (eq. 25, or damped) and its exact time derivative."""
        JJt = J @ J.T
        if self.damping > 0:
            JJt = JJt + self.damping**2 * np.eye(3)
        else:
            smin = np.sqrt(max(np.linalg.eigvalsh(JJt)[0], 0.0))
            if not smin >= self.singular_threshold:
                raise (self.own.singular_error or SingularJacobianError)(
                    f"{self.own.jacobian_name} is singular: smallest singular value {smin:.3g} m "
                    f"< singular_threshold={self.singular_threshold}; use damping > 0")
        A = np.linalg.inv(JJt)
        pinv = J.T @ A
        pinv_dot = Jdot.T @ A - pinv @ (Jdot @ J.T + J @ Jdot.T) @ A
        return pinv, pinv_dot

    def accelerations(self, o: Observation) -> tuple[np.ndarray, np.ndarray]:
        """``(qdd_P, qdd_S)`` of eqs. 26 and 29 for a parsed observation."""
        own, obj = self.own, self.objectives
        q, qdot = o.q, o.qdot
        own.observe(o)  # the free-floating base's position (a no-op on the fixed base)
        own.set_state(q, qdot)
        J, Jdot = own.ee_jacobian(), own.ee_jacobian_dot()
        x_d, xdot_d, xddot_d = self.trajectory(o)
        e = x_d - own.ee_position()
        edot = xdot_d - J @ qdot
        R = quat_to_matrix(o.target_quat)
        op_pos, op_vel = obj.target_ops(o.target_position, R, o.target_omega)
        prox = obj.proximity(qdot, op_pos, op_vel)
        p, w = self.weights(o, prox)
        pinv, pinv_dot = self.pseudo_inverse(J, Jdot)
        qdd_p = pinv @ (xddot_d + self.kd * edot + self.kp * e - Jdot @ qdot)
        h = self.fd_step
        align = self.trajectory.alignment(o)
        if align is None:
            fwd = back = cur = None
        else:  # the face normal moves with the target: n(t +- h) = n +- h ndot
            (n, ndot, k) = align
            cur, fwd, back = (n, k), (n + h * ndot, k), (n - h * ndot, k)
        lam = -obj.gradient(q, p, prox.op, w, cur)
        lam_dot = -(obj.gradient(q + h * qdot, p, prox.op + h * prox.op_vel, w, fwd)
                    - obj.gradient(q - h * qdot, p, prox.op - h * prox.op_vel, w, back)) / (2 * h)
        N = np.eye(5) - pinv @ J
        err_n = N @ (lam - qdot)
        qdd_s = N @ (lam_dot + self.kn * err_n) - (pinv @ Jdot @ pinv + pinv_dot) @ J @ (lam - qdot)
        self.diagnostics = {"cp_op_distances": prox.distance, "cp_op_rates": prox.rate,
                            "op_index": prox.op_index, "p": np.array(p), "w": np.array(w),
                            "lambda": lam, "lambda_dot": lam_dot,
                            "qdd_primary": qdd_p, "qdd_secondary": qdd_s, "x_d": x_d,
                            **self.trajectory.info}
        own.set_state(q, qdot)  # the gradients moved the model; restore for inverse dynamics
        return qdd_p, qdd_s

    def __call__(self, observation) -> np.ndarray:
        o = Observation.parse(observation)
        qdd_p, qdd_s = self.accelerations(o)
        tau = self.own.inverse_dynamics(qdd_p + qdd_s)
        if not np.all(np.isfinite(tau)):
            raise ControllerError(f"{self.name}: non-finite torques {tau!r} at q={o.q!r}")
        return tau
