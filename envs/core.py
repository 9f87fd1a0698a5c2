"""Episode semantics, written once, for one env or N envs in lockstep.

One control step of ``SpaceCapture-v0`` (and of each sub-env of its native vector env) is:

1. **Physics** (:class:`Lockstep`): ``frame_skip`` MuJoCo steps of every row in C through
   ``mujoco.rollout``, the torques held and the disturbance ``d(t)`` of eq. 10 re-evaluated
   at every physics step (passed as ``qfrc_applied``).
2. **Checks at every physics state** of the interval: the clearance of the arm from the
   target (the MJCF's ``<distance>`` sensors; a sensor reads the state at the start of a
   physics step, so the interval's end state is read once more after it), the eq. 35
   ranges of the arm joints, and divergence (a non-finite or runaway state, or MuJoCo's
   reset of a bad state). A diverged row goes back to its last finite state, so that no
   observation or ``info`` ever holds NaN.
3. **Outcome** (:func:`outcome`): the effort ``tau^T tau dt`` and J (eq. 34 without the
   penalty), the reward terms, collision (clearance below ``collision_margin``), the
   capture test (:mod:`~space_capture.envs.capture`), termination and truncation.

:class:`~space_capture.envs.capture_env.SpaceCaptureEnv` is the N = 1 case and
:class:`~space_capture.envs.vector_env.SpaceCaptureVectorEnv` the N-row case of exactly
these functions.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import mujoco
import mujoco.rollout
import numpy as np

from space_capture.envs import floating
from space_capture.envs.capture import CaptureMonitor
from space_capture.envs.model import CONSTRAINED_JOINTS, Indices
from space_capture.envs.observation import OBS_BOUND, OBS_DIM, OBS_DIM_FLOATING, SLICES
from space_capture.envs.scenario import Scenario
from space_capture.errors import EnvError
from space_capture.rotations import cross3, euler321_to_quat

#: the MJCF's clearance sensors (arm collision geom, target collision geom)
CLEARANCE_SENSORS = ("clearance_link1_target", "clearance_link2_target")
_STATE = mujoco.mjtState.mjSTATE_FULLPHYSICS
_CONTROL = mujoco.mjtState.mjSTATE_CTRL | mujoco.mjtState.mjSTATE_QFRC_APPLIED


@dataclass(frozen=True)
class Semantics:
    """The constants of an env's episode semantics (the env's constructor arguments)."""

    frame_skip: int
    collision_margin: float = 0.0  # [m]
    divergence_speed: float = 1e3  # [rad/s]
    tracking_weight: float = 1.0
    effort_weight: float = 1e-4
    violation_penalty: float = 100.0
    terminate_on_violation: bool = False
    terminate_on_capture: bool = False


@dataclass
class Episode:
    """One row's episode bookkeeping."""

    scenario: Scenario
    step: int = 0
    J: float = 0.0  # int tau^T tau dt so far [N^2 m^2 s]
    terminated: bool = False
    capture: CaptureMonitor = field(default_factory=CaptureMonitor)


def clearance_sensors(model: mujoco.MjModel) -> np.ndarray:
    """Addresses in ``sensordata`` of :data:`CLEARANCE_SENSORS`."""
    out = []
    for name in CLEARANCE_SENSORS:
        sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, name)
        if sid < 0:
            raise EnvError(
                f"the MJCF has no <distance> sensor named {name!r}: it measures the arm's clearance from the target"
            )
        out.append(int(model.sensor_adr[sid]))
    return np.array(out)


def limit_checks(model: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(qpos addresses, min, max)`` of the eq. 35 joints."""
    jids = [model.joint(j).id for j in CONSTRAINED_JOINTS]
    rng = model.jnt_range[jids]
    return model.jnt_qposadr[jids].copy(), rng[:, 0].copy(), rng[:, 1].copy()


# -- reset and observation ------------------------------------------------------------------
def reset_row(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    idx: Indices,
    scenario: Scenario,
    default_inertia: np.ndarray,
    noise=None,
    base_idx=None,
) -> Episode:
    """Put ``scenario``'s initial state (plus ``noise = (dq, dqdot)``) into ``data``; on the
    free-floating base (``base_idx``), with zero linear momentum (:mod:`~space_capture.envs.floating`)."""
    s, m, d = scenario, model, data
    inertia = s.target_inertia if s.target_inertia is not None else default_inertia
    if not (
        np.array_equal(m.body_inertia[idx.target_body], inertia)
        and np.array_equal(m.body_pos[idx.target_body], s.target_position)
    ):
        m.body_inertia[idx.target_body] = inertia
        m.body_pos[idx.target_body] = s.target_position
        # MuJoCo derives constants from these at compile time; without mj_setConst the
        # mass matrix would keep the old inertia while the bias forces use the new one.
        mujoco.mj_setConst(m, d)
    d.qpos[idx.qpos] = s.q0
    d.qvel[idx.dof] = s.qdot0
    if noise is not None:
        d.qpos[idx.qpos] += noise[0]
        d.qvel[idx.dof] += noise[1]
    d.qpos[idx.target_qpos : idx.target_qpos + 4] = euler321_to_quat(s.target_euler0)
    d.qvel[idx.target_dof : idx.target_dof + 3] = s.target_omega0
    d.time = 0.0
    d.ctrl[:] = 0.0
    d.qfrc_applied[:] = 0.0
    mujoco.mj_forward(m, d)
    if base_idx is not None:
        d.qvel[base_idx.dof] = floating.zero_momentum_base_velocity(m, d, base_idx)
        mujoco.mj_forward(m, d)
    return Episode(scenario)


def capture_kinematics(model, data, idx: Indices) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Capture point position, velocity and acceleration in N.

    Velocity is ``C_NT (omega_T x p)`` with ``p = [0, 0, rho_3]``: eq. 22 prints the cross
    product as ``p x omega_T``, which has the wrong sign (``v = omega x r``). The
    acceleration is ``C_NT (omega_dot x p + omega x (omega x p))`` with ``omega_dot`` from
    the target's Euler equations as integrated by MuJoCo (``qacc``).
    """
    d = data
    R = d.xmat[idx.target_body].reshape(3, 3)
    w = d.qvel[idx.target_dof : idx.target_dof + 3]
    wdot = d.qacc[idx.target_dof : idx.target_dof + 3]
    p = model.site_pos[idx.capture_site]
    wxp = cross3(w, p)
    return (d.site_xpos[idx.capture_site].copy(), R @ wxp, R @ (cross3(wdot, p) + cross3(w, wxp)))


def observe(model, data, idx: Indices, jac: np.ndarray, base_idx=None) -> np.ndarray:
    """The observation (:mod:`~space_capture.envs.observation`) of a forwarded ``data``; on
    the free-floating base (``base_idx``) with the base's position and velocity appended."""
    d = data
    obs = np.empty(OBS_DIM if base_idx is None else OBS_DIM_FLOATING)
    obs[SLICES["q"]] = d.qpos[idx.qpos]
    obs[SLICES["qdot"]] = d.qvel[idx.dof]
    obs[SLICES["target_quat"]] = d.qpos[idx.target_qpos : idx.target_qpos + 4]
    obs[SLICES["target_omega"]] = d.qvel[idx.target_dof : idx.target_dof + 3]
    obs[SLICES["target_position"]] = d.xpos[idx.target_body]
    pos, vel, acc = capture_kinematics(model, d, idx)
    obs[SLICES["capture_pos"]], obs[SLICES["capture_vel"]], obs[SLICES["capture_acc"]] = pos, vel, acc
    mujoco.mj_jacSite(model, d, jac, None, idx.ee_site)
    obs[SLICES["ee_pos"]] = d.site_xpos[idx.ee_site]
    obs[SLICES["ee_vel"]] = jac @ d.qvel
    if base_idx is not None:
        obs[SLICES["base_pos"]] = d.qpos[base_idx.qpos]
        obs[SLICES["base_vel"]] = d.qvel[base_idx.dof]
    return obs


def capture_errors(obs: np.ndarray) -> tuple[float, float]:
    """``|x_C - x_e|`` [m] and ``|v_C - v_e|`` [m/s] of an observation (the capture test)."""
    dx = obs[SLICES["capture_pos"]] - obs[SLICES["ee_pos"]]
    dv = obs[SLICES["capture_vel"]] - obs[SLICES["ee_vel"]]
    return float(np.sqrt(dx @ dx)), float(np.sqrt(dv @ dv))


def tracking_error(data, idx: Indices) -> float:
    """``|x_C - x_e|`` [m] of a forwarded ``data``."""
    return float(np.linalg.norm(data.site_xpos[idx.capture_site] - data.site_xpos[idx.ee_site]))


# -- physics ----------------------------------------------------------------------------------
class Lockstep:
    """One control interval of N rows (models and datas, one each) through ``mujoco.rollout``.

    A row diverges when its state leaves the finite numbers, a speed exceeds
    ``divergence_speed`` [rad/s], a coordinate exceeds the observation bound, or MuJoCo
    resets it. ``nthread`` > 0 steps the rows on a persistent pool of that many threads; 0 steps them on
    the calling thread. The rows' own ``MjData`` are not touched by the rollout (it steps
    scratch data); the interval's end state is written back into them.
    """

    def __init__(self, models: list, datas: list, idx: Indices, sem: Semantics, nthread: int = 0):
        if len(models) != len(datas) or not models:
            raise EnvError(f"Lockstep: {len(models)} models for {len(datas)} datas")
        self.models, self.datas, self.idx = list(models), list(datas), idx
        self.n, self.frame_skip = len(models), int(sem.frame_skip)
        m0 = models[0]
        self.nu, self.nv = m0.nu, m0.nv
        self.nstate = mujoco.mj_stateSize(m0, _STATE)
        self.sensors = clearance_sensors(m0)
        self.limit_adr, self.limit_lo, self.limit_hi = limit_checks(m0)
        self.divergence_speed = float(sem.divergence_speed)  # [rad/s]
        self.nthread = int(nthread)
        self._scratch = [mujoco.MjData(m0) for _ in range(max(1, self.nthread))]
        self._pool = mujoco.rollout.Rollout(nthread=self.nthread) if self.nthread > 0 else None
        self._state0 = np.empty((self.n, self.nstate))
        self._good = np.empty((self.n, self.nstate))  # each row's last finite state
        for r in range(self.n):
            self.mark_good(r)
        self._control = np.zeros((self.n, self.frame_skip, self.nu + self.nv))
        self._states = np.empty((self.n, self.frame_skip, self.nstate))
        self._sensor = np.empty((self.n, self.frame_skip, m0.nsensordata))
        # positions of qpos and time inside a FULLPHYSICS state vector
        self._time_col = 0
        self._qpos_cols = 1 + np.arange(m0.nq)
        self._qvel_cols = 1 + m0.nq + np.arange(m0.nv)

    def close(self) -> None:
        if self._pool is not None:
            self._pool.close()
            self._pool = None

    def mark_good(self, row: int) -> None:
        """Remember ``row``'s current state as the one a divergence goes back to (call it
        after a reset)."""
        mujoco.mj_getState(self.models[row], self.datas[row], self._good[row], _STATE)

    def times(self, row: int) -> np.ndarray:
        """The clock at the start of each physics step of the interval [s], as MuJoCo
        accumulates it (``time += timestep``), for the disturbance."""
        t = float(self.datas[row].time)
        h = float(self.models[row].opt.timestep)
        out = np.empty(self.frame_skip)
        for k in range(self.frame_skip):
            out[k] = t
            t = t + h
        return out

    def advance(self, rows, tau: np.ndarray, disturbances: list) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Step ``rows`` (indices) one control interval with torques ``tau`` (len(rows), 5)
        [N m, paper order] and, per row, a disturbance callable of time or None.

        Returns, per row, ``(clearance [m], violated, diverged)``: the least clearance and
        whether an eq. 35 range was left, over the interval's physics states; a diverged row
        is put back to its last finite state (:meth:`mark_good`).
        """
        rows = list(rows)
        k = len(rows)
        dofs = self.idx.dof
        ctrl = self._control[:k]
        ctrl[:] = 0.0
        for j, r in enumerate(rows):
            mujoco.mj_getState(self.models[r], self.datas[r], self._state0[j], _STATE)
            ctrl[j][:, self.idx.actuator] = tau[j]
            dist = disturbances[j]
            if dist is not None:
                ts = self.times(r)
                ctrl[j][:, self.nu + dofs] = np.array([dist(t) for t in ts])
        models = [self.models[r] for r in rows]
        states, sensors = self._states[:k], self._sensor[:k]
        if self._pool is None:
            mujoco.rollout.rollout(
                models,
                self._scratch[0],
                self._state0[:k],
                ctrl,
                control_spec=_CONTROL,
                state=states,
                sensordata=sensors,
            )
        else:
            self._pool.rollout(
                models, self._scratch, self._state0[:k], ctrl, control_spec=_CONTROL, state=states, sensordata=sensors
            )
        # every check at once, on the recorded states (N, frame_skip, nstate)
        h = np.array([m.opt.timestep for m in models])
        t0 = self._state0[:k, self._time_col]
        expected = t0[:, None] + h[:, None] * np.arange(1, self.frame_skip + 1)
        # MuJoCo resets a bad state (to qpos0, clock 0) and warns; the clock shows it
        reset = np.any(np.abs(states[:, :, self._time_col] - expected) > 1e-6 * h[:, None] + 1e-12, axis=1)
        qpos, qvel = states[:, :, self._qpos_cols], states[:, :, self._qvel_cols]
        finite = np.isfinite(qpos).all(axis=(1, 2)) & np.isfinite(qvel).all(axis=(1, 2))
        with np.errstate(invalid="ignore"):
            runaway = (np.abs(qvel[:, -1]).max(axis=1) > self.divergence_speed) | (
                np.abs(qpos[:, -1]).max(axis=1) > OBS_BOUND
            )
            lim = qpos[:, :, self.limit_adr]
            violated = np.any((lim <= self.limit_lo) | (lim >= self.limit_hi), axis=(1, 2))
        diverged = reset | ~finite | runaway
        violated &= ~diverged
        inner = sensors[:, 1:, :][:, :, self.sensors].reshape(k, -1)
        clearance = inner.min(axis=1) if inner.shape[1] else np.full(k, np.inf)
        for j, r in enumerate(rows):
            end = self._finish_row(r, j, ctrl[j, -1], bool(diverged[j]))
            clearance[j] = end if diverged[j] else min(clearance[j], end)
        return clearance, violated, diverged

    def _finish_row(self, r: int, j: int, last_control: np.ndarray, diverged: bool) -> float:
        """Write the interval's end state (or, diverged, the last finite one) into row
        ``r``'s data, forward it, and return its clearance [m]."""
        m, d = self.models[r], self.datas[r]
        d.ctrl[:] = last_control[: self.nu]
        d.qfrc_applied[:] = last_control[self.nu :]
        if diverged:  # back to the last finite state, so that obs and info never hold NaN
            mujoco.mj_setState(m, d, self._good[r], _STATE)
            d.qfrc_applied[:] = 0.0
            d.ctrl[:] = 0.0
        else:
            mujoco.mj_setState(m, d, self._states[j, -1], _STATE)
            self._good[r] = self._states[j, -1]
        mujoco.mj_forward(m, d)
        # sensors read the state at the start of each step: the end state is read here
        return self.clearance(r)

    def clearance(self, row: int) -> float:
        """Row ``row``'s clearance [m] at its current, forwarded state (the sensors)."""
        return float(self.datas[row].sensordata[self.sensors].min())


# -- the outcome of a step --------------------------------------------------------------------
def worst_step_cost(sem: Semantics, lo: np.ndarray, hi: np.ndarray, dt: float) -> float:
    """An upper bound of one step's cost that does not end the episode: the violation
    penalty, the tracking term at 6 m (farther than the arm and the capture point can be
    apart) and the effort at full torque on every motor."""
    full = float(np.sum(np.maximum(lo * lo, hi * hi))) * dt
    return sem.violation_penalty + sem.tracking_weight * 6.0 + sem.effort_weight * full


def outcome(
    sem: Semantics,
    ep: Episode,
    data,
    idx: Indices,
    obs: np.ndarray,
    tau: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    dt: float,
    clearance: float,
    violated: bool,
    diverged: bool,
    horizon: int,
    truncate: bool = False,
) -> tuple[float, bool, bool, dict]:
    """``(reward, terminated, truncated, info)`` of a step whose physics is done (module
    docstring); updates ``ep``. ``horizon`` is the time limit [steps]: a failure that ends
    the episode pays for every step up to it. With ``truncate`` the episode is truncated at
    it (the vector env); else a ``TimeLimit`` wrapper does that (the single env)."""
    applied = np.clip(tau, lo, hi)
    ep.step += 1
    effort = float(applied @ applied) * dt if not diverged else 0.0
    ep.J += effort
    collided = bool(clearance < sem.collision_margin) and not diverged
    error = tracking_error(data, idx)
    bad = collided or violated or diverged
    captured = ep.capture.update(float(data.time), *capture_errors(obs), failed=bad)
    info: dict[str, Any] = {
        "effort": effort,
        "J": ep.J,
        "tracking_error": error,
        "min_clearance": float(clearance),
        "collided": collided,
        "joint_limit_violated": bool(violated),
        "diverged": bool(diverged),
        "saturated": bool(np.any(applied != tau)),
        "time": float(data.time),
        "captured": captured,
        "capture_time_s": ep.capture.capture_time,
        "reward_tracking": -sem.tracking_weight * error,
        "reward_effort": -sem.effort_weight * effort,
        "reward_penalty": -sem.violation_penalty if bad else 0.0,
    }
    failed_out = bool(diverged) or (sem.terminate_on_violation and (collided or violated))
    if failed_out:  # a failure that ends the episode pays for every step it skips
        info["reward_penalty"] = -worst_step_cost(sem, lo, hi, dt) * (max(horizon - ep.step, 0) + 1)
    reward = info["reward_tracking"] + info["reward_effort"] + info["reward_penalty"]
    terminated = failed_out or (sem.terminate_on_capture and captured)
    ep.terminated = bool(terminated)
    truncated = truncate and ep.step >= horizon and not terminated
    return float(reward), bool(terminated), bool(truncated), info
