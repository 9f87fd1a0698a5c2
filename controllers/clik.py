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

The kinematics (``J``, ``Jdot``, link 2's frames) and the inverse dynamics come from
MuJoCo on the controller's own model; with numba installed the arithmetic between them
runs as the compiled kernels of :mod:`~space_capture.controllers.clik_jit` (the same
equations, held to the numpy path below by ``tests/test_clik_jit.py``).
"""

from __future__ import annotations

import copy
import functools
from collections.abc import Callable
from typing import Any

import numpy as np

from space_capture.checks import is_real, short_repr
from space_capture.controllers import clik_jit, step_jit
from space_capture.controllers.base import Controller
from space_capture.controllers.kinematics import Link2Frames, OwnModel, RowModels
from space_capture.controllers.objectives import N_NEAREST, Objectives, Proximity
from space_capture.controllers.trajectory import Direct, make_trajectory
from space_capture.envs.observation import OBS_BOUND, OBS_DIM, OBS_DIM_FLOATING, SLICES, Observation
from space_capture.envs.scenario import Scenario
from space_capture.errors import ControllerError

#: the largest damped-least-squares factor [m] (the arm's links are about a metre long)
MAX_DAMPING = 1e6


class SingularJacobianError(ControllerError):
    """The end-effector Jacobian is (near) singular and no damping was requested."""


def _gain(name: str, value, size: int, allow_zero: bool = False, shape: tuple | None = None) -> np.ndarray:
    """A gain given as a scalar or ``size`` values (flat, or of ``shape``), each a finite
    real number (not a string or a bool), > 0 (or >= 0); else a one-line ControllerError."""
    sign = ">= 0" if allow_zero else "> 0"
    wrong = ControllerError(f"{name}={short_repr(value)} must be a finite scalar or {size} values {sign}")
    try:
        given = np.asarray(value, dtype=object)  # any nesting; ragged fails here
    except (TypeError, ValueError):
        raise wrong from None
    if given.shape not in ((), (size,), shape) or not all(is_real(v) for v in given.reshape(-1)):
        raise wrong
    arr = np.broadcast_to(given.astype(float), (size,)).copy() if given.ndim == 0 else given.astype(float).reshape(-1)
    if np.any(arr < 0 if allow_zero else arr <= 0):
        raise wrong
    return arr


class CLIK(Controller):
    """Conventional CLIK with constant secondary-task weights.

    Args:
        kp: ``K_P`` [1/s^2], scalar or 3 values (diagonal).
        kd: ``K_D`` [1/s], scalar or 3 values.
        kn: ``K_N`` [1/s], null-space gain, scalar or 5 values.
        p: the joint-limit weights ``p_i`` of eq. 32 (scalar or 5 values, > 0).
        w: the collision weights ``w_jk`` of eq. 33 [m^2] (scalar or 3x2 values, > 0).
        damping: damped-least-squares factor [m], at most :data:`MAX_DAMPING`; 0 = the
            paper's plain pseudo-inverse.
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

    def __init__(
        self,
        kp=4.0,
        kd=4.0,
        kn=2.0,
        p=1.0,
        w=0.05,
        damping: float = 0.0,
        singular_threshold: float = 1e-3,
        fd_step: float = 1e-4,
        model_error: float = 0.0,
        model_error_seed: int = 0,
        mass_scale=None,
        trajectory="direct",
        base: str = "fixed",
        jacobian: str = "generalized",
    ):
        from space_capture.controllers.generalized import make_own_model

        self.kp = _gain("kp", kp, 3)
        self.kd = _gain("kd", kd, 3, allow_zero=True)
        self.kn = _gain("kn", kn, 5, allow_zero=True)
        self.p = _gain("p", p, 5)
        self.w = _gain("w", w, 6, shape=(3, 2)).reshape(3, 2)
        for name, v in (("damping", damping), ("singular_threshold", singular_threshold)):
            if not (is_real(v) and v >= 0):
                raise ControllerError(f"{name}={v!r} must be finite and >= 0")
        if damping > MAX_DAMPING:  # past it (J J^T)'s inverse would overflow: the arm is ~1 m
            raise ControllerError(f"damping={damping!r} must be <= {MAX_DAMPING:g} m")
        if not (is_real(fd_step) and 0 < fd_step <= 0.01):
            raise ControllerError(f"fd_step={fd_step!r} must be in (0, 0.01] s")
        self.damping = float(damping)
        self.singular_threshold = float(singular_threshold)
        self.fd_step = float(fd_step)
        self.own: OwnModel = make_own_model(
            base, jacobian, model_error=model_error, model_error_seed=model_error_seed, mass_scale=mass_scale
        )
        self._models = RowModels(self.own)
        self.trajectory = make_trajectory(trajectory)
        self.objectives = Objectives(self.own, barrier_onset=self.trajectory.barrier_onset)
        self._diagnostics: dict | Callable[[], dict] = {}
        self.row_errors: list = []

    @property
    def diagnostics(self) -> dict:
        """The last step's intermediate quantities (``cp_op_distances``, ``p``, ``w``,
        ``lambda``, the trajectory's ``info`` entries, ...), per row for n rows; gathered
        when first read after the step (a training rollout never reads them)."""
        if callable(self._diagnostics):
            self._diagnostics = self._diagnostics()
        return self._diagnostics

    @diagnostics.setter
    def diagnostics(self, value: dict | Callable[[], dict]) -> None:
        self._diagnostics = value

    def reset(self, scenario=None) -> None:
        """Start an episode: the trajectory re-plans from the first observation.

        ``scenario`` is one scenario (any number of rows follows it) or a list/tuple of n
        scenarios, one per row of the (n, 35) observations to come; each row then has its
        own copy of the trajectory (the predictive planner is stateful per episode).
        """
        rows = scenario if isinstance(scenario, (list, tuple)) else [scenario]
        if not all(s is None or isinstance(s, Scenario) for s in rows):
            raise ControllerError(
                f"reset: scenario={short_repr(scenario)} must be None, a Scenario or a list of them "
                "(load_scenario gives one from a name or a file)"
            )
        if isinstance(scenario, (list, tuple)):
            if not scenario:
                raise ControllerError("reset: scenarios=[] must hold at least one scenario")
            self._scenario, self._shared = None, False
            self._rows = [self.trajectory] + [copy.copy(self.trajectory) for _ in scenario[1:]]
            for traj, s in zip(self._rows, scenario, strict=True):
                traj.reset(s, self.own)
        else:
            self._scenario, self._shared = scenario, True
            self.trajectory.reset(scenario, self.own)
            self._rows = [self.trajectory]
        self._steps = 0

    def narrowed(self, rows) -> CLIK:
        """This controller for rows ``rows`` (indices into its current rows, in order) of a
        batched episode: a shallow copy that keeps those rows' trajectories and per-row
        weights (and Lambda, :class:`~space_capture.controllers.fis_clik.FISCLIK`), so that
        observations of ``len(rows)`` rows continue their episodes. ``self`` is unchanged.
        :func:`~space_capture.rollout.rollout_batch` drops the rows that end with it."""
        idx = np.asarray(rows, dtype=int).reshape(-1)
        new = copy.copy(self)
        trajectories = getattr(self, "_rows", None)
        if trajectories is not None and len(trajectories) > 1:  # one per row (else one for all)
            new._rows = [trajectories[i] for i in idx]
        for name, ndim in (("p", 1), ("w", 2)):  # the weights where they are given per row
            value = getattr(self, name)
            if np.ndim(value) > ndim:
                setattr(new, name, value[idx])
        return new

    def _trajectories(self, n: int) -> list:
        """The n rows' trajectories; after ``reset(scenario)`` with one scenario they are made
        at the first step (the direct trajectory is stateless and serves any n)."""
        rows = getattr(self, "_rows", None)
        if rows is None:  # no reset: the predictive planner raises its own error at n = 1
            if n > 1 and not isinstance(self.trajectory, Direct):
                raise ControllerError(f"{self.name}: call reset(scenario) or reset(scenarios) before the first step")
            rows = [self.trajectory]
        if len(rows) == n:
            return rows
        if isinstance(self.trajectory, Direct):
            return [self.trajectory] * n
        if not (self._shared and self._steps == 0):
            raise ControllerError(
                f"{self.name}: {n} observation rows, but the episode has {len(rows)}; "
                f"call reset(scenarios) with one scenario per row"
            )
        self._rows = [self.trajectory] + [copy.copy(self.trajectory) for _ in range(n - 1)]
        for traj in self._rows[1:]:
            traj.reset(self._scenario, self.own)
        return self._rows

    @classmethod
    def from_weights(cls, path, **kwargs) -> CLIK:
        """CLIK with tuned constant weights from a file written by ``train --problem clik-weights``."""
        from space_capture.controllers.genes import load_clik_weights

        p, w, meta = load_clik_weights(path)
        ctrl = cls(p=p, w=w, **kwargs)
        ctrl.name, ctrl.meta = "clik-tuned", meta  # type: ignore[attr-defined]  # meta only on tuned CLIK
        return ctrl

    # -- weights: constant here, fuzzy in FISCLIK --------------------------------------------
    def weights(self, obs: Observation, prox: Proximity) -> tuple[np.ndarray, np.ndarray]:
        """``(p, w)``: the weights of eqs. 32-33 for this step ((5,), (3, 2), or with the
        leading axis of ``p`` and ``w`` where they are given per row)."""
        return self.p, self.w

    # -- the control law --------------------------------------------------------------------
    def pseudo_inverse(self, J: np.ndarray, Jdot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``J+`` (eq. 25, or damped) and its exact time derivative, for ``J`` (3, 5) or
        (n, 3, 5); raises :class:`SingularJacobianError` where ``J`` is singular."""
        pinv, pinv_dot, smin = self._pseudo_inverse_rows(
            np.asarray(J)[None] if np.ndim(J) == 2 else J, np.asarray(Jdot)[None] if np.ndim(J) == 2 else Jdot
        )
        bad = self._singular(smin)
        if bad is not None:
            raise (self.own.singular_error or SingularJacobianError)(next(m for m in bad if m))
        return (pinv[0], pinv_dot[0]) if np.ndim(J) == 2 else (pinv, pinv_dot)

    def _singular(self, smin) -> list | None:
        """Per row, the singular-Jacobian message or None; None where every row is regular."""
        if self.damping > 0 or np.all(smin >= self.singular_threshold):
            return None
        return [
            None
            if s >= self.singular_threshold
            else f"{self.own.jacobian_name} is singular: smallest singular value {s:.3g} m "
            f"< singular_threshold={self.singular_threshold}; use damping > 0"
            for s in smin
        ]

    def _pseudo_inverse_rows(self, J, Jdot):
        """``J+``, its rate (n, 5, 3) and the smallest singular value of each ``J`` [m]."""
        Jt, Jdot_t = np.swapaxes(J, 1, 2), np.swapaxes(Jdot, 1, 2)
        JJt = J @ Jt
        if self.damping > 0:
            JJt = JJt + self.damping**2 * np.eye(3)
            smin = np.full(len(J), np.inf)
        else:
            smin = np.sqrt(np.maximum(np.linalg.eigvalsh(JJt)[:, 0], 0.0))
            regular = smin >= self.singular_threshold
            if not regular.all():  # a singular row is reported, not inverted
                JJt = np.where(regular[:, None, None], JJt, np.eye(3))
        A = np.linalg.inv(JJt)
        pinv = Jt @ A
        pinv_dot = Jdot_t @ A - pinv @ (Jdot @ Jt + J @ Jdot_t) @ A
        return pinv, pinv_dot, smin

    def accelerations(self, o: Observation) -> tuple[np.ndarray, np.ndarray]:
        """``(qdd_P, qdd_S)`` of eqs. 26 and 29 for a parsed observation ((5,) each), or for
        one whose fields have a leading axis of n rows ((n, 5) each; singular rows NaN)."""
        if np.ndim(o.q) == 1:
            qdd_p, qdd_s = self._one_row(_as_rows(o))
            return qdd_p[0], qdd_s[0]
        qdd_p, qdd_s, self.diagnostics, _ = self._accelerations_rows(o, self._trajectories(len(o.q)))
        return qdd_p, qdd_s

    def _one_row(self, rows: Observation) -> tuple[np.ndarray, np.ndarray]:
        """The law for one row, raising where the batch would report the row."""
        qdd_p, qdd_s, diag, errors = self._accelerations_rows(rows, self._trajectories(1))
        if errors[0]:
            raise (self.own.singular_error or SingularJacobianError)(errors[0])
        self.diagnostics = _first_row(diag)
        return qdd_p, qdd_s

    def _accelerations_rows(self, o: Observation, trajectories: list):
        """The control law for n rows at once: ``(qdd_P, qdd_S, diagnostics, errors)``;
        compiled as one call (:mod:`~space_capture.controllers.step_jit`) where it applies."""
        fused = self._fused_step(o)
        return self._diagnosed(fused if fused is not None else self._law_rows(o, trajectories), trajectories)

    def _fused_step(self, o: Observation) -> tuple | None:
        """:meth:`_law_rows`' values from the one compiled step, or None where it does not
        apply (no numba, a free-floating base, the predictive trajectory, weights it does
        not take: :meth:`_fused_weights`)."""
        if not (step_jit.active() and isinstance(self.trajectory, Direct) and self.own.base == "fixed"):
            return None
        if o.q.dtype != np.float64 or o.qdot.dtype != np.float64:  # q +- h qdot rounded in another type
            return None
        weights = self._fused_weights(len(o.q))
        # weights of another shape than the CP-OP pairs': the general path's arithmetic or error
        if weights is None or len(self.objectives.cp_local) * N_NEAREST != weights[3].shape[1]:
            return None
        chain = self._models.constants()
        if chain is None:
            return None
        H, bias, prox, p, w, out = step_jit.step(self, o, chain, weights)
        self._models.keep(o.q, o.qdot, H, bias)  # for inverse_dynamics
        self._steps = getattr(self, "_steps", 0) + 1
        return out[:, 0], out[:, 1], out[:, 2], out[:, 3], out[:, 4, 0].copy(), Proximity(*prox), p, w, o.capture_pos

    def _fused_weights(self, n: int) -> tuple | None:
        """The weights as :func:`~space_capture.controllers.step_jit.step` takes them,
        ``(fuzzy, fis, p0, w0)``: CLIK's constant ones (given once or per row), or None
        where a subclass computes its own (FIS+CLIK: its override) or their shapes are
        wrong (the general path then names them)."""
        if getattr(self.weights, "__func__", None) is not CLIK.weights:  # a subclass's or an instance's own
            return None
        p, w = np.asarray(self.p, dtype=float), np.asarray(self.w, dtype=float)
        if p.shape not in ((5,), (n, 5)) or w.shape not in ((3, 2), (n, 3, 2)):
            return None
        return False, step_jit.NO_FIS, np.ascontiguousarray(p.reshape(-1, 5)), np.ascontiguousarray(w.reshape(-1, 6))

    def _law_rows(self, o: Observation, trajectories: list) -> tuple:
        """The law kernel by kernel (compiled) or in numpy: ``(qdd_P, qdd_S, lambda,
        lambda_dot, smallest singular values, proximity, p, w, x_d)`` of the n rows."""
        own, obj, rows = self.own, self.objectives, self._models
        n = len(o.q)
        q, qdot = o.q, o.qdot
        singles = (
            [_row(o, i) for i in range(n)] if not isinstance(self.trajectory, Direct) or own.base != "fixed" else None
        )
        kin = rows.states(q, qdot, None if singles is None else singles.__getitem__)
        J, Jdot = kin.J, kin.Jdot
        if isinstance(self.trajectory, Direct):
            singles = None
        if singles is None:
            x_d, xdot_d, xddot_d = o.capture_pos, o.capture_vel, o.capture_acc
        else:
            refs = [tr(oi) for tr, oi in zip(trajectories, singles, strict=True)]
            x_d, xdot_d, xddot_d = (np.array([r[k] for r in refs], dtype=float) for k in range(3))
        self._steps = getattr(self, "_steps", 0) + 1
        jit = clik_jit.ENABLED
        if jit:  # the same arithmetic, compiled (controllers.clik_jit)
            prox = clik_jit.proximity(obj, o, kin.link2)
        else:
            R = quat_to_matrix_rows(o.target_quat)
            op_pos, op_vel = obj.target_ops(o.target_position, R, o.target_omega)
            prox = obj.proximity(qdot, op_pos, op_vel, kin.link2.points(obj.cp_local))
        p, w = self.weights(o, prox)
        p, w = _per_row("p", p, n, (5,)), _per_row("w", w, n, (3, 2))
        h = self.fd_step
        aligns = (
            [None] * n if singles is None else [tr.alignment(oi) for tr, oi in zip(trajectories, singles, strict=True)]
        )
        aims = [None] * n if singles is None else [tr.aim(oi) for tr, oi in zip(trajectories, singles, strict=True)]
        # the face normal moves with the target: n(t +- h) = n +- h ndot; an aim pose is fixed
        cur = [None if a is None else (a[0], a[2]) for a in aligns]
        fwd = [None if a is None else (a[0] + h * a[1], a[2]) for a in aligns]
        back = [None if a is None else (a[0] - h * a[1], a[2]) for a in aligns]
        # eq. 30's lambda at q, and at q +- h qdot for its rate by central differences: the
        # three gradients as one batch of 3n rows (each row's arithmetic is its own)
        qf, qb = q + h * qdot, q - h * qdot
        frames = Link2Frames.concatenate([kin.link2, rows.link2_frames(np.concatenate([qf, qb]))])
        if jit:
            extra = None
            if any(a is not None for a in aims):
                extra = obj.grad_aim_rows(np.concatenate([q, qf, qb]), aims * 3)
            qdd_p, qdd_s, lam, lam_dot, smin = clik_jit.law(
                self, q, qdot, kin, frames, (x_d, xdot_d, xddot_d), prox, p, w, cur + fwd + back, extra
            )
        else:
            e = x_d - kin.ee
            edot = xdot_d - _mv(J, qdot)
            pinv, pinv_dot, smin = self._pseudo_inverse_rows(J, Jdot)
            qdd_p = _mv(pinv, xddot_d + self.kd * edot + self.kp * e - _mv(Jdot, qdot))
            g = obj.gradient_rows(
                np.concatenate([q, qf, qb]),
                np.concatenate([p, p, p]),
                np.concatenate([prox.op, prox.op + h * prox.op_vel, prox.op - h * prox.op_vel]),
                np.concatenate([w, w, w]),
                frames,
                cur + fwd + back,
                aims * 3,
            )
            lam = -g[:n]
            lam_dot = -(g[n : 2 * n] - g[2 * n :]) / (2 * h)
            N = np.eye(5) - pinv @ J
            err_n = _mv(N, lam - qdot)
            qdd_s = _mv(N, lam_dot + self.kn * err_n) - _mv((pinv @ Jdot @ pinv + pinv_dot) @ J, lam - qdot)
        return qdd_p, qdd_s, lam, lam_dot, smin, prox, p, w, x_d

    def _diagnosed(self, law: tuple, trajectories: list) -> tuple:
        """``(qdd_P, qdd_S, diagnostics, errors)`` of the law's values (:meth:`_law_rows`)."""
        qdd_p, qdd_s, lam, lam_dot, smin, prox, p, w, x_d = law
        infos = _infos(trajectories)
        diag = {
            "cp_op_distances": prox.distance,
            "cp_op_rates": prox.rate,
            "op_index": prox.op_index,
            "p": np.array(p),
            "w": np.array(w),
            "lambda": lam,
            "lambda_dot": lam_dot,
            "qdd_primary": qdd_p,
            "qdd_secondary": qdd_s,
            "x_d": x_d,
            **{k: [info[k] for info in infos] for k in infos[0]},
        }
        return qdd_p, qdd_s, diag, self._singular(smin) or [None] * len(qdd_p)

    def __call__(self, observation) -> np.ndarray:
        """Torques [N m]: (5,) for an observation (35,), (n, 5) for observations (n, 35).

        For one observation a singular Jacobian raises :class:`SingularJacobianError` and
        non-finite torques raise :class:`ControllerError`. For n rows nothing is raised
        for a bad row: its torques are NaN and ``row_errors[i]`` holds ``"<error class>:
        <message>"`` (else None), as :func:`~space_capture.rollout.rollout_batch` reports a
        list of single controllers; ``diagnostics`` then holds every entry with a leading n axis (the
        trajectory's ``info`` entries as lists of n).
        """
        try:
            if np.iscomplexobj(observation):  # float64 would drop the imaginary parts, with a warning
                raise TypeError
            arr = np.asarray(observation, dtype=np.float64)
        except (TypeError, ValueError):
            raise ControllerError(
                f"observation={short_repr(observation, 80)}: must be numbers, shape ({OBS_DIM},) or (n, {OBS_DIM})"
            ) from None
        if arr.ndim and arr.shape[-1] == OBS_DIM_FLOATING and self.own.base == "fixed":
            # its base_pos and base_vel would go unread: a free-floating env needs its own controller
            raise ControllerError(
                f"{self.name}: a fixed-base controller got the free-floating observation ({OBS_DIM_FLOATING} "
                "entries, base_pos and base_vel); make it with base='free-floating'"
            )
        if arr.ndim == 1:  # the one-row case, raising instead of reporting
            o, errors = parse_rows(arr[None], arr.shape)
            if errors[0]:
                raise ControllerError(errors[0].split(": ", 1)[1])
            # an overflow (absurd gains, a runaway state) is the error below, not also a warning
            with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
                qdd_p, qdd_s = self._one_row(o)
                tau = self._models.inverse_dynamics(qdd_p + qdd_s)[0]
            self.row_errors = [None]
            if not np.all(np.isfinite(tau)):
                raise ControllerError(self._non_finite(tau, o.q[0]))
            return tau
        o, errors = parse_rows(arr)
        n = len(arr)
        # the good rows, or None where every row's observation is good (the common case)
        good = np.array([e is None for e in errors]) if any(errors) else None
        if good is not None and not good.any():
            self.diagnostics, self.row_errors = {}, errors
            return np.full((n, 5), np.nan)
        trajectories = self._trajectories(n)
        if good is None:
            sub, ctrl = o, self
        else:  # the good rows' own Lambda and weights where they are per row
            keep = np.flatnonzero(good)
            sub, ctrl, trajectories = o.map(lambda a: a[good]), self.narrowed(keep), [trajectories[i] for i in keep]
        # a row's NaN (a CP on an OP, a runaway state) is that row's error, not the batch's
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            qdd_p, qdd_s, diag, errs = ctrl._accelerations_rows(sub, trajectories)
            tau_good = ctrl._models.inverse_dynamics(qdd_p + qdd_s)
        self._steps = ctrl._steps
        rows = np.ones(n, dtype=bool) if good is None else good
        # placed into all rows when first read (a training rollout never reads them); a
        # partial of a module function, so that the controller still pickles
        self.diagnostics = functools.partial(_scatter, diag, rows)
        finite = np.isfinite(tau_good).all(axis=1)
        self.row_errors = errors
        if good is None and finite.all() and not any(errs):  # every row's torques
            return tau_good
        tau = np.full((n, 5), np.nan)
        singular = (self.own.singular_error or SingularJacobianError).__name__
        for i, msg, t, ok in zip(np.flatnonzero(rows), errs, tau_good, finite, strict=True):
            if msg is not None:
                msg = f"{singular}: {msg}"
            elif not ok:
                msg = f"ControllerError: {self._non_finite(t, o.q[i])}"
            errors[i] = msg
            tau[i] = np.nan if msg else t
        return tau

    def _non_finite(self, tau, q) -> str:
        """The message of a row's non-finite torques, on one line."""
        return f"{self.name}: non-finite torques {short_repr(tau, 300)} at q={short_repr(q, 300)}"


def _infos(trajectories: list) -> list[dict]:
    """The rows' trajectory ``info`` now: read once for rows that all fly the stateless
    direct trajectory (its ``info`` is the same for every row and step)."""
    if all(type(t) is Direct for t in trajectories):
        return [trajectories[0].info] * len(trajectories)
    return [tr.info for tr in trajectories]


def _mv(A: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Row-wise matrix-vector products: (n, a, b) times (n, b) -> (n, a)."""
    return (A @ x[:, :, None])[:, :, 0]


def _per_row(name: str, value, n: int, shape: tuple) -> np.ndarray:
    """A weight given once (``shape``) or per row ((n,) + ``shape``), as (n,) + ``shape``."""
    arr = np.asarray(value, dtype=float)
    if arr.shape == shape:
        return arr[None].repeat(n, axis=0)
    if arr.shape != (n, *shape):
        raise ControllerError(f"{name} has shape {arr.shape}; {n} observation rows need {shape} or {(n, *shape)}")
    return arr


def _as_rows(o: Observation) -> Observation:
    return o.map(lambda a: np.asarray(a)[None])


def _row(o: Observation, i: int) -> Observation:
    return o.map(lambda a: a[i])


def _first_row(diag: dict) -> dict:
    return {k: v[0] for k, v in diag.items()}


def _scatter(diag: dict, good: np.ndarray) -> dict:
    """Diagnostics of the good rows placed into all rows (NaN / None for the others)."""
    idx = np.flatnonzero(good)
    out = {}
    for k, v in diag.items():
        if isinstance(v, list):
            full: Any = [None] * len(good)
            for i, x in zip(idx, v, strict=True):
                full[i] = x
        else:
            v = np.asarray(v)
            full = np.full(
                (len(good), *v.shape[1:]),
                -1 if v.dtype.kind == "i" else np.nan,
                dtype=v.dtype if v.dtype.kind == "i" else float,
            )
            full[idx] = v
        out[k] = full
    return out


def parse_rows(arr: np.ndarray, shown=None) -> tuple[Observation, list]:
    """Observations (n, 35) as an :class:`Observation` with (n, k) fields, and per row the
    error message of a non-finite observation (else None)."""
    if arr.ndim != 2 or arr.shape[1] not in (OBS_DIM, OBS_DIM_FLOATING) or len(arr) == 0:
        raise ControllerError(
            f"observation must have shape ({OBS_DIM},) or (n, {OBS_DIM}), or "
            f"{OBS_DIM_FLOATING} entries for the free-floating base, got {shown or arr.shape}"
        )
    slices = _slices(arr.shape[1])
    # within the env's observation bound (no state of the env lies past it, and the algebra
    # would overflow); NaN and inf fail the comparison too
    bounded = np.abs(arr).max() <= OBS_BOUND  # NaN fails it too
    quat = arr[:, _QUAT]
    attitude = np.einsum("ij,ij->i", quat, quat) >= 1e-12
    errors: list[str | None] = [None] * len(arr)
    if not (bounded and attitude.all()):
        within = np.abs(arr) <= OBS_BOUND
        for i in np.flatnonzero(~within.all(axis=1)):
            bad = [n for n, s in slices.items() if not within[i, s].all()]
            errors[i] = (
                f"ControllerError: observation fields {bad} hold non-finite values or values past ±{OBS_BOUND:g}"
            )
        for i in np.flatnonzero(~attitude):
            errors[i] = errors[i] or "ControllerError: observation field target_quat is no attitude (its norm is 0)"
    return Observation(**{name: arr[:, s] for name, s in slices.items()}), errors


_QUAT = SLICES["target_quat"]


@functools.cache
def _slices(width: int) -> dict:
    """The observation's fields that an observation of ``width`` entries holds."""
    return {n: s for n, s in SLICES.items() if s.stop <= width}


def quat_to_matrix_rows(quat: np.ndarray) -> np.ndarray:
    """DCMs (n, 3, 3) of quaternions (n, 4) (w, x, y, z), each normalised first:
    ``C = (w^2 - v.v) I + 2 v v^T + 2 w [v]x``."""
    quat = np.asarray(quat, dtype=float)
    u = quat / np.sqrt(np.einsum("ni,ni->n", quat, quat))[:, None]
    w, v = u[:, 0, None, None], u[:, 1:]
    return (
        2.0 * v[:, :, None] * v[:, None, :]
        + (w * w - np.einsum("ni,ni->n", v, v)[:, None, None]) * _EYE
        + 2.0 * w * np.einsum("ijk,nk->nij", _SKEW, v)
    )


_EYE = np.eye(3)
#: [v]x = _SKEW . v: -epsilon_ijk
_SKEW = np.zeros((3, 3, 3))
_SKEW[2, 1, 0] = _SKEW[0, 2, 1] = _SKEW[1, 0, 2] = 1.0
_SKEW[1, 2, 0] = _SKEW[2, 0, 1] = _SKEW[0, 1, 2] = -1.0
