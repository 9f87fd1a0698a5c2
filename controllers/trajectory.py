"""Desired trajectories ``(x_d, xdot_d, xddot_d)`` for CLIK's primary task (eq. 26).

* :class:`Direct` is the paper: ``x_d`` is the capture point ``r_C`` itself (eq. 26 with
  ``x_d = r_C``), with its velocity and acceleration from the observation.
* :class:`Predictive` (beyond the paper) captures across the tumbling envelope without
  touching the target. It predicts the torque-free tumble (eq. 20,
  :mod:`~space_capture.controllers.tumble`) with the controller's own model of the target,
  finds the earliest capture window (:mod:`space_capture.envs.window`), holds a pose that
  is safe whatever the target's attitude until then, and approaches along the face
  normal: first to a standoff point above the capture face, synchronised with the tumble,
  then down the normal to the capture point, arriving with its position and velocity.
  When the window closes it retreats the same way, and at once when link 2 tilts so far
  from the face normal that its collision capsule nears the face (the face turns faster
  than the arm follows). It re-plans when the observed attitude
  drifts from the prediction (disturbance, model error), and holds when no window exists.

Every path is a :class:`Segment`, evaluated on the observed target state; phase changes
blend from one segment to the next with a quintic (C2) time scaling, so the references
handed to eq. 26 are smooth.
"""

from __future__ import annotations

import abc
import math
from dataclasses import dataclass, replace

import numpy as np

from space_capture.checks import is_real
from space_capture.controllers.kinematics import aligned_poses, full_turns, pose_difference
from space_capture.controllers.tumble import TumblePrediction, euler_acceleration, predict_tumble
from space_capture.envs.capture import CaptureCriterion
from space_capture.envs.observation import Observation
from space_capture.envs.window import Window, WindowSpec, find_window, geometry, transfer_steps
from space_capture.errors import ControllerError
from space_capture.rotations import cross3, euler321_to_matrix, norm3, quat_to_matrix

TRAJECTORIES = ("direct", "predictive")

#: Planner phases, as reported in ``info["phase"]`` and the rollout histories.
PHASES = ("direct", "hold", "transfer", "align", "dock", "track", "retreat", "withdraw")

Reference = tuple[np.ndarray, np.ndarray, np.ndarray]


class Trajectory(abc.ABC):
    """Source of the primary task's reference; ``reset`` once per episode."""

    name = "trajectory"
    #: onsets of the range barrier gamma_3, as fractions of each coordinate's half range,
    #: that this trajectory asks of CLIK's secondary task
    #: (:mod:`~space_capture.controllers.objectives`); None = off.
    barrier_onset: tuple | None = None

    def reset(self, scenario, own) -> None:  # noqa: B027 - optional hook
        """Prepare for an episode of ``scenario`` with the controller's :class:`OwnModel`."""

    @abc.abstractmethod
    def __call__(self, o: Observation) -> Reference:
        """``(x_d [m], xdot_d [m/s], xddot_d [m/s^2])`` in N for this control step."""

    @property
    def info(self) -> dict:
        """The planner's state for ``info`` and the rollout histories."""
        return {"phase": "direct", "window": None}

    def alignment(self, o: Observation):
        """``(n, ndot, k_a)`` when CLIK's secondary task should align link 2 with the capture
        face's normal ``n`` (gamma_4 of :mod:`~space_capture.controllers.objectives`), else
        ``None`` (the paper)."""
        return None

    def aim(self, o: Observation):
        """``(q_aim, k, speed)`` when CLIK's secondary task should draw the arm towards the
        pose ``q_aim`` (gamma_5 of :mod:`~space_capture.controllers.objectives`), else
        ``None`` (the paper)."""
        return None


class Direct(Trajectory):
    """The paper's reference: the capture point itself."""

    name = "direct"

    def __call__(self, o: Observation) -> Reference:
        return o.capture_pos, o.capture_vel, o.capture_acc


# -- segments ----------------------------------------------------------------------------
@dataclass(frozen=True)
class TargetState:
    """The observed target, with ``omega_dot`` from the controller's own inertia."""

    centre: np.ndarray
    R: np.ndarray
    omega: np.ndarray
    omega_dot: np.ndarray

    def advanced(self, h: float) -> TargetState:
        """The state ``h`` [s] later, to third order: ``C_NT exp([omega h + omega_dot h^2/2]x)``."""
        phi = self.omega * h + 0.5 * self.omega_dot * h * h
        angle = norm3(phi)
        K = np.array([[0.0, -phi[2], phi[1]], [phi[2], 0.0, -phi[0]], [-phi[1], phi[0], 0.0]])
        if angle < 1e-12:
            E = np.eye(3) + K
        else:
            E = np.eye(3) + np.sin(angle) / angle * K + (1 - np.cos(angle)) / angle**2 * (K @ K)
        return TargetState(self.centre, self.R @ E, self.omega + self.omega_dot * h, self.omega_dot)


class Segment(abc.ABC):
    @abc.abstractmethod
    def at(self, t: float, s: TargetState) -> Reference:
        """Position, velocity, acceleration at time ``t`` [s]."""


@dataclass(frozen=True)
class Fixed(Segment):
    """A point at rest in N."""

    point: np.ndarray

    def at(self, t, s):
        return self.point, np.zeros(3), np.zeros(3)


@dataclass(frozen=True)
class OnNormal(Segment):
    """The point at ``height`` [m] above the capture point on the face normal, moving with
    the target: ``x = r_T + C_NT p`` with ``p = (0, 0, rho_3 + height)``."""

    rho3: float
    height: float

    def at(self, t, s):
        p = np.array([0.0, 0.0, self.rho3 + self.height])
        wxp = cross3(s.omega, p)
        return (s.centre + s.R @ p, s.R @ wxp, s.R @ (cross3(s.omega_dot, p) + cross3(s.omega, wxp)))


def smoothstep_array(u):
    """:func:`smoothstep`'s value (``10u^3 - 15u^4 + 6u^5``) at ``u`` in [0, 1], a number or an array."""
    return u**3 * (10 - 15 * u + 6 * u * u)


def smoothstep(u: float) -> tuple[float, float, float]:
    """Quintic ``10u^3 - 15u^4 + 6u^5`` and its first two derivatives in ``u``."""
    if u <= 0.0:
        return 0.0, 0.0, 0.0
    if u >= 1.0:
        return 1.0, 0.0, 0.0
    return (smoothstep_array(u), 30 * u * u * (1 - u) ** 2, 60 * u * (1 - u) * (1 - 2 * u))


@dataclass(frozen=True)
class Blend(Segment):
    """From segment ``a`` to ``b`` over ``[t0, t0 + duration]``: ``(1 - s) a + s b``."""

    a: Segment
    b: Segment
    t0: float
    duration: float

    def at(self, t, s):
        if t >= self.t0 + self.duration - 1e-9:
            return self.b.at(t, s)
        if t <= self.t0:
            return self.a.at(t, s)
        (xa, va, aa), (xb, vb, ab) = self.a.at(t, s), self.b.at(t, s)
        sg, ds, dds = smoothstep((t - self.t0) / self.duration)
        ds, dds = ds / self.duration, dds / self.duration**2
        dx, dv = xb - xa, vb - va
        return (xa + sg * dx, va + sg * dv + ds * dx, aa + sg * (ab - aa) + 2 * ds * dv + dds * dx)

    def settled(self, t: float) -> Segment:
        """``b`` once the blend is over, else the blend itself."""
        return self.b if t >= self.t0 + self.duration - 1e-9 else self


@dataclass(frozen=True)
class ArcBlend(Blend):
    """A blend around the target: the offset from the target centre turns from ``a``'s to
    ``b``'s direction (slerp) while its length changes linearly, so the path keeps at least
    the smaller of the two distances from the centre; a straight blend between two points
    beside the target can cut into the sphere the tumbling target sweeps. Rates by central
    differences in time on the target state advanced by :meth:`TargetState.advanced`."""

    step: float = 1e-3  # [s]
    #: the point the arc turns about [m]: None = the target centre; a fixed point (the
    #: servicer centre) for a move between points at rest, which needs no target state
    pivot: np.ndarray | None = None
    #: with a pivot: the unit axis through it that the path turns about (cylindrical: the
    #: angle about the axis, the distance from it and the height along it each blend), as
    #: the servicer's yaw joint turns the arm; None = the shortest way on spheres about it
    axis: np.ndarray | None = None

    def _position(self, t: float, s: TargetState) -> np.ndarray:
        xa, xb = self.a.at(t, s)[0], self.b.at(t, s)[0]
        centre = s.centre if self.pivot is None else self.pivot
        if self.axis is not None:
            return centre + self._turned(xa - centre, xb - centre, smoothstep((t - self.t0) / self.duration)[0])
        ua, ub = xa - centre, xb - centre
        ra, rb = norm3(ua), norm3(ub)
        da, db = ua / ra, ub / rb
        sg = smoothstep((t - self.t0) / self.duration)[0]
        omega = math.acos(max(-1.0, min(1.0, float(da @ db))))
        if omega < 1e-09:
            d = da
        elif omega > math.pi - 1e-6:  # opposite directions: the slerp has no plane; turn through one
            d = math.cos(sg * omega) * da + math.sin(sg * omega) * _perpendicular(da)
        else:
            d = (math.sin((1 - sg) * omega) * da + math.sin(sg * omega) * db) / math.sin(omega)
        return centre + ((1 - sg) * ra + sg * rb) * d

    def at(self, t, s):
        if t >= self.t0 + self.duration - 1e-9 or t <= self.t0:
            return super().at(t, s)
        h = self.step
        x0 = self._position(t, s)
        sp, sm = (s, s) if self.pivot is not None else (s.advanced(h), s.advanced(-h))
        xp, xm = self._position(t + h, sp), self._position(t - h, sm)
        return x0, (xp - xm) / (2 * h), (xp - 2 * x0 + xm) / (h * h)

    def _turned(self, ua: np.ndarray, ub: np.ndarray, sg: float) -> np.ndarray:
        """The offset ``sg`` of the way from ``ua`` to ``ub`` turning about :attr:`axis`."""
        k = np.asarray(self.axis, dtype=float)
        k = k / norm3(k)
        ha, hb = float(ua @ k), float(ub @ k)
        pa, pb = ua - ha * k, ub - hb * k  # the parts perpendicular to the axis
        ra, rb = norm3(pa), norm3(pb)
        if min(ra, rb) < 1e-9:  # an end on the axis: no angle about it; straight between the ends
            return (1 - sg) * ua + sg * ub
        e1 = pa / ra
        e2 = cross3(k, e1)
        phi = math.atan2(float(pb @ e2), float(pb @ e1))  # the short way, in (-pi, pi]
        a = sg * phi
        return ((1 - sg) * ra + sg * rb) * (math.cos(a) * e1 + math.sin(a) * e2) + ((1 - sg) * ha + sg * hb) * k

    def length(self, s: TargetState | None = None) -> float:
        """The path's length [m], by 64 chords (0 for a blend of no duration)."""
        if self.duration <= 0:
            return 0.0
        ts = self.t0 + self.duration * np.linspace(0.0, 1.0, 65)
        pts = np.array([self._position(float(t), s) for t in ts])  # type: ignore[arg-type]
        return float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())


def _centre(o: Observation) -> np.ndarray:
    """The servicer centre [m]: the origin on the fixed base, ``base_pos`` on the free-floating one."""
    return np.zeros(3) if o.base_pos is None else np.asarray(o.base_pos, dtype=float)


def _perpendicular(u: np.ndarray) -> np.ndarray:
    """A unit vector perpendicular to the unit ``u``: towards +z where ``u`` leaves room
    (an arc over the servicer's top), else towards +y."""
    for axis in (np.array([0.0, 0.0, 1.0]), np.array([0.0, 1.0, 0.0])):
        v = axis - (axis @ u) * u
        n = norm3(v)
        if n > 1e-3:
            return v / n
    raise AssertionError("unreachable: a unit vector is parallel to at most one of z and y")


def _least_turn(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The rotation matrix that turns the direction of ``a`` onto that of ``b`` about their
    common normal (Rodrigues); about a perpendicular (:func:`_perpendicular`) where they are
    opposite."""
    ua, ub = a / norm3(a), b / norm3(b)
    k = cross3(ua, ub)
    s, c = norm3(k), float(ua @ ub)
    if s < 1e-12 and c > 0:  # the same direction (to rounding)
        return np.eye(3)
    k = k / s if s >= 1e-12 else _perpendicular(ua)
    angle = math.atan2(s, c)
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * (K @ K)


def _blend(current: Segment, new: Segment, t0: float, duration: float, kind=Blend) -> Segment:
    if isinstance(current, Blend):
        current = current.settled(t0)
    return kind(current, new, t0, duration) if duration > 0 else new


# -- the predictive planner ----------------------------------------------------------------
class Predictive(Trajectory):
    """Capture-window prediction, safe hold and approach along the docking axis.

    Args:
        spec: window thresholds and phase durations (:class:`WindowSpec`).
        standoff: height of the standoff point above the capture face [m].
        hold_distance: distance of the hold point from the target centre [m]: first on the
            line from the target to the servicer, after a withdrawal straight out from where
            the arm left the face (within the reach margin). With the shipped model it keeps
            the end-effector clear of the sphere the tumbling target sweeps.
        hold_time: duration of the move from the initial pose to the hold point [s].
        horizon: prediction horizon [s] (capped at the episode's end).
        replan_tolerance: attitude drift from the prediction that triggers a re-plan [rad].
        transfer_speed: mean speed of the transfer and the withdrawal [m/s]; they last at
            least ``spec.transfer_time``.
    """

    name = "predictive"
    #: pitch from 1 rad (of pi/2), arm joint 1 from 80 % and joint 2 from 90 % of the range
    barrier_onset = (None, 2 / math.pi, None, 0.8, 0.9)
    #: phases in which link 2 is aligned with the docking axis (gamma_4), and its weight [rad/s]
    align_phases = ("align", "dock", "track", "retreat")
    align_weight = 2.0
    #: the docking waits at the standoff point until link 2 is this close to the normal [rad]
    align_gate = math.radians(60.0)
    #: docked or tracking, the arm retreats at once when link 2 tilts so far from the normal
    #: that its collision capsule would come within this of the capture face [m]
    tilt_margin = 0.02
    #: ... or, once the scheduled tracking (the capture's) is done, when the servicer's pitch
    #: comes within this of its range's end, the Euler angles' gimbal lock at pi/2 [rad]: a
    #: face turning towards the vertical, tracked on after a capture, pitched the base on
    #: until the withdrawal diverged (1.27 rad here)
    lock_margin = 0.3
    #: waiting at the standoff point for link 2 to align (``guard_phases``), the arm gives the
    #: window up and withdraws when a coordinate with a range (eq. 35: the pitch, arm joint
    #: 1) is past this share of its half range and moving outward: the end-effector riding
    #: the moving standoff point drove joint 1 past -pi/2 on an envelope tumble (77-047)
    #: though the barrier pushed back; None turns it off (``benchmarks/limit_guard.py``)
    limit_guard: float | None = 0.9
    guard_phases: tuple[str, ...] = ("align",)
    #: during the transfer and the alignment the arm is drawn (gamma_5) towards an exact
    #: docking pose at the standoff point, at this rate [1/s] up to this speed [rad/s]
    aim_weight = 1.5
    aim_speed = 0.6
    #: a docking moved later, to a time with a docking pose, must leave this much of the
    #: window after the tracking [s]
    aim_margin = 1.0
    #: the first move goes around the servicer where a straight line would pass within its
    #: collision box's bounding sphere plus this [m] (:meth:`_first_move`)
    pass_margin = 0.25
    #: a straight first move's mean speed is at most this [m/s]: it lasts ``hold_time`` or
    #: longer (the paper's scenarios move 1.77 m in the 2 s of ``hold_time``); one around the
    #: servicer, which turns the base far, goes at ``transfer_speed``, and so does the part of
    #: a straight one out of the arm's plane, which only the base can turn (:meth:`_straight_time`)
    hold_speed = 1.0

    def __init__(
        self,
        spec: WindowSpec | None = None,
        standoff: float = 0.4,
        hold_distance: float = 1.15,
        hold_time: float = 2.0,
        horizon: float = 30.0,
        replan_tolerance: float = 0.02,
        transfer_speed: float = 0.5,
    ):
        if spec is not None and not isinstance(spec, WindowSpec):
            raise ControllerError(f"predictive trajectory: spec={spec!r} must be a WindowSpec")
        self.spec = spec or WindowSpec()
        for key, v, low in (
            ("standoff", standoff, 0.0),
            ("hold_distance", hold_distance, 0.0),
            ("hold_time", hold_time, 0.0),
            ("horizon", horizon, 0.0),
            ("replan_tolerance", replan_tolerance, 0.0),
            ("transfer_speed", transfer_speed, 0.0),
        ):
            if not (is_real(v) and v > low):
                raise ControllerError(f"predictive trajectory: {key}={v!r} must be a finite number > {low}")
        self.standoff, self.hold_distance, self.hold_time = float(standoff), float(hold_distance), float(hold_time)
        self.horizon, self.replan_tolerance = float(horizon), float(replan_tolerance)
        self.transfer_speed = float(transfer_speed)
        self._own = None

    def reset(self, scenario, own) -> None:
        self._own = own
        self.inertia = own.target_inertia(scenario)
        self.rho3 = own.params.rho[3]
        self.reach = own.params.reach
        self.max_tilt = self._max_tilt(own.model)
        self._pitch_retreat = float(own.params.q_range[1, 1]) - self.lock_margin  # [rad]
        self.keep_out = float(own.model.geom("servicer_collision").rbound[0]) + self.pass_margin
        # [m] joint 2's distance from the centre with link 1 along the servicer's x axis
        # (rho_0 + 2 rho_1): nearer points are reached only with the arm folded at the elbow
        self.elbow_radius = float(own.params.rho[0] + 2 * own.params.rho[1])
        rng = own.params.q_range
        half = (rng[:, 1] - rng[:, 0]) / 2
        self._pose_mid = rng.mean(axis=1)
        self._pose_limit = np.array([h if o is None else o * h for o, h in zip(self.barrier_onset, half, strict=True)])
        self._full_turn = full_turns(own.params)
        self._half_range = half
        self.aim_pose: np.ndarray | None = None
        self.dt = scenario.control_dt if scenario is not None else 0.1
        self.end = scenario.duration if scenario is not None else math.inf
        self.t = 0.0
        self.segment: Segment | None = None
        self.phase = "hold"
        self.window: Window | None = None
        self.prediction: TumblePrediction | None = None
        self.events: list[tuple[float, str]] = []
        self.replans = 0
        self._schedule_end = 0.0

    # -- checked state: set by reset() and the first call ---------------------------------
    @property
    def _pred(self) -> TumblePrediction:
        assert self.prediction is not None, "no prediction before the first step"
        return self.prediction

    @property
    def _win(self) -> Window:
        assert self.window is not None, "no window scheduled"
        return self.window

    @property
    def _seg(self) -> Segment:
        assert self.segment is not None, "no segment before the first step"
        return self.segment

    @property
    def _model(self):
        assert self._own is not None, "call reset() first"
        return self._own

    # -- planning ------------------------------------------------------------------------
    def _predict(self, o: Observation) -> None:
        steps = max(2, math.ceil(min(self.horizon, self.end - self.t) / self.dt - 1e-9))
        self.prediction = predict_tumble(o.target_quat, o.target_omega, self.inertia, self.dt, steps, t0=self.t)
        normals = self.prediction.normals()
        self._dist, self._facing = geometry(o.target_position + self.rho3 * normals, normals)

    def _plan(self, o: Observation) -> None:
        """Find the earliest window from now and schedule the approach. When no docking
        pose exists at its docking time (:meth:`_docking_pose`), the docking moves to the
        earliest time with one, if that leaves ``aim_margin`` of the window."""
        self._predict(o)
        p = self._pred
        normals = p.normals()
        args = (p.times, self._dist, self._facing, self.reach, self.spec)
        transfer = self._transfer_times(o)
        clear = self._clear_approaches(o, normals, transfer)
        self.window = find_window(*args, t_from=self.t, transfer_time=transfer, start_mask=clear)
        self.events, self.aim_pose = [], None
        if self.window is None:
            return
        self.aim_pose = self._docking_pose(o, normals[self._grid_index(self.window.dock)])
        if self.aim_pose is None:
            # the docking poses computed as the window asks for them, not on the whole grid:
            # the same window, with 7x fewer poses in an envelope training generation
            poses: dict[int, np.ndarray | None] = {}

            def dockable(i: int) -> bool:
                if i not in poses:
                    poses[i] = self._docking_pose(o, normals[i])
                return poses[i] is not None

            w = find_window(*args, t_from=self.t, transfer_time=transfer, dock_mask=dockable, start_mask=clear)
            sp = self.spec
            if w is not None and w.dock + sp.dock_time + sp.track_time + self.aim_margin <= w.close + 1e-9:
                self.window, self.aim_pose = w, poses[self._grid_index(w.dock)]  # admitted, so computed
        sp, ts = self.spec, self.window.start
        t_dock = self.window.dock
        self._transfer = t_dock - ts
        t_track = t_dock + sp.dock_time
        self.events = [(ts, "transfer"), (t_dock, "dock"), (t_track, "track")]
        self._schedule_end = t_track + sp.track_time
        self._schedule_retreat(self.window)

    def _transfer_times(self, o: Observation) -> np.ndarray:
        """The transfer's duration for each start on the prediction grid [s]: the way from the
        reference at the start to the standoff point at ``transfer_speed`` on average, and at
        least ``spec.transfer_time``."""
        p = self._pred
        standoff = o.target_position + (self.rho3 + self.standoff) * p.normals()
        # before the transfer the reference holds points at rest: no target state needed
        ref = np.array([self._seg.at(t, None)[0] for t in p.times])  # type: ignore[arg-type]
        way = np.linalg.norm(standoff - ref, axis=1)
        return np.maximum(self.spec.transfer_time, way / self.transfer_speed)

    def _clear_approaches(self, o: Observation, normals: np.ndarray, transfer: np.ndarray) -> list | None:
        """Per grid time, whether an approach starting then keeps out of the servicer's
        :attr:`keep_out`, and out of the steep cone over and under it (:meth:`_steep`) where
        the arm reaches only folded (nearer the centre than :attr:`elbow_radius`; the base
        pitching after a folded arm that reaches steeply meets its gimbal lock): the
        transfer's path around the target from the hold point towards
        the standoff point on the face normal as it turns during the transfer (the
        :class:`ArcBlend` to :class:`OnNormal` that :meth:`_apply` flies, 16 points; the
        normal at each point's time from the prediction, ``transfer`` [s] the transfers'
        durations). ``None`` (every approach clear) when no point that near the target can
        be that near the servicer, which is always the case for the paper's target position.
        (A steep docking of the stretched arm is left to the docking poses' pitch barrier,
        which it meets for a short while only.)"""
        centre = _centre(o)
        rt = np.asarray(o.target_position, dtype=float) - centre
        ua = self.hold - centre - rt
        ra, rb = norm3(ua), self.rho3 + self.standoff
        if norm3(rt) - max(ra, rb) >= self.keep_out:
            return None
        u = np.linspace(0.0, 1.0, 16)
        sg = smoothstep_array(u)
        # the grid sample of each path point's time: start i, end i + steps[i]
        steps = transfer_steps(self._pred.times, transfer)
        at = np.arange(len(normals))[:, None] + np.rint(u * steps[:, None]).astype(int)
        da, db = ua / ra, normals[np.minimum(at, len(normals) - 1)]  # (3,), (m, 16, 3)
        omega = np.arccos(np.clip(db @ da, -1.0, 1.0))  # (m, 16)
        sin = np.maximum(np.sin(omega), 1e-9)
        w_a = np.where(omega < 1e-9, 1.0 - sg, np.sin((1 - sg) * omega) / sin)
        w_b = np.where(omega < 1e-9, sg, np.sin(sg * omega) / sin)
        d = w_a[:, :, None] * da + w_b[:, :, None] * db
        path = rt + ((1 - sg) * ra + sg * rb)[None, :, None] * d  # (m, 16, 3)
        r = np.linalg.norm(path, axis=2)
        folded_steep = (self._steep(path) & (r < self.elbow_radius)).any(axis=1)
        clear = (r.min(axis=1) >= self.keep_out) & ~folded_steep
        # an end opposite the start has no slerp plane: such an approach is refused
        return (clear & (omega < math.pi - 1e-6).all(axis=1)).tolist()

    def _usable(self, hold: np.ndarray) -> bool:
        """Whether a hold point (from the servicer centre) lies outside :attr:`keep_out` and
        out of the steep cone (:meth:`_steep`); else the arm is held :meth:`_beside` the target."""
        return norm3(hold) >= self.keep_out and not self._steep(hold)

    def _steep(self, p: np.ndarray) -> np.ndarray:
        """Whether points ``p`` (..., 3) from the servicer centre lie above or below it more
        steeply than the pitch's barrier onset: a stretched arm lies about along the line from
        the centre (joint 1 on the servicer's x axis), so holding there pitches the base into
        its barrier, towards the gimbal lock of its Euler angles (where the simulation
        diverged on the way to a hold point above the servicer); with the shipped ranges,
        within 33 degrees of the vertical."""
        r = np.maximum(np.linalg.norm(p, axis=-1), 1e-12)
        return np.abs(p[..., 2]) / r > math.sin(self._pose_limit[1])

    def _grid_index(self, t: float) -> int:
        times = self._pred.times
        return min(int(np.searchsorted(times, t - 1e-9)), len(times) - 1)

    def _docking_pose(self, o: Observation, normal: np.ndarray) -> np.ndarray | None:
        """The exact docking pose at the standoff point for a face normal ``normal``: link 2
        down the normal, every coordinate within the onset of its range barrier, the elbow
        bent the way it is now (unless nearly straight), and of those the nearest to the
        present configuration (roll, yaw and joint 2 taken the short way); ``None`` if none
        (:func:`~space_capture.controllers.kinematics.aligned_poses`). On the free-floating
        base the pose is for the servicer centre where it is now."""
        standoff = np.asarray(o.target_position) + (self.rho3 + self.standoff) * normal
        if o.base_pos is not None:  # the free-floating base: the arm's plane is through r_S
            standoff = standoff - np.asarray(o.base_pos)
        q = np.asarray(o.q, dtype=float)
        best, best_d = None, math.inf
        for pose in aligned_poses(self._model.params, standoff, -normal):
            if np.any(np.abs(pose - self._pose_mid) > self._pose_limit):
                continue
            if q[4] * pose[4] < 0 and abs(q[4]) > 0.05:
                continue  # the elbow would pass through the stretched arm
            dq = pose_difference(pose, q, self._full_turn)
            d = float(dq @ dq)
            if d < best_d:
                best, best_d = pose, d
        return best

    def _schedule_retreat(self, w: Window) -> None:
        self.events = [e for e in self.events if e[1] not in ("retreat", "withdraw", "hold")]
        if w.truncated and w.close >= self.end - 1e-9:
            return  # the episode ends while the window is open
        sp = self.spec
        tr = max(w.close - sp.dock_time, self._schedule_end, self.t)
        self.events += [(tr, "retreat"), (tr + sp.dock_time, "withdraw")]

    def _drifted(self, o: Observation) -> bool:
        if self.prediction is None:
            return True
        q, p = self.prediction.quat_at(self.t), o.target_quat
        c = abs(float(q @ p)) / math.sqrt(float(p @ p))
        return 2.0 * math.acos(min(1.0, c)) > self.replan_tolerance

    def _replan(self, o: Observation) -> None:
        self.replans += 1
        if self.phase == "hold":
            self._plan(o)
            return
        self._predict(o)
        if self.phase not in ("transfer", "align", "dock", "track"):
            return  # retreating: re-plan once back at the hold point
        times = self._pred.times
        ok = (self._dist <= self.r_max) & (self._facing <= self.spec.max_facing)
        t_dock = self._win.dock
        i_from = int(np.searchsorted(times, max(self.t, t_dock) - 1e-9))
        i_need = int(np.searchsorted(times, min(self._schedule_end, times[-1]) - 1e-9))
        if not ok[i_from : i_need + 1].all():
            self.events = [(self.t, "retreat"), (self.t + self.spec.dock_time, "withdraw")]
            return
        hi = i_need
        while hi < len(times) - 1 and ok[hi + 1]:
            hi += 1
        w = replace(self._win, close=float(times[hi]), truncated=hi == len(times) - 1)
        self.window = w
        self._schedule_retreat(w)

    # -- events ---------------------------------------------------------------------------
    def _max_tilt(self, model) -> float:
        """The largest angle [rad] between link 2 and the docking axis at which, with the
        end-effector on the capture point, link 2's collision capsule keeps ``tilt_margin``
        from the capture face's plane: ``cos = (radius + margin) / gap``, ``gap`` the length of
        link 2 from the capsule's end to the end-effector (the MJCF's ``link2_collision``
        and ``end_effector``)."""
        g = model.geom("link2_collision")
        end = float(g.pos[0] + g.size[1])  # the capsule lies along link 2's x axis
        gap = float(model.site("end_effector").pos[0]) - end
        c = (float(g.size[0]) + self.tilt_margin) / gap
        return math.acos(min(1.0, c))

    def _tilt(self, o: Observation, target: TargetState) -> float:
        """The angle [rad] between link 2 and the docking axis (down the face normal)."""
        self._model.set_positions(o.q)
        axis, _ = self._model.link2_axis()
        return math.acos(max(-1.0, min(1.0, -float(axis @ target.R[:, 2]))))

    def _target_state(self, o: Observation) -> TargetState:
        return TargetState(
            np.asarray(o.target_position),
            quat_to_matrix(o.target_quat),
            np.asarray(o.target_omega),
            euler_acceleration(o.target_omega, self.inertia),
        )

    def _nearing_limit(self, o: Observation) -> bool:
        """Whether a coordinate with a range is past :attr:`limit_guard` of its half range
        and moving outward."""
        if self.limit_guard is None:
            return False
        off = np.asarray(o.q) - self._pose_mid
        near = (np.abs(off) > self.limit_guard * self._half_range) & ~self._full_turn
        return bool(np.any(near & (np.sign(off) * np.asarray(o.qdot) > 0)))

    def _aligned(self, o: Observation, target: TargetState) -> bool:
        """Whether link 2 points down the docking axis within ``align_gate``."""
        return self._tilt(o, target) <= self.align_gate

    def _hold_at_standoff(self, t0: float) -> None:
        """Postpone the docking by one step while link 2 aligns, if the capture still fits in
        the window; else give the window up and withdraw."""
        sp = self.spec
        if t0 + self.dt + sp.dock_time + CaptureCriterion().hold_time > self._win.close + 1e-9:
            self.events = [(t0, "withdraw")]
            return
        shifted = [(te + self.dt, n) for te, n in self.events if n == "track"]
        self.events = sorted([(t0 + self.dt, "dock"), *shifted])
        self._schedule_end += self.dt
        self._schedule_retreat(self._win)
        self.phase = "align"

    def _apply(self, name: str, t0: float, target: TargetState, o: Observation) -> None:
        sp = self.spec
        cur = self._seg
        if name == "dock" and not self._aligned(o, target):
            self._hold_at_standoff(t0)
            return
        if name == "transfer":
            self.segment = _blend(cur, OnNormal(self.rho3, self.standoff), t0, self._transfer, ArcBlend)
        elif name == "dock":
            self.segment = _blend(cur, OnNormal(self.rho3, 0.0), t0, sp.dock_time)
        elif name == "retreat":
            self.segment = _blend(cur, OnNormal(self.rho3, self.standoff), t0, sp.dock_time)
        elif name == "withdraw":  # out to hold_distance from the target, as fast as a transfer
            x0 = cur.at(t0, target)[0]
            out = x0 - target.centre
            hold = target.centre + self.hold_distance * out / np.linalg.norm(out)
            self.hold = self._hold_within_reach(hold)
            base = _centre(o)
            if not self._usable(self.hold - base):
                self.hold = base + self._beside(target.centre - base, x0 - base)
            self.segment, duration = self._withdrawal(cur, x0, t0, target)
            if self._over_the_top(self.segment, t0, duration, target, base):
                # the arc would carry the arm over the servicer, through the steep cone: to
                # the point on the line to the target instead, if usable and its way is clear
                line = self._line_hold(target.centre - base)
                if self._usable(line):
                    segment, way = self._withdrawal(cur, x0, t0, target, base + line)
                    if not self._over_the_top(segment, t0, way, target, base):
                        self.hold, self.segment, duration = base + line, segment, way
            self.events.append((t0 + duration, "hold"))
        self.phase = name

    def _withdrawal(self, cur: Segment, x0: np.ndarray, t0: float, target: TargetState, hold=None):
        """The withdrawal from ``x0`` to ``hold`` (default :attr:`hold`) about the target,
        as fast as a transfer, and its duration [s]."""
        hold = self.hold if hold is None else hold
        way = norm3(x0 - hold)
        duration = max(self.spec.transfer_time, way / self.transfer_speed)
        return _blend(cur, Fixed(hold), t0, duration, ArcBlend), duration

    #: how much nearer the vertical than both its ends a withdrawal may pass [rad]
    over_the_top_margin: float = math.radians(5.0)

    def _over_the_top(self, segment: Segment, t0: float, duration: float, target: TargetState, base) -> bool:
        """Whether ``segment``'s path over ``[t0, t0 + duration]`` passes through the steep
        cone (:meth:`_steep`) nearer the vertical through the servicer centre than both its
        ends, by :attr:`over_the_top_margin`: an arc between points on either side of the
        vertical. Holding the arm there pitches the base into its Euler angles' gimbal lock
        (after a capture 40 degrees from the vertical, 2.5 m away, the withdrawal's arc
        passed 4 degrees from it and the simulation diverged). Sampled at 17 points, with
        the target's present state."""
        path = np.array([segment.at(t, target)[0] for t in np.linspace(t0, t0 + duration, 17)]) - base
        cos = np.abs(path[:, 2]) / np.maximum(np.linalg.norm(path, axis=1), 1e-12)
        angle = np.arccos(np.minimum(cos, 1.0))  # from the vertical [rad]
        nearest = float(angle[1:-1].min())
        dips = nearest < min(float(angle[0]), float(angle[-1])) - self.over_the_top_margin
        return dips and bool(self._steep(path[1:-1]).any())

    def __call__(self, o: Observation) -> Reference:
        if self._own is None:
            raise ControllerError("predictive trajectory: call the controller's reset(scenario) before the first step")
        if self.segment is not None and self.phase in self.guard_phases and self._nearing_limit(o):
            self.events = []
            self._apply("withdraw", self.t, self._target_state(o), o)
        t = self.t
        if self.segment is None:  # first step: move from where the arm is to the hold point
            self.hold = self._first_hold(o)
            self.segment = self._first_move(o, t)
            self._plan(o)
        elif self._drifted(o):
            self._replan(o)
        self._target: TargetState = self._target_state(o)
        target = self._target
        while self.events and self.events[0][0] <= t + 1e-9:
            t0, name = self.events.pop(0)
            self._apply(name, t0, target, o)
            if name == "hold":
                self._plan(o)
        if self.phase in ("dock", "track") and (
            self._tilt(o, target) > self.max_tilt
            or (t >= self._schedule_end - 1e-9 and abs(float(o.q[1])) > self._pitch_retreat)
        ):
            # the face turns faster than link 2 follows: leave before the capsule reaches it;
            # or, the scheduled tracking (the capture) done, following the face pitches the
            # base towards its gimbal lock: leave while the way out is clear
            self._apply("retreat", t, target, o)
            self.events = [(t + self.spec.dock_time, "withdraw")]
        if (
            self.phase == "hold"
            and self.window is None
            and self.prediction is not None
            and t >= self.prediction.times[-1] - self.spec.approach_time - self.spec.track_time
            and self.prediction.times[-1] < self.end - 1e-9
        ):
            self._plan(o)  # the horizon slides on
        ref = self._within_reach(*self.segment.at(t, target))
        self.t = t + self.dt
        return ref

    def _first_hold(self, o: Observation) -> np.ndarray:
        """The first hold point [m]: ``hold_distance`` short of the target on the line from
        the servicer centre (within the reach margin), unless that point lies within
        :attr:`keep_out` of the centre (a target nearer than about 2.3 m), too steeply above
        or below it (:meth:`_steep`), or where the arm folded to reach it would put joint 1's
        axis that steeply (:meth:`_folded_steeply`). Then the arm is held
        stretched to the reach margin, turned from the line to the target towards where the
        end-effector is, by the least angle at which the whole arm, from joint 1's circle of
        radius ``rho_0`` out, keeps ``hold_distance`` from the target centre, or by the
        end-effector's own angle if that is larger (the arm does not swing nearer)."""
        centre = _centre(o)
        rt = np.array(o.target_position, dtype=float) - centre
        hold = self._line_hold(rt)
        if self._usable(hold) and not self._folded_steeply(o, hold):
            return hold + centre
        return centre + self._beside(rt, np.asarray(o.ee_pos, dtype=float) - centre)

    def _line_hold(self, rt: np.ndarray) -> np.ndarray:
        """The hold point (from the servicer centre) ``hold_distance`` short of a target at
        ``rt`` on the line to it, within the reach margin."""
        dist = norm3(rt)
        return self._hold_within_reach(rt - rt / dist * self.hold_distance)

    def _folded_steeply(self, o: Observation, hold: np.ndarray) -> bool:
        """Whether holding ``hold`` (from the servicer centre) with the arm folded puts joint
        1's axis into the steep cone (:meth:`_steep`), though the hold point lies outside it.
        A stretched arm lies about along the line from the centre; a folded one does not: its
        end-effector lies off joint 1's axis by up to about 40 degrees with the shipped links,
        and the base must pitch by that much more to reach a hold point on that side (a
        target 34-40 degrees from the vertical at 2.3-2.6 m: the base pitched into the
        gimbal lock within 1 s, and the simulation diverged). The fold is modelled as the
        elbow's alone from the present pose, the base turned the least way that carries the
        folded end-effector onto the hold's direction (:meth:`_fold_axis`)."""
        axis = self._fold_axis(o, hold)
        return axis is not None and bool(self._steep(axis))

    def _fold_axis(self, o: Observation, hold: np.ndarray) -> np.ndarray | None:
        """Joint 1's direction from the servicer centre (its x axis) in N when the arm holds
        ``hold`` [m] (from the centre; joint 1 sits on that axis, the arm turns in the
        servicer's x-y plane): joint 1 at its present angle, joint 2 folded (the
        solution nearest its present angle) to put the end-effector at ``|hold|`` from the
        centre, and the servicer turned from its present attitude the least way that carries
        the end-effector's direction onto ``hold``'s. ``None`` where the elbow alone cannot
        reach ``|hold|``. Lengths from the MJCF (``rho_0`` to joint 1, ``2 rho_1`` and
        ``2 rho_2`` the links, :class:`~space_capture.envs.model.PhysicalParameters`)."""
        rho0, rho1, rho2, _ = self._model.params.rho
        l1, l2 = 2 * rho1, 2 * rho2
        q = np.asarray(o.q, dtype=float)
        elbow = np.array([rho0 + l1 * math.cos(q[3]), l1 * math.sin(q[3]), 0.0])  # in the servicer's frame
        r, e = norm3(hold), norm3(elbow)
        c = (r * r - e * e - l2 * l2) / (2 * l2 * e)  # cos of link 2's angle from the elbow's direction
        if abs(c) > 1.0:
            return None
        at = math.atan2(elbow[1], elbow[0])
        links = [at + math.acos(c), at - math.acos(c)]  # link 2's angle in the arm's plane, either fold
        link2 = min(links, key=lambda a: abs(math.remainder(a - q[3] - q[4], 2 * math.pi)))
        ee = elbow + l2 * np.array([math.cos(link2), math.sin(link2), 0.0])
        R = euler321_to_matrix(q[:3])
        return _least_turn(R @ ee, hold) @ R[:, 0]

    def _beside(self, rt: np.ndarray, ee: np.ndarray) -> np.ndarray:
        """The hold point (from the servicer centre) beside a target at ``rt`` too near or too
        steep for one on the line (:meth:`_first_hold`), on the side of ``ee`` (both from the
        centre): the least turn from the line that keeps the whole arm ``hold_distance`` from
        the target and the hold out of the steep cone (:meth:`_steep`)."""
        dist = norm3(rt)
        u = rt / dist
        side = ee - (ee @ u) * u
        v = side / norm3(side) if norm3(side) > 1e-6 else _perpendicular(u)
        rho0 = float(self._model.params.rho[0])
        turned = math.acos(max(-1.0, min(1.0, float(ee @ u) / max(norm3(ee), 1e-9))))

        def fits(theta: float) -> bool:
            d = math.cos(theta) * u + math.sin(theta) * v
            nearest = min(self.r_max, max(rho0, dist * math.cos(theta)))  # the ray's stretch [rho0, r_max]
            return norm3(nearest * d - rt) >= self.hold_distance and not self._steep(d)

        thetas = [float(x) for x in np.radians(np.arange(0.0, 181.0, 1.0))]  # at 180 degrees the arm points away
        theta = next((x for x in thetas if fits(x)), math.pi)
        if turned > theta and fits(turned):  # an arm turned farther away already stays on its side
            theta = turned
        return self.r_max * (math.cos(theta) * u + math.sin(theta) * v)

    def _first_move(self, o: Observation, t: float) -> Segment:
        """From the end-effector to the hold point in ``hold_time``: straight, unless that
        line passes within :attr:`keep_out` of the servicer centre, through the steep cone
        over or under it (:meth:`_steep`), or turns the arm by more than 90 degrees about it
        (a target behind or beside the servicer): the arm cannot follow such a line, and the
        base pitching after it meets its Euler angles' gimbal lock.
        Then the move turns about the yaw joint's axis through the centre (:class:`ArcBlend`),
        at ``transfer_speed`` on average. A straight move is no faster than ``hold_speed`` on
        average within the arm's plane and ``transfer_speed`` out of it (:meth:`_straight_time`)."""
        x0 = np.array(o.ee_pos, dtype=float)
        centre = _centre(o)
        a, b = x0 - centre, self.hold - centre
        d = b - a
        u = min(1.0, max(0.0, -float(a @ d) / float(d @ d))) if float(d @ d) > 0 else 0.0
        turn = float(a @ b) / max(float(np.linalg.norm(a) * np.linalg.norm(b)), 1e-12)
        steep = self._steep(a + np.linspace(0.0, 1.0, 17)[:, None] * d).any()
        if norm3(a + u * d) >= self.keep_out and turn >= 0.0 and not steep:
            return Blend(Fixed(x0), Fixed(self.hold), t, self._straight_time(o, d))
        # about the yaw joint's axis, unless an end lies near it (then the shortest way on spheres)
        axis = np.array([0.0, 0.0, 1.0])
        near_axis = min(norm3(cross3(a, axis)), norm3(cross3(b, axis))) < 0.1
        turn_axis = None if near_axis else axis
        way = ArcBlend(Fixed(x0), Fixed(self.hold), t, 1.0, pivot=centre, axis=turn_axis).length()
        duration = max(self.hold_time, way / self.transfer_speed)
        return ArcBlend(Fixed(x0), Fixed(self.hold), t, duration, pivot=centre, axis=turn_axis)

    def _straight_time(self, o: Observation, d: np.ndarray) -> float:
        """The duration [s] of a straight first move by ``d`` [m]: ``hold_time`` or longer, the
        way within the arm's plane at ``hold_speed`` and the way out of it at
        ``transfer_speed``. The arm's joints move the end-effector only within its plane; out
        of it the base must turn, and it starts pitched near or past its barrier (the
        training servicer: 1.05 rad of an onset at 1 rad). Carried out of the plane at the
        in-plane speed (a target 34-50 degrees from the vertical and 2.3-2.6 m away, held
        with the arm folded), the base pitched through its barrier into the Euler angles'
        gimbal lock within 1 s, and the simulation diverged. In the paper's scenarios the
        hold point lies in the arm's plane."""
        out = abs(float(d @ self._arm_normal(o)))
        inside = math.sqrt(max(0.0, float(d @ d) - out * out))
        return max(self.hold_time, inside / self.hold_speed + out / self.transfer_speed)

    def _arm_normal(self, o: Observation) -> np.ndarray:
        """The unit normal of the arm's plane in N: arm joint 1's axis (the MJCF's, in link 1's
        frame, turned by link 1's orientation on the servicer) turned by the servicer's attitude
        (roll, pitch, yaw of ``o.q``, 3-2-1); joint 2's axis is parallel to it."""
        m = self._model.model
        joint = m.joint("arm_joint1")
        axis = quat_to_matrix(m.body_quat[joint.bodyid[0]]) @ np.asarray(joint.axis, dtype=float)
        return euler321_to_matrix(np.asarray(o.q, dtype=float)[:3]) @ (axis / norm3(axis))

    def _hold_within_reach(self, hold: np.ndarray) -> np.ndarray:
        """A hold point [m] no farther from the servicer centre than :attr:`r_max` (a target
        beyond the reach plus ``hold_distance`` is held at the margin, on the line to it)."""
        r = norm3(hold)
        return hold if r <= self.r_max else hold * self.r_max / r  # the withdrawal's arithmetic, as it was

    def _within_reach(self, x, v, a) -> Reference:
        """Keep the reference inside the reach margin: a retreat while the face turns away can
        carry the standoff point out of reach, where J is singular. Beyond the margin the
        point is projected onto it and the radial rates dropped."""
        r = norm3(x)
        if r <= self.r_max:
            return x, v, a
        u = x / r
        return self.r_max * u, v - (v @ u) * u, a - (a @ u) * u

    @property
    def r_max(self) -> float:
        """The reach margin [m]: ``spec.reach_fraction`` of the arm's reach."""
        return self.spec.reach_fraction * self.reach

    def alignment(self, o: Observation):
        """Link 2 along the docking axis while docking, tracking and retreating, with a weight
        that grows over the transfer as the arm nears the standoff point."""
        if self.phase in self.align_phases:
            weight = self.align_weight
        elif self.phase == "transfer" and self.window is not None:
            start = self.window.dock - self._transfer
            weight = self.align_weight * smoothstep((self.t - self.dt - start) / self._transfer)[0]
        else:
            return None
        s = self._target  # this step's, from __call__ on the same observation
        n = s.R[:, 2]
        return n, cross3(s.R @ s.omega, n), weight

    def aim(self, o: Observation):
        """The docking pose of the scheduled window while transferring and aligning, at
        ``aim_weight`` up to ``aim_speed``: it brings link 2 into the arm configuration from
        which it can align, which gamma_4's local gradient alone often misses."""
        if self.aim_pose is None or self.window is None or self.phase not in ("transfer", "align"):
            return None
        return self.aim_pose, self.aim_weight, self.aim_speed

    @property
    def info(self) -> dict:
        w = self.window
        return {
            "phase": self.phase,
            "window": None if w is None else (w.open, w.close),
            "approach_start": None if w is None else w.start,
            "no_window": w is None,
            "replans": self.replans,
        }


def make_trajectory(spec) -> Trajectory:
    """A trajectory from its name (``"direct"``, ``"predictive"``) or an instance."""
    if isinstance(spec, Trajectory):
        return spec
    if spec == "direct":
        return Direct()
    if spec == "predictive":
        return Predictive()
    raise ControllerError(f"trajectory={spec!r}: unknown, choose one of {list(TRAJECTORIES)}")
