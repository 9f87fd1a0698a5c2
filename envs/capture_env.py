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
from space_capture.errors import ActionError, EnvError, ScenarioError
from space_capture.rotations import cross3, euler321_to_quat

_BAD_STATE_WARNINGS = (
    mujoco.mjtWarning.mjWARN_BADQACC,
    mujoco.mjtWarning.mjWARN_BADQPOS,
    mujoco.mjtWarning.mjWARN_BADQVEL,
)
#: ``render_quality``: "fast" renders without shadows and reflections (the default, for
#: RL and quick looks), "high" with the MJCF's shadows and reflections (the CLI's videos).
RENDER_QUALITIES = ("fast", "high")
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
    paper's order. The bounds are the motors' ``ctrlrange`` in the MJCF (or ``torque_limit``);
    a larger value is clamped by the motor and flagged ``saturated`` in ``info``. With
    ``normalize_actions=True`` the action is ``Box(-1, 1, (5,), float32)`` instead, mapped
    linearly onto that range (:meth:`torque_from_action`, :meth:`action_from_torque`).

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
    updated at every physics step.

    ## Episode length
    By Gymnasium's rules the env never truncates itself: ``gym.make`` wraps it in a
    ``TimeLimit`` at the scenario's ``duration / control_dt`` steps (:attr:`episode_steps`,
    50 for the paper's scenarios, re-read at each reset), or at an explicit
    ``max_episode_steps``, which wins and may run past the scenario's duration
    (:mod:`space_capture.envs.time_limit`). The bare class has no limit.

    ## Reward
    ``r = reward_tracking + reward_effort + reward_penalty`` with

    * ``reward_tracking = -tracking_weight * |x_C - x_e|`` [1/m],
    * ``reward_effort = -effort_weight * tau^T tau dt`` (the step's share of J, eq. 34),
    * ``reward_penalty = -violation_penalty`` on a step with a collision, a joint-limit
      violation or divergence, else 0; on a step whose failure ends the episode
      (divergence, or a violation with ``terminate_on_violation``) it is
      ``-worst_step_cost() * (steps left + 1)`` instead, so that no failure is ever cheaper
      than any continuation without one (:meth:`worst_step_cost` bounds one step's cost;
      the steps left count to the time limit, :attr:`horizon`).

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
    ``render_mode`` (``"rgb_array"``, ``"depth_array"``, ``"rgbd_tuple"``, or ``"human"`` where
    a display exists; without one ``"human"`` raises :class:`~space_capture.errors.EnvError`),
    ``width``, ``height``, ``camera_name`` (an unknown name is an error), ``model_path``,
    ``render_quality`` (``"fast"``, the default: no shadows and no reflections, for RL and
    quick looks; ``"high"``: the MJCF's shadows and reflections, as the ``render`` and
    ``bench`` CLIs record their videos);
    ``torque_limit`` [N m] (a number or 5 values: the motors' symmetric range; ``None`` keeps
    the MJCF's +-1000 N m, the paper's; CLIK needs at most 245 N m on the paper's scenarios),
    ``normalize_actions`` (the action space becomes ``Box(-1, 1)``, mapped linearly onto the
    motors' range: for RL), ``reset_noise_scale`` (uniform noise of this half-width added to
    the servicer's and the arm's initial coordinates [rad] and rates [rad/s] at each reset,
    drawn from ``np_random``; 0 keeps the scenario exact), and Gymnasium v5's ``xml_file``
    (same as ``model_path``), ``frame_skip`` (must equal ``control_dt / physics_dt``, which
    sets it), ``default_camera_config``, ``camera_id``, ``max_geom`` and ``visual_options``.

    ``reset(options={"scenario": ...})`` switches the scenario for that episode and after.

    ## Version history
    * v0: initial release. Later additions that keep every earlier result: the ``captured``
      and ``capture_time_s`` info keys and ``terminate_on_capture``; ``torque_limit``,
      ``normalize_actions``, ``reset_noise_scale``, ``rgbd_tuple``, the v5 keywords and
      ``render_quality`` (0.2; ``rgb_array`` frames are now ``"fast"`` unless asked). Since
      0.2 the env no longer truncates itself: ``gym.make``'s ``TimeLimit`` does, at the same
      step for the scenario's default.
    """

    metadata = {"render_modes": ["human", "rgb_array", "depth_array", "rgbd_tuple"], "render_fps": 10}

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
        torque_limit=None,
        normalize_actions: bool = False,
        reset_noise_scale: float = 0.0,
        xml_file: str | Path | None = None,
        frame_skip: int | None = None,
        default_camera_config: dict | None = None,
        camera_id: int | None = None,
        max_geom: int = 1000,
        visual_options: dict | None = None,
        render_quality: str = "fast",
    ):
        utils.EzPickle.__init__(
            self, scenario=scenario, physics_dt=physics_dt, integrator=integrator,
            enforce_joint_limits=enforce_joint_limits, terminate_on_violation=terminate_on_violation,
            terminate_on_capture=terminate_on_capture, tracking_weight=tracking_weight,
            effort_weight=effort_weight, violation_penalty=violation_penalty,
            collision_margin=collision_margin, divergence_speed=divergence_speed,
            render_mode=render_mode, width=width, height=height, camera_name=camera_name,
            model_path=model_path, torque_limit=torque_limit, normalize_actions=normalize_actions,
            reset_noise_scale=reset_noise_scale, xml_file=xml_file, frame_skip=frame_skip,
            default_camera_config=default_camera_config, camera_id=camera_id, max_geom=max_geom,
            visual_options=visual_options, render_quality=render_quality,
        )
        if render_quality not in RENDER_QUALITIES:
            raise EnvError(f"render_quality={render_quality!r} must be one of {list(RENDER_QUALITIES)}")
        if xml_file is not None and model_path is not None and Path(xml_file) != Path(model_path):
            raise EnvError(f"xml_file={str(xml_file)!r} and model_path={str(model_path)!r} name two "
                           "models; give one")
        model_path = xml_file if xml_file is not None else model_path
        if render_mode == "human" and not _has_display():
            raise EnvError("render_mode='human' needs a display ($DISPLAY or $WAYLAND_DISPLAY); "
                           "use 'rgb_array' (or `space-capture render`) to record videos headless")
        if not (isinstance(collision_margin, (int, float)) and np.isfinite(collision_margin)):
            raise EnvError(f"collision_margin={collision_margin!r} must be a finite number [m]")
        if not (isinstance(divergence_speed, (int, float)) and divergence_speed > 0):
            raise EnvError(f"divergence_speed={divergence_speed!r} must be a number > 0 [rad/s]")
        if not (isinstance(reset_noise_scale, (int, float)) and 0 <= reset_noise_scale < 1):
            raise EnvError(f"reset_noise_scale={reset_noise_scale!r} must be in [0, 1) [rad, rad/s]")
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
        steps = self._frame_skip_for(self.scenario)
        if frame_skip is not None and frame_skip != steps:
            raise EnvError(f"frame_skip={frame_skip!r} contradicts control_dt / physics_dt = "
                           f"{self.scenario.control_dt} / {self._physics_dt} = {steps}; set physics_dt "
                           "instead (frame_skip follows from it)")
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
        self._terminated = False
        self.reset_noise_scale = float(reset_noise_scale)
        path = str(Path(model_path).resolve()) if model_path else str(SCENE_XML)
        if camera_name is not None and camera_id is not None:
            raise EnvError(f"camera_name={camera_name!r} and camera_id={camera_id!r}: give one")
        if camera_id is not None:
            camera_name = None
        MujocoEnv.__init__(
            self,
            path,
            steps,
            observation_space=spaces.Box(-OBS_BOUND, OBS_BOUND, shape=(OBS_DIM,), dtype=np.float64),
            render_mode=render_mode,
            width=width,
            height=height,
            camera_id=camera_id,
            camera_name=camera_name,
            default_camera_config=default_camera_config,
            max_geom=max_geom,
            visual_options={} if visual_options is None else visual_options,  # gymnasium 1.1 needs a dict
        )
        check_public_names(self.model)
        self.render_quality = render_quality
        if render_quality == "fast":  # visual-only fields: the physics is the same
            self.model.light_castshadow[:] = 0
            self.model.mat_reflectance[:] = 0.0
        if camera_name is not None and mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_CAMERA, camera_name) < 0:
            cams = [self.model.camera(i).name for i in range(self.model.ncam)]
            raise EnvError(f"camera_name={camera_name!r}: the model has no such camera (it has {cams})")
        self.idx = Indices.from_model(self.model)
        self._set_torque_limit(torque_limit)
        # The motors are declared in paper order; the action maps through idx.actuator anyway.
        ctrl = self.model.actuator_ctrlrange[self.idx.actuator]
        self.normalize_actions = bool(normalize_actions)
        if self.normalize_actions:  # Box(-1, 1) mapped linearly onto each motor's range
            self.action_space = spaces.Box(-1.0, 1.0, shape=(len(ctrl),), dtype=np.float32)
        else:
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
        self.time_limit_steps: int | None = None  # set by gym.make's explicit max_episode_steps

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
        if self.reset_noise_scale > 0:  # v5's reset noise on the servicer and the arm
            k = self.reset_noise_scale
            d.qpos[idx.qpos] += self.np_random.uniform(-k, k, size=len(idx.qpos))
            d.qvel[idx.dof] += self.np_random.uniform(-k, k, size=len(idx.dof))
        d.qpos[idx.target_qpos : idx.target_qpos + 4] = euler321_to_quat(s.target_euler0)
        d.qvel[idx.target_dof : idx.target_dof + 3] = s.target_omega0
        d.time = 0.0
        mujoco.mj_forward(m, d)
        self._last_good = (d.qpos.copy(), d.qvel.copy(), d.time)
        self._step_count = 0
        self._J = 0.0
        self._terminated = False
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
        if self._terminated:
            raise EnvError("step() after the episode terminated (divergence, a violation with "
                           "terminate_on_violation, or a capture with terminate_on_capture): call reset()")
        tau = self.torque_from_action(self._check_action(action))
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
        failed_out = diverged or (self.terminate_on_violation and (collided or violated))
        if failed_out:  # a failure that ends the episode pays for every step it skips
            info["reward_penalty"] = -self.worst_step_cost() * (max(self.horizon - self._step_count, 0) + 1)
        reward = info["reward_tracking"] + info["reward_effort"] + info["reward_penalty"]
        terminated = failed_out or (self.terminate_on_capture and captured)
        self._terminated = bool(terminated)
        if self.render_mode == "human":
            self.render()
        return obs, float(reward), bool(terminated), False, info  # TimeLimit truncates

    @property
    def episode_steps(self) -> int:
        """Control steps of the scenario's episode, ``duration / control_dt``: the default
        time limit that ``gym.make`` applies."""
        return self.scenario.n_steps

    @property
    def horizon(self) -> int:
        """The time limit in steps: an explicit ``max_episode_steps`` of ``gym.make``
        (:attr:`time_limit_steps`), else :attr:`episode_steps`."""
        return self.time_limit_steps if self.time_limit_steps is not None else self.episode_steps

    def worst_step_cost(self) -> float:
        """An upper bound of one step's cost that does not end the episode: the violation
        penalty, the tracking term at 6 m (farther than the arm and the capture point can be
        apart) and the effort at full torque on every motor."""
        lo, hi = self.torque_bounds
        full = float(np.sum(np.maximum(lo * lo, hi * hi))) * self.dt
        return self.violation_penalty + self.tracking_weight * 6.0 + self.effort_weight * full

    # -- actions ----------------------------------------------------------------------------
    def _set_torque_limit(self, torque_limit) -> None:
        """``torque_limit`` [N m] (a scalar or 5 values, paper order) sets the motors' symmetric
        ``ctrlrange``; ``None`` keeps the MJCF's (the paper's +-1000 N m)."""
        if torque_limit is None:
            return
        lim = np.broadcast_to(np.asarray(torque_limit, dtype=float), (5,)) if np.ndim(torque_limit) == 0 \
            else np.asarray(torque_limit, dtype=float)
        if lim.shape != (5,) or not (np.all(np.isfinite(lim)) and np.all(lim > 0)):
            raise EnvError(f"torque_limit={torque_limit!r} must be a number or 5 numbers > 0 [N m]")
        self.model.actuator_ctrlrange[self.idx.actuator] = np.stack([-lim, lim], axis=1)

    @property
    def torque_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """The motors' range ``(low, high)`` [N m], paper order."""
        lo, hi = self.model.actuator_ctrlrange[self.idx.actuator].T
        return lo.copy(), hi.copy()

    def torque_from_action(self, action: np.ndarray) -> np.ndarray:
        """Torques [N m] of an action: the action itself, or with ``normalize_actions`` its
        linear map from [-1, 1] onto the motors' range."""
        if not self.normalize_actions:
            return action
        lo, hi = self.torque_bounds
        return lo + (action + 1.0) * 0.5 * (hi - lo)

    def action_from_torque(self, tau) -> np.ndarray:
        """The action that applies torques ``tau`` [N m] (a controller's output)."""
        tau = np.asarray(tau, dtype=np.float64)
        if not self.normalize_actions:
            return tau
        lo, hi = self.torque_bounds
        return 2.0 * (tau - lo) / (hi - lo) - 1.0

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
            "J": self._J, "capture": self.capture, "time_limit_steps": self.time_limit_steps,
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
            self.time_limit_steps = sim.get("time_limit_steps")
