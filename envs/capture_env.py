"""The capture environment ``SpaceCapture-v0``."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import mujoco
import numpy as np
from gymnasium import spaces, utils
from gymnasium.envs.mujoco.mujoco_env import MujocoEnv

from space_capture.assets import SCENE_XML
from space_capture.envs.capture import CaptureMonitor
from space_capture.envs.model import CONSTRAINED_JOINTS, PAPER_JOINTS, Indices, check_public_names
from space_capture.envs.observation import OBS_BOUND, OBS_DIM, SLICES
from space_capture.envs.scenario import Scenario, load_scenario
from space_capture.errors import ActionError, ScenarioError
from space_capture.rotations import cross3, euler321_to_quat

_BAD_STATE_WARNINGS = (
    mujoco.mjtWarning.mjWARN_BADQACC,
    mujoco.mjtWarning.mjWARN_BADQPOS,
    mujoco.mjtWarning.mjWARN_BADQVEL,
)
_INTEGRATORS = {"RK4": mujoco.mjtIntegrator.mjINT_RK4, "Euler": mujoco.mjtIntegrator.mjINT_EULER,
                "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
                "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST}


def _has_display() -> bool:
    import os

    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


class SpaceCaptureEnv(MujocoEnv, utils.EzPickle):
    """A 3-DOF servicer with a 2-link arm capturing a tumbling target (zero gravity).

    The servicer's centre is fixed at the inertial origin; its attitude (3-2-1 Euler angles)
    and the two arm joints are the generalised coordinates ``q_s`` of eq. 9. The target
    rotates torque-free about its fixed centre (eq. 20). The episode succeeds when the
    end-effector tracks the capture point (eq. 21) without a joint-limit violation (eq. 35)
    or a collision.

    ## Action space
    ``Box(-1000, 1000, (5,), float32)``: the generalised torques ``tau_s`` of eq. 10 in the
    paper's order. The bounds are the motors' ``ctrlrange`` in the MJCF; a larger value is
    clamped by the motor and flagged ``saturated`` in ``info``.

    | Index | Torque | Unit |
    |---|---|---|
    | 0 | `tau_phi` (servicer roll) | N m |
    | 1 | `tau_theta` (servicer pitch) | N m |
    | 2 | `tau_psi` (servicer yaw) | N m |
    | 3 | `tau_1` (arm joint 1) | N m |
    | 4 | `tau_2` (arm joint 2) | N m |

    ## Observation space
    ``Box(-1e6, 1e6, (35,), float64)``, laid out by :data:`space_capture.envs.observation.FIELDS`:

    | Index | Name | Unit | Description |
    |---|---|---|---|
    | 0-4 | `q` | rad | servicer Euler angles and arm joints [phi, theta, psi, theta1, theta2] (eq. 9) |
    | 5-9 | `qdot` | rad/s | their rates |
    | 10-13 | `target_quat` | - | target attitude quaternion (w, x, y, z), C_NT |
    | 14-16 | `target_omega` | rad/s | target body rates omega_T in the target frame (eq. 20) |
    | 17-19 | `target_position` | m | target centre r_T in N |
    | 20-22 | `capture_pos` | m | capture point r_C in N (eq. 21) |
    | 23-25 | `capture_vel` | m/s | capture point velocity in N (eq. 22, sign-corrected) |
    | 26-28 | `capture_acc` | m/s^2 | capture point acceleration in N |
    | 29-31 | `ee_pos` | m | end-effector position x_e in N |
    | 32-34 | `ee_vel` | m/s | end-effector velocity in N (eq. 23) |

    ## Timing
    ``dt`` is the scenario's ``control_dt`` (0.1 s in the paper). Within it the action is
    held and the physics takes ``control_dt / physics_dt`` steps (0.01 s, RK4 by default).
    The disturbance ``d(t)`` of the scenario is applied as a generalised force (eq. 10),
    updated at every physics step. An episode is truncated after ``duration / control_dt``
    steps (50 for the paper's scenarios).

    ## Reward
    ``r = reward_tracking + reward_effort + reward_penalty`` with

    * ``reward_tracking = -tracking_weight * |x_C - x_e|`` [1/m],
    * ``reward_effort = -effort_weight * tau^T tau dt`` (the step's share of J, eq. 34),
    * ``reward_penalty = -violation_penalty`` on a step with a collision, a joint-limit
      violation or divergence, else 0.

    Each term is in ``info``.

    ## Info
    ``effort`` (``tau^T tau dt`` of this step [N^2 m^2 s]), ``J`` (running eq. 34 integral),
    ``captured``, ``capture_time_s`` [s] (see Capture),
    ``tracking_error`` [m], ``min_clearance`` (least distance between the arm's and the
    target's collision geometry over the step's physics states [m], negative when
    penetrating), ``collided``, ``joint_limit_violated`` (an arm joint outside eq. 35 during
    the step), ``diverged``, ``saturated``, ``time`` [s] and the three reward terms.

    ## Termination
    ``terminated`` is True when the simulation diverges (a non-finite state, a rate above
    ``divergence_speed``, a coordinate beyond the observation bound 1e6, or a MuJoCo
    bad-state warning): the env then restores the last finite state, so the
    observation never holds NaN, and sets ``info["diverged"]``. With
    ``terminate_on_violation=True`` a collision or joint-limit violation also terminates;
    with ``terminate_on_capture=True`` the capture does (post-capture detumbling is out of
    scope).

    ## Capture
    ``info["captured"]`` becomes True (and stays so) once the end-effector has stayed within
    2 cm of the capture point with a relative speed of at most 0.05 m/s for 1 s, with no
    collision, joint-limit violation or divergence before; ``info["capture_time_s"]`` is the
    end of that second, else ``None`` (:mod:`space_capture.envs.capture`).

    ## Arguments
    ``scenario`` (a shipped name, a TOML path or a :class:`Scenario`), ``physics_dt`` [s],
    ``integrator`` (``"RK4"``, ``"Euler"``, ``"implicit"``, ``"implicitfast"``),
    ``enforce_joint_limits`` (make the eq. 35 ranges hard stops), ``terminate_on_violation``,
    ``terminate_on_capture``,
    ``tracking_weight``, ``effort_weight``, ``violation_penalty``, ``collision_margin`` [m]
    (clearance below which ``collided`` is set), ``divergence_speed`` [rad/s],
    ``render_mode``, ``width``, ``height``, ``camera_name``, ``model_path``.

    ``reset(options={"scenario": ...})`` switches the scenario for that episode and after.

    ## Version history
    * v0: initial release. Later additions that keep every earlier result: the ``captured``
      and ``capture_time_s`` info keys and ``terminate_on_capture`` (0.2).
    """

    metadata = {"render_modes": ["human", "rgb_array", "depth_array"], "render_fps": 10}

    def __init__(
        self,
        scenario: str | Path | Scenario = "training",
        physics_dt: float = 0.01,
        integrator: str = "RK4",
        enforce_joint_limits: bool = False,
        terminate_on_violation: bool = False,
        terminate_on_capture: bool = False,
        tracking_weight: float = 1.0,
        effort_weight: float = 1e-4,
        violation_penalty: float = 100.0,
        collision_margin: float = 0.0,
        divergence_speed: float = 1e3,
        render_mode: str | None = None,
        width: int = 640,
        height: int = 480,
        camera_name: str | None = "overview",
        model_path: str | Path | None = None,
    ):
        utils.EzPickle.__init__(
            self, scenario, physics_dt, integrator, enforce_joint_limits, terminate_on_violation,
            terminate_on_capture, tracking_weight, effort_weight, violation_penalty, collision_margin, divergence_speed,
            render_mode, width, height, camera_name, model_path,
        )
        self.scenario = load_scenario(scenario)
        if not (np.isfinite(physics_dt) and physics_dt > 0):
            raise ScenarioError(f"physics_dt={physics_dt!r} must be a finite positive number")
        if integrator not in _INTEGRATORS:
            raise ScenarioError(f"integrator={integrator!r} must be one of {sorted(_INTEGRATORS)}")
        for name, v in (("tracking_weight", tracking_weight), ("effort_weight", effort_weight),
                        ("violation_penalty", violation_penalty),
                        ("divergence_speed", divergence_speed)):
            if not (np.isfinite(v) and v >= 0):
                raise ScenarioError(f"{name}={v!r} must be finite and >= 0")
        self._physics_dt = float(physics_dt)
        self._integrator = integrator
        frame_skip = self._frame_skip_for(self.scenario)
        # Per instance: the frame rate follows the scenario's dt, and "human" (a GLFW window)
        # is offered only where a display exists.
        modes = [m for m in self.metadata["render_modes"] if m != "human" or _has_display()]
        self.metadata = dict(self.metadata, render_modes=modes,
                             render_fps=int(round(1.0 / self.scenario.control_dt)))
        self.tracking_weight = float(tracking_weight)
        self.effort_weight = float(effort_weight)
        self.violation_penalty = float(violation_penalty)
        self.collision_margin = float(collision_margin)
        self.divergence_speed = float(divergence_speed)
        self.terminate_on_violation = bool(terminate_on_violation)
        self.terminate_on_capture = bool(terminate_on_capture)
        self.capture = CaptureMonitor()
        MujocoEnv.__init__(
            self,
            str(Path(model_path).resolve()) if model_path else str(SCENE_XML),
            frame_skip,
            observation_space=spaces.Box(-OBS_BOUND, OBS_BOUND, shape=(OBS_DIM,), dtype=np.float64),
            render_mode=render_mode,
            width=width,
            height=height,
            camera_name=camera_name,
        )
        check_public_names(self.model)
        self.idx = Indices.from_model(self.model)
        # The motors are declared in paper order; the action maps through idx.actuator anyway.
        ctrl = self.model.actuator_ctrlrange[self.idx.actuator]
        self.action_space = spaces.Box(
            ctrl[:, 0].astype(np.float32), ctrl[:, 1].astype(np.float32), dtype=np.float32
        )
        self._geom_pairs = [(int(a), int(b)) for a in self.idx.arm_geoms for b in self.idx.target_geoms]
        # (qpos address, min, max) of each eq. 35 joint, as plain numbers for the hot loop
        self._limit_checks = [
            (int(self.model.jnt_qposadr[jid]), *map(float, self.model.jnt_range[jid]))
            for jid in (self.model.joint(j).id for j in CONSTRAINED_JOINTS)
        ]
        if enforce_joint_limits:
            for j in CONSTRAINED_JOINTS:
                self.model.jnt_limited[self.model.joint(j).id] = 1
        self._default_target_inertia = self.model.body_inertia[self.idx.target_body].copy()
        self._cap_local = self.model.site_pos[self.idx.capture_site].copy()
        self._jac = np.zeros((3, self.model.nv))
        self._step_count = 0
        self._J = 0.0

    # -- simulation set-up -------------------------------------------------------------
    def _frame_skip_for(self, scenario: Scenario) -> int:
        ratio = scenario.control_dt / self._physics_dt
        if abs(ratio - round(ratio)) > 1e-9 * ratio or round(ratio) < 1:
            raise ScenarioError(
                f"{scenario.source}: key 'control_dt' = {scenario.control_dt!r}: must be a whole "
                f"multiple of physics_dt={self._physics_dt!r}"
            )
        return int(round(ratio))

    def _initialize_simulation(self):
        model, data = super()._initialize_simulation()
        model.opt.timestep = self._physics_dt
        model.opt.integrator = _INTEGRATORS[self._integrator]
        return model, data

    # -- Gymnasium API ------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        if options and "scenario" in options:
            scenario = load_scenario(options["scenario"])
            if scenario.control_dt != self.scenario.control_dt:
                raise ScenarioError(
                    f"{scenario.source}: key 'control_dt' = {scenario.control_dt!r}: must equal "
                    f"the env's dt {self.scenario.control_dt!r}; make a new env instead"
                )
            self.scenario = scenario
        return super().reset(seed=seed, options=options)

    def reset_model(self) -> np.ndarray:
        s, m, d, idx = self.scenario, self.model, self.data, self.idx
        inertia = s.target_inertia if s.target_inertia is not None else self._default_target_inertia
        if not (np.array_equal(m.body_inertia[idx.target_body], inertia)
                and np.array_equal(m.body_pos[idx.target_body], s.target_position)):
            m.body_inertia[idx.target_body] = inertia
            m.body_pos[idx.target_body] = s.target_position
            # MuJoCo derives constants from these at compile time; without mj_setConst the
            # mass matrix would keep the old inertia while the bias forces use the new one.
            mujoco.mj_setConst(m, d)
        d.qpos[idx.qpos] = s.q0
        d.qvel[idx.dof] = s.qdot0
        d.qpos[idx.target_qpos : idx.target_qpos + 4] = euler321_to_quat(s.target_euler0)
        d.qvel[idx.target_dof : idx.target_dof + 3] = s.target_omega0
        d.time = 0.0
        mujoco.mj_forward(m, d)
        self._last_good = (d.qpos.copy(), d.qvel.copy(), d.time)
        self._step_count = 0
        self._J = 0.0
        obs = self._get_obs()
        self.capture.reset()
        self.capture.update(0.0, *self._capture_errors(obs))
        return obs

    def _get_reset_info(self) -> dict[str, Any]:
        clearance = self._clearance()
        return {"tracking_error": self.tracking_error(), "min_clearance": clearance,
                "J": 0.0, "time": 0.0, "scenario": self.scenario.name,
                "captured": self.capture.captured, "capture_time_s": self.capture.capture_time}

    def step(self, action):
        tau = self._check_action(action)
        m, d, idx = self.model, self.data, self.idx
        d.ctrl[idx.actuator] = tau
        lo, hi = m.actuator_ctrlrange[idx.actuator].T
        applied = np.clip(tau, lo, hi)
        warnings0 = sum(d.warning[w].number for w in _BAD_STATE_WARNINGS)
        disturbance = self.scenario.disturbance if self.scenario.disturbance.active else None
        clearance, violated = np.inf, False
        (a1, lo1, hi1), (a2, lo2, hi2) = self._limit_checks
        pairs = self._geom_pairs
        # One physics step at a time: the disturbance is re-evaluated at each step, and the
        # clearance and the joint ranges are checked at every physics state, so that a
        # brief collision or violation between two control instants is not missed.
        for _ in range(self.frame_skip):
            if disturbance is not None:
                d.qfrc_applied[idx.dof] = disturbance(d.time)
            mujoco.mj_step(m, d)
            mujoco.mj_kinematics(m, d)
            for g1, g2 in pairs:
                c = mujoco.mj_geomDistance(m, d, g1, g2, 10.0, None)
                if c < clearance:
                    clearance = c
            if not (lo1 < d.qpos[a1] < hi1 and lo2 < d.qpos[a2] < hi2):
                violated = True
        diverged = self._is_diverged(warnings0)
        if diverged:  # back to the last finite state, so that obs and info never hold NaN
            d.qpos[:], d.qvel[:], d.time = self._last_good
            d.qfrc_applied[:] = 0.0
            d.ctrl[:] = 0.0
            violated = False
        mujoco.mj_forward(m, d)
        if not diverged:
            self._last_good = (d.qpos.copy(), d.qvel.copy(), d.time)
        clearance = self._clearance() if diverged else min(clearance, self._clearance())
        self._step_count += 1
        dt = self.dt
        effort = float(applied @ applied) * dt if not diverged else 0.0
        self._J += effort
        collided = bool(clearance < self.collision_margin) and not diverged
        error = self.tracking_error()
        bad = collided or violated or diverged
        obs = self._get_obs()
        captured = self.capture.update(float(d.time), *self._capture_errors(obs), failed=bad)
        info = {
            "effort": effort,
            "J": self._J,
            "tracking_error": error,
            "min_clearance": float(clearance),
            "collided": collided,
            "joint_limit_violated": bool(violated),
            "diverged": diverged,
            "saturated": bool(np.any(applied != tau)),
            "time": float(d.time),
            "captured": captured,
            "capture_time_s": self.capture.capture_time,
            "reward_tracking": -self.tracking_weight * error,
            "reward_effort": -self.effort_weight * effort,
            "reward_penalty": -self.violation_penalty if bad else 0.0,
        }
        reward = info["reward_tracking"] + info["reward_effort"] + info["reward_penalty"]
        terminated = (diverged or (self.terminate_on_violation and (collided or violated))
                      or (self.terminate_on_capture and captured))
        truncated = self._step_count >= self.scenario.n_steps and not terminated
        if self.render_mode == "human":
            self.render()
        return obs, float(reward), bool(terminated), bool(truncated), info

    # -- helpers --------------------------------------------------------------------------
    def _check_action(self, action) -> np.ndarray:
        try:
            tau = np.asarray(action, dtype=np.float64)
        except (TypeError, ValueError):
            raise ActionError(f"action must be 5 numbers [N m], got {action!r}") from None
        if tau.shape != (5,):
            raise ActionError(f"action must have shape (5,) [N m, paper order], got shape {tau.shape}")
        if not np.all(np.isfinite(tau)):
            bad = {PAPER_JOINTS[i]: float(tau[i]) for i in np.flatnonzero(~np.isfinite(tau))}
            raise ActionError(f"action holds non-finite torques {bad}")
        return tau

    def _is_diverged(self, warnings0: int) -> bool:
        d = self.data
        if sum(d.warning[w].number for w in _BAD_STATE_WARNINGS) > warnings0:
            return True
        if not (np.isfinite(d.qpos).all() and np.isfinite(d.qvel).all()):
            return True
        if np.max(np.abs(d.qvel)) > self.divergence_speed:
            return True
        return bool(np.max(np.abs(d.qpos)) > OBS_BOUND)

    @staticmethod
    def _capture_errors(obs: np.ndarray) -> tuple[float, float]:
        """``|x_C - x_e|`` [m] and ``|v_C - v_e|`` [m/s] of an observation (the capture test)."""
        dx = obs[SLICES["capture_pos"]] - obs[SLICES["ee_pos"]]
        dv = obs[SLICES["capture_vel"]] - obs[SLICES["ee_vel"]]
        return float(np.sqrt(dx @ dx)), float(np.sqrt(dv @ dv))

    def _clearance(self) -> float:
        m, d = self.model, self.data
        return float(min(mujoco.mj_geomDistance(m, d, a, b, 10.0, None) for a, b in self._geom_pairs))

    def q(self) -> np.ndarray:
        """Generalised coordinates in paper order [rad]."""
        return self.data.qpos[self.idx.qpos].copy()

    def qdot(self) -> np.ndarray:
        return self.data.qvel[self.idx.dof].copy()

    def tracking_error(self) -> float:
        """``|x_C - x_e|`` [m] at the current state."""
        d = self.data
        return float(np.linalg.norm(d.site_xpos[self.idx.capture_site] - d.site_xpos[self.idx.ee_site]))

    def capture_kinematics(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Capture point position, velocity and acceleration in N.

        Velocity is ``C_NT (omega_T x p)`` with ``p = [0, 0, rho_3]``: eq. 22 prints the cross
        product as ``p x omega_T``, which has the wrong sign (``v = omega x r``). The
        acceleration is ``C_NT (omega_dot x p + omega x (omega x p))`` with ``omega_dot`` from
        the target's Euler equations as integrated by MuJoCo (``qacc``).
        """
        d, idx = self.data, self.idx
        R = d.xmat[idx.target_body].reshape(3, 3)
        w = d.qvel[idx.target_dof : idx.target_dof + 3]
        wdot = d.qacc[idx.target_dof : idx.target_dof + 3]
        p = self._cap_local
        wxp = cross3(w, p)
        return (d.site_xpos[idx.capture_site].copy(), R @ wxp,
                R @ (cross3(wdot, p) + cross3(w, wxp)))

    def _get_obs(self) -> np.ndarray:
        m, d, idx = self.model, self.data, self.idx
        obs = np.empty(OBS_DIM)
        obs[SLICES["q"]] = d.qpos[idx.qpos]
        obs[SLICES["qdot"]] = d.qvel[idx.dof]
        obs[SLICES["target_quat"]] = d.qpos[idx.target_qpos : idx.target_qpos + 4]
        obs[SLICES["target_omega"]] = d.qvel[idx.target_dof : idx.target_dof + 3]
        obs[SLICES["target_position"]] = d.xpos[idx.target_body]
        pos, vel, acc = self.capture_kinematics()
        obs[SLICES["capture_pos"]], obs[SLICES["capture_vel"]], obs[SLICES["capture_acc"]] = pos, vel, acc
        mujoco.mj_jacSite(m, d, self._jac, None, idx.ee_site)
        obs[SLICES["ee_pos"]] = d.site_xpos[idx.ee_site]
        obs[SLICES["ee_vel"]] = self._jac @ d.qvel
        return obs

    # -- pickling: constructor arguments (EzPickle) plus the simulation state ------------
    def __getstate__(self):
        state = utils.EzPickle.__getstate__(self)
        state["_sim"] = {
            "scenario": self.scenario, "qpos": self.data.qpos.copy(), "qvel": self.data.qvel.copy(),
            "time": self.data.time, "ctrl": self.data.ctrl.copy(), "step": self._step_count,
            "J": self._J, "capture": self.capture,
        }
        return state

    def __setstate__(self, state):
        sim = state.pop("_sim", None)
        utils.EzPickle.__setstate__(self, state)
        if sim is not None:
            self.scenario = sim["scenario"]
            self.reset_model()
            self.data.qpos[:], self.data.qvel[:] = sim["qpos"], sim["qvel"]
            self.data.time, self.data.ctrl[:] = sim["time"], sim["ctrl"]
            mujoco.mj_forward(self.model, self.data)
            self._last_good = (self.data.qpos.copy(), self.data.qvel.copy(), self.data.time)
            self._step_count, self._J = sim["step"], sim["J"]
            self.capture = sim.get("capture", self.capture)
