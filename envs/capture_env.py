"""The capture environment ``SpaceCapture-v0``."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
from gymnasium import logger as gym_logger
from gymnasium import spaces, utils
from gymnasium.envs.mujoco.mujoco_env import MujocoEnv
from gymnasium.utils import seeding

from space_capture.assets import SCENE_XML
from space_capture.checks import is_count, is_real, require_non_negative, short_repr
from space_capture.envs import core, floating
from space_capture.envs.model import CONSTRAINED_JOINTS, PAPER_JOINTS, Indices, check_public_names
from space_capture.envs.observation import OBS_BOUND, obs_dim
from space_capture.envs.scenario import MAX_CONTROL_STEPS, Scenario, load_scenario
from space_capture.errors import ActionError, EnvError, ResetNeededError, ScenarioError
from space_capture.fileio import usable_path

#: ``render_quality``: "fast" renders without shadows and reflections (the default, for
#: RL and quick looks), "high" with the MJCF's shadows and reflections (the CLI's videos).
RENDER_QUALITIES = ("fast", "high")
_INTEGRATORS = {
    "RK4": mujoco.mjtIntegrator.mjINT_RK4,
    "Euler": mujoco.mjtIntegrator.mjINT_EULER,
    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
}


def _has_display() -> bool:
    import os

    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


#: Normalised actions are taken within this bound before their map onto the motors' range
#: (far past it anyway, where the motors saturate), so that the map never overflows.
ACTION_BOUND = 1e6


def torque_of_action(action: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Torques [N m] of normalised actions: the linear map from [-1, 1] onto ``[lo, hi]``
    (any leading axes), of the actions taken within :data:`ACTION_BOUND`."""
    action = np.minimum(np.maximum(action, -ACTION_BOUND), ACTION_BOUND)
    return lo + (action + 1.0) * 0.5 * (hi - lo)


def action_of_torque(tau: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """The normalised actions of torques ``tau`` [N m]: the inverse of :func:`torque_of_action`."""
    return 2.0 * (tau - lo) / (hi - lo) - 1.0


def torque_ranges(models, actuator: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The motors' ranges ``(low, high)`` [N m], (k, 5) each, of k models (their
    ``actuator_ctrlrange`` at the actuators ``actuator``, paper order)."""
    ranges = np.array([m.actuator_ctrlrange for m in models])
    return np.take(ranges[:, :, 0], actuator, axis=1), np.take(ranges[:, :, 1], actuator, axis=1)


#: The largest frame side the env renders [pixels] (as ``space-capture render``'s).
MAX_PIXELS = 8192
#: The camera the env renders through unless ``camera_name`` or ``camera_id`` says otherwise.
DEFAULT_CAMERA = "overview"


#: the keys of ``reset(options=...)``
RESET_OPTIONS = ("scenario",)

#: the largest ``torque_limit`` [N m]: its square, summed over the motors and the steps,
#: enters the reward and J, which must stay finite
MAX_TORQUE_LIMIT = 1e9

#: the most physics steps per control step (``control_dt / physics_dt``); the lockstep
#: records every one of them
MAX_FRAME_SKIP = 100_000

#: ``physics_dt``'s default [s]: the MJCF's ``<option timestep>`` (a test holds them equal)
DEFAULT_PHYSICS_DT = 0.01

#: How many times ``reset`` draws its noise (``reset_noise_scale``) for a start with the arm
#: clear of the target before it takes the scenario's own (noiseless, checked) start.
NOISE_DRAWS = 100


def check_options(options) -> None:
    """``reset``'s ``options``: None or a dict of :data:`RESET_OPTIONS` (every env's reset
    checks it first)."""
    if options is None:
        return
    if not isinstance(options, dict):
        raise EnvError(f"options={short_repr(options)} must be a dict (e.g. {{'scenario': 'testing'}}) or None")
    unknown = [k for k in options if k not in RESET_OPTIONS]
    if unknown:
        raise EnvError(f"options: unknown key(s) {short_repr(unknown)}; reset takes {list(RESET_OPTIONS)}")


def check_seed(seed, name: str = "seed") -> int | None:
    """A reset seed: None or a whole number >= 0 (numpy integers too, not a bool), as an int."""
    if seed is None:
        return None
    if not is_count(seed):
        raise EnvError(f"{name}={short_repr(seed)} must be None or a whole number >= 0")
    return int(seed)


#: the most geoms a render scene may hold (``max_geom``; MuJoCo allocates them at once, and
#: 10**8 failed to allocate at the first render); the shipped scene draws 15
MAX_GEOM = 100_000


def _check_kinds(args: dict) -> None:
    """The constructor's flags, sizes, names and option dicts of their kind, or an
    :class:`EnvError` naming the keyword and the value (before MuJoCo or Gymnasium sees
    them and fails less clearly)."""
    flags = ("enforce_joint_limits", "terminate_on_violation", "terminate_on_capture", "normalize_actions")
    for key in flags:
        if not isinstance(args[key], (bool, np.bool_)):
            raise EnvError(f"{key}={args[key]!r} must be True or False")
    for key in ("width", "height", "max_geom"):
        if not (is_count(args[key]) and args[key] > 0):
            raise EnvError(f"{key}={args[key]!r} must be a whole number > 0")
    for key in ("width", "height"):
        if args[key] > MAX_PIXELS:
            raise EnvError(f"{key}={args[key]!r} must be at most {MAX_PIXELS} pixels (an offscreen framebuffer's size)")
    if args["max_geom"] > MAX_GEOM:
        raise EnvError(f"max_geom={args['max_geom']!r} must be at most {MAX_GEOM} (the scene's geoms, kept in memory)")
    modes = SpaceCaptureEnv.metadata["render_modes"]
    if args["render_mode"] is not None and args["render_mode"] not in modes:
        raise EnvError(f"render_mode={args['render_mode']!r} must be None or one of {modes}")
    if args["camera_name"] is not None and not isinstance(args["camera_name"], str):
        raise EnvError(f"camera_name={args['camera_name']!r} must be a camera's name (a string) or None")
    if args["camera_id"] is not None and not (is_count(args["camera_id"]) or args["camera_id"] == -1):
        raise EnvError(f"camera_id={args['camera_id']!r} must be a camera's index, -1 (the free camera) or None")
    for key in ("default_camera_config", "visual_options"):
        if args[key] is not None and not isinstance(args[key], dict):
            raise EnvError(f"{key}={args[key]!r} must be a dict or None")
    for key in ("model_path", "xml_file"):
        if args[key] is not None and not isinstance(args[key], (str, os.PathLike)):
            raise EnvError(f"{key}={args[key]!r} must be a path to an MJCF file or None")
    if args["frame_skip"] is not None and not (is_count(args["frame_skip"]) and args["frame_skip"] > 0):
        raise EnvError(f"frame_skip={args['frame_skip']!r} must be a whole number > 0 (or None)")


def _check_render_options(model: mujoco.MjModel, camera_id, camera_config, visual_options) -> None:
    """A ``camera_id`` the model has, a ``default_camera_config`` of ``MjvCamera`` attributes
    and ``visual_options`` of ``mjtVisFlag`` flags, or an :class:`EnvError` naming the
    keyword and the value: Gymnasium applies them only at the first ``render()``, where a
    camera index past the model's ends the process inside MuJoCo."""
    if camera_id is not None and camera_id >= model.ncam:
        raise EnvError(f"camera_id={camera_id!r}: the model has {model.ncam} cameras (0 to {model.ncam - 1}, or -1)")
    cam = mujoco.MjvCamera()
    for key, value in (camera_config or {}).items():
        if not isinstance(key, str) or key.startswith("_") or not hasattr(cam, key):
            raise EnvError(f"default_camera_config: {key!r} is no MjvCamera attribute (e.g. 'distance', 'lookat')")
        try:  # as Gymnasium applies it: an array value into the attribute's array, else set
            if isinstance(value, np.ndarray):
                getattr(cam, key)[:] = value
            else:
                setattr(cam, key, value)
        except (TypeError, ValueError):
            raise EnvError(f"default_camera_config: {key!r} = {short_repr(value)} is of the wrong kind") from None
        set_to = getattr(cam, key)
        if np.asarray(set_to).dtype.kind == "f" and not np.all(np.isfinite(set_to)):  # a frame of one colour
            raise EnvError(f"default_camera_config: {key!r} = {short_repr(value)} must be finite")
    flags = int(mujoco.mjtVisFlag.mjNVISFLAG)
    for key, value in (visual_options or {}).items():
        if not ((isinstance(key, mujoco.mjtVisFlag) or is_count(key)) and 0 <= int(key) < flags):
            raise EnvError(f"visual_options: {key!r} is no mjtVisFlag (0 to {flags - 1})")
        if not isinstance(value, (bool, np.bool_, int, np.integer)) or value not in (0, 1):
            raise EnvError(f"visual_options: flag {key!r} = {short_repr(value)} must be True or False")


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

    With ``base="free-floating"`` the observation is ``(41,)``: the same 35 entries, then

    | Index | Name | Unit | Description |
    |---|---|---|---|
    | 35-37 | `base_pos` | m | servicer centre r_S in N (free-floating base only) |
    | 38-40 | `base_vel` | m/s | its velocity in N (free-floating base only) |

    ## Base
    ``base="fixed"`` (the default, the paper) holds the servicer's centre at the origin.
    ``base="free-floating"`` (:mod:`space_capture.envs.floating`) adds three unactuated slides:
    the centre translates, the servicer-arm system's linear momentum is conserved and its
    centre of mass stays fixed. Each episode starts with zero linear momentum: the base's
    initial velocity is set to cancel the arm's (zero for scenarios starting at rest).
    ``base=None`` takes the scenario's ``[servicer] base``.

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
    target's collision geometry, and between link 2's or the tool's and the servicer's own box, over the
    step's physics states [m], negative when penetrating), ``collided`` (that clearance
    below ``collision_margin``), ``joint_limit_violated`` (an arm joint outside eq. 35 during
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
    sets it), ``default_camera_config``, ``camera_id`` (given, it replaces the default
    ``camera_name``), ``max_geom`` and ``visual_options``;
    ``base`` (``"fixed"``, ``"free-floating"``, or ``None`` for the scenario's; see Base).

    ``reset(options={"scenario": ...})`` switches the scenario for that episode and after.

    ## Version history
    * v0: initial release. Later additions that keep every earlier result: the ``captured``
      and ``capture_time_s`` info keys and ``terminate_on_capture``; ``torque_limit``,
      ``normalize_actions``, ``reset_noise_scale``, ``rgbd_tuple``, the v5 keywords and
      ``render_quality`` (0.2; ``rgb_array`` frames are now ``"fast"`` unless asked). Since
      0.2 the env no longer truncates itself: ``gym.make``'s ``TimeLimit`` does, at the same
      step for the scenario's default.
      ``base="free-floating"`` and its six observation entries (0.3); the physics through
      ``mujoco.rollout`` and the clearance from the MJCF's ``<distance>`` sensors, every
      result bit-identical, and the native vector env of :mod:`~space_capture.envs.vector_env`
      (0.3). Link 2's and the end-effector tool's clearance from the servicer's own box
      count as a collision, and a ``q0`` that starts either inside it is refused (0.3):
      before, the arm could fold
      through its own spacecraft unflagged (an RL agent's full-torque exploration did);
      the paper's scenarios never bring link 2 within 0.75 m of it.
      ``reset`` refuses a ``q0`` outside the joint ranges (the arm's eq. 35 ranges and the
      pitch's ±π/2; before, it failed at its first step) and a target within
      ``collision_margin`` of the servicer's box (before, accepted), and ``gym.make`` adds
      no ``PassiveEnvChecker`` unless asked (0.3). Every accepted scenario's results are unchanged.
    """

    # a per-instance copy replaces it in __init__ (Gymnasium reads metadata per env)
    metadata = {"render_modes": ["human", "rgb_array", "depth_array", "rgbd_tuple"], "render_fps": 10}  # noqa: RUF012

    def __init__(
        self,
        scenario: str | Path | Scenario = "training",
        physics_dt: float = DEFAULT_PHYSICS_DT,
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
        camera_name: str | None = DEFAULT_CAMERA,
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
        base: str | None = None,
        render_quality: str = "fast",
    ):
        utils.EzPickle.__init__(
            self,
            scenario=scenario,
            physics_dt=physics_dt,
            integrator=integrator,
            enforce_joint_limits=enforce_joint_limits,
            terminate_on_violation=terminate_on_violation,
            terminate_on_capture=terminate_on_capture,
            tracking_weight=tracking_weight,
            effort_weight=effort_weight,
            violation_penalty=violation_penalty,
            collision_margin=collision_margin,
            divergence_speed=divergence_speed,
            render_mode=render_mode,
            width=width,
            height=height,
            camera_name=camera_name,
            model_path=model_path,
            torque_limit=torque_limit,
            normalize_actions=normalize_actions,
            reset_noise_scale=reset_noise_scale,
            xml_file=xml_file,
            frame_skip=frame_skip,
            default_camera_config=default_camera_config,
            camera_id=camera_id,
            max_geom=max_geom,
            visual_options=visual_options,
            base=base,
            render_quality=render_quality,
        )
        _check_kinds(locals())
        if render_quality not in RENDER_QUALITIES:
            raise EnvError(f"render_quality={render_quality!r} must be one of {list(RENDER_QUALITIES)}")
        if xml_file is not None and model_path is not None and Path(xml_file) != Path(model_path):
            raise EnvError(f"xml_file={str(xml_file)!r} and model_path={str(model_path)!r} name two models; give one")
        model_path = xml_file if xml_file is not None else model_path
        if render_mode == "human" and not _has_display():
            raise EnvError(
                "render_mode='human' needs a display ($DISPLAY or $WAYLAND_DISPLAY); "
                "use 'rgb_array' (or `space-capture render`) to record videos headless"
            )
        if not (is_real(collision_margin) and collision_margin >= 0):  # < 0 would allow penetration
            raise EnvError(f"collision_margin={collision_margin!r} must be a finite number >= 0 [m]")
        if not (is_real(divergence_speed) and divergence_speed > 0):  # inf would never diverge
            raise EnvError(f"divergence_speed={divergence_speed!r} must be a finite number > 0 [rad/s]")
        if not (is_real(reset_noise_scale) and 0 <= reset_noise_scale < 1):  # numpy's floats too
            raise EnvError(f"reset_noise_scale={reset_noise_scale!r} must be a number in [0, 1) [rad, rad/s]")
        self.scenario = load_scenario(scenario)
        self._base_explicit = base is not None
        self.base = floating.check_base(base) if base is not None else self.scenario.base
        if not (is_real(physics_dt) and physics_dt > 0):
            raise EnvError(f"physics_dt={physics_dt!r} must be a finite positive number")
        if not isinstance(integrator, str) or integrator not in _INTEGRATORS:
            raise EnvError(f"integrator={integrator!r} must be one of {sorted(_INTEGRATORS)}")
        weights = (("tracking_weight", tracking_weight), ("effort_weight", effort_weight))
        require_non_negative((*weights, ("violation_penalty", violation_penalty)), EnvError)
        self._physics_dt = float(physics_dt)
        self._integrator = integrator
        steps = self._frame_skip_for(self.scenario)
        if frame_skip is not None and frame_skip != steps:
            raise EnvError(
                f"frame_skip={frame_skip!r} contradicts control_dt / physics_dt = "
                f"{self.scenario.control_dt} / {self._physics_dt} = {steps}; set physics_dt "
                "instead (frame_skip follows from it)"
            )
        # Per instance: the frame rate follows the scenario's dt, and "human" (a GLFW window)
        # is offered only where a display exists.
        modes = [m for m in self.metadata["render_modes"] if m != "human" or _has_display()]
        self.metadata = dict(self.metadata, render_modes=modes, render_fps=round(1.0 / self.scenario.control_dt))
        self.tracking_weight = float(tracking_weight)
        self.effort_weight = float(effort_weight)
        self.violation_penalty = float(violation_penalty)
        self.collision_margin = float(collision_margin)
        self.divergence_speed = float(divergence_speed)
        self.terminate_on_violation = bool(terminate_on_violation)
        self.terminate_on_capture = bool(terminate_on_capture)
        self.reset_noise_scale = float(reset_noise_scale)
        path = str(usable_path(model_path, "model_path", EnvError).resolve()) if model_path else str(SCENE_XML)
        if not Path(path).is_file():
            raise EnvError(f"model_path={str(model_path)!r}: no such MJCF file ({path})")
        if camera_name not in (None, DEFAULT_CAMERA) and camera_id is not None:
            raise EnvError(f"camera_name={camera_name!r} and camera_id={camera_id!r}: give one")
        if camera_id is not None:
            camera_name = None
        MujocoEnv.__init__(
            self,
            path,
            steps,
            observation_space=spaces.Box(-OBS_BOUND, OBS_BOUND, shape=(obs_dim(self.base),), dtype=np.float64),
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
        _check_render_options(self.model, camera_id, default_camera_config, visual_options)
        self.idx = Indices.from_model(self.model)
        self.base_idx = floating.BaseIndices.from_model(self.model) if self.base != "fixed" else None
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
        if enforce_joint_limits:
            for j in CONSTRAINED_JOINTS:
                self.model.jnt_limited[self.model.joint(j).id] = 1
        self._default_target_inertia = self.model.body_inertia[self.idx.target_body].copy()
        self._jac = np.zeros((3, self.model.nv))
        self.semantics = core.Semantics(
            frame_skip=self.frame_skip,
            collision_margin=self.collision_margin,
            divergence_speed=self.divergence_speed,
            tracking_weight=self.tracking_weight,
            effort_weight=self.effort_weight,
            violation_penalty=self.violation_penalty,
            terminate_on_violation=self.terminate_on_violation,
            terminate_on_capture=self.terminate_on_capture,
        )
        self._check_weights()
        self._lockstep = core.Lockstep([self.model], [self.data], self.idx, self.semantics)
        self._start_checks = core.start_checks(self.model, self.idx)
        self._episode = core.Episode(self.scenario)
        self._reset_needed = True  # until the first reset
        self.time_limit_steps: int | None = None  # set by gym.make's explicit max_episode_steps

    # -- simulation set-up -------------------------------------------------------------
    def _frame_skip_for(self, scenario: Scenario) -> int:
        ratio = scenario.control_dt / self._physics_dt
        if ratio > MAX_FRAME_SKIP:
            raise EnvError(
                f"physics_dt={self._physics_dt!r}: control_dt / physics_dt = {scenario.control_dt!r} / "
                f"{self._physics_dt!r} = {ratio:.3g} physics steps per control step, at most {MAX_FRAME_SKIP}"
            )
        if abs(ratio - round(ratio)) > 1e-9 * ratio or round(ratio) < 1:
            if self._physics_dt != DEFAULT_PHYSICS_DT:  # the env's own step is the value to change
                raise EnvError(
                    f"physics_dt={self._physics_dt!r}: control_dt / physics_dt = {scenario.control_dt!r} / "
                    f"{self._physics_dt!r} = {ratio:.6g} is no whole number of physics steps per control step"
                )
            raise ScenarioError(
                f"{scenario.source}: key 'control_dt' = {scenario.control_dt!r}: must be a whole "
                f"multiple of physics_dt={self._physics_dt!r}"
            )
        return round(ratio)

    def _initialize_simulation(self):
        # MujocoEnv's own, but through the per-process cache of compiled models; with
        # base="free-floating" the same MJCF with the base's slides (envs.floating)
        model = floating.compile_model(self.fullpath, self.base)
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, self.width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, self.height)
        data = mujoco.MjData(model)
        model.opt.timestep = self._physics_dt
        model.opt.integrator = _INTEGRATORS[self._integrator]
        return model, data

    # -- Gymnasium API ------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        self._check_open()
        check_options(options)
        seed = check_seed(seed)
        if options and "scenario" in options:
            scenario = load_scenario(options["scenario"])
            if not self._base_explicit and scenario.base != self.base:
                raise ScenarioError(
                    f"{scenario.source}: key 'servicer.base' = {scenario.base!r}: must equal the "
                    f"env's base {self.base!r}; make a new env instead"
                )
            if scenario.control_dt != self.scenario.control_dt:
                raise ScenarioError(
                    f"{scenario.source}: key 'control_dt' = {scenario.control_dt!r}: must equal "
                    f"the env's dt {self.scenario.control_dt!r}; make a new env instead"
                )
            previous, self.scenario = self.scenario, scenario
            try:
                return super().reset(seed=seed, options=options)
            except ScenarioError:  # refused: the env keeps the scenario it had (and needs a reset)
                self.scenario = previous
                raise
        return super().reset(seed=seed, options=options)

    def reset_model(self) -> np.ndarray:
        self._reset_needed = True  # until this reset succeeds: a refused one leaves nothing to step
        # the scenario's own start is checked first, so whether it is accepted never depends
        # on the noise (core.check_start); v5's reset noise on the servicer and the arm is then
        # drawn again (up to NOISE_DRAWS times) where it would start the arm within
        # collision_margin of the target or of the servicer, or a joint outside its range
        # (core.START_RANGE_JOINTS), and the noiseless start taken if no draw is clear
        core.check_q0(self.scenario, self._start_checks)
        self._start(None)
        core.check_start(self.scenario, *self._start_geometry())
        if self.reset_noise_scale > 0:
            k, idx = self.reset_noise_scale, self.idx
            for _ in range(NOISE_DRAWS):
                noise = (
                    self.np_random.uniform(-k, k, size=len(idx.qpos)),
                    self.np_random.uniform(-k, k, size=len(idx.dof)),
                )
                self._start(noise)
                # the start's own tests: the joints in range, the target and the arm clear
                # (the servicer's box turned by the noise, too)
                if core.outside_range(self._start_checks, self.q()) is None and (
                    core.start_refusal(self.scenario, *self._start_geometry()) is None
                ):
                    break
            else:
                self._start(None)
        self._reset_needed = False
        obs = self._get_obs()
        self._episode.capture.update(0.0, *core.capture_errors(obs))
        return obs

    def _start_geometry(self) -> tuple:
        """``(clearances, collision_margin, target_gap)`` of the start just written, as
        :func:`~space_capture.envs.core.start_refusal` takes them."""
        gap = core.target_gap(self.model, self.data, self._start_checks)
        return self._lockstep.clearances(0), self.collision_margin, gap

    def _start(self, noise) -> None:
        """Put the scenario's initial state, plus ``noise = (dq, dqdot)`` or None, into the data."""
        self._episode = core.reset_row(
            self.model, self.data, self.idx, self.scenario, self._default_target_inertia, noise, self.base_idx
        )
        self._lockstep.mark_good(0)

    def _get_reset_info(self) -> dict[str, Any]:
        clearance = self._clearance()
        return {
            "tracking_error": self.tracking_error(),
            "min_clearance": clearance,
            "J": 0.0,
            "time": 0.0,
            "scenario": self.scenario.name,
            "captured": self.capture.captured,
            "capture_time_s": self.capture.capture_time,
        }

    @property
    def capture(self):
        """This episode's :class:`~space_capture.envs.capture.CaptureMonitor`."""
        return self._episode.capture

    def step(self, action):
        self._check_open()
        if self._reset_needed:
            raise ResetNeededError("step() before reset(): call reset() first")
        tau = self._torques(action)
        (clearance,), (violated,), (diverged,) = self._lockstep.advance([0], tau[None], [self._disturbance()])
        out = self._outcome(tau, clearance, violated, diverged, truncate=False)  # TimeLimit truncates
        if self.render_mode == "human":
            self.render()
        return out

    def render(self):
        """A frame as the render mode says (Gymnasium's convention: without a render mode,
        a warning and None)."""
        if self.render_mode is None:
            gym_logger.warn(
                "SpaceCapture: render() without a render_mode; make the env with render_mode='rgb_array' "
                "(or 'depth_array', 'human')"
            )
            return None
        return super().render()

    def close(self):
        super().close()
        self._closed = True

    def _check_open(self) -> None:
        if getattr(self, "_closed", False):
            raise EnvError("the env is closed: make a new one")

    # -- the pieces of a step, shared with the vector env (envs/vector_env.py) --------------
    def _torques(self, action) -> np.ndarray:
        """The checked action's torques [N m]; refuses a step after the episode terminated."""
        if self._episode.terminated:
            raise EnvError(
                "step() after the episode terminated (divergence, a violation with "
                "terminate_on_violation, or a capture with terminate_on_capture): call reset()"
            )
        return self.torque_from_action(self._check_action(action))

    def _disturbance(self):
        """The scenario's d(t) of eq. 10, or None when it is off."""
        return self.scenario.disturbance if self.scenario.disturbance.active else None

    def _outcome(self, tau, clearance, violated, diverged, truncate: bool) -> tuple:
        """``(obs, reward, terminated, truncated, info)`` once the physics of the step is done
        (:func:`~space_capture.envs.core.outcome`)."""
        obs = self._get_obs()
        lo, hi = self.torque_bounds
        reward, terminated, truncated, info = core.outcome(
            self.semantics, self._episode, self.data, obs, tau, lo, hi, self.dt,
            float(clearance), bool(violated), bool(diverged), horizon=self.horizon, truncate=truncate,
        )  # fmt: skip
        return obs, reward, terminated, truncated, info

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
        """An upper bound of one step's cost that does not end the episode
        (:func:`~space_capture.envs.core.worst_step_cost`)."""
        return core.worst_step_cost(self.semantics, *self.torque_bounds, self.dt)

    # -- actions ----------------------------------------------------------------------------
    def _check_weights(self) -> None:
        """Reward weights whose penalty of a failure (the worst step's cost times the steps
        an episode may have, :data:`~space_capture.envs.scenario.MAX_CONTROL_STEPS`) stays a
        finite number, or an :class:`EnvError` naming them (the reward would be ``-inf``)."""
        worst = self.worst_step_cost()
        if not np.isfinite(worst * (MAX_CONTROL_STEPS + 1)):
            raise EnvError(
                f"tracking_weight={self.tracking_weight!r}, effort_weight={self.effort_weight!r}, "
                f"violation_penalty={self.violation_penalty!r}: one step can cost {worst:.3g}, so a "
                "failure's penalty would overflow; choose smaller weights"
            )

    def _set_torque_limit(self, torque_limit) -> None:
        """``torque_limit`` [N m] (a scalar or 5 values, paper order) sets the motors' symmetric
        ``ctrlrange``; ``None`` keeps the MJCF's (the paper's +-1000 N m)."""
        if torque_limit is None:
            return
        given = np.asarray(torque_limit, dtype=object)  # any nesting, ragged too
        values = [torque_limit] * 5 if given.ndim == 0 else list(given) if given.ndim == 1 else []
        if len(values) != 5 or not all(is_real(v) and 0 < v <= MAX_TORQUE_LIMIT for v in values):
            raise EnvError(
                f"torque_limit={short_repr(torque_limit)} must be a number or 5 numbers "
                f"in (0, {MAX_TORQUE_LIMIT:g}] [N m]"
            )
        lim = np.array(values, dtype=float)
        self.model.actuator_ctrlrange[self.idx.actuator] = np.stack([-lim, lim], axis=1)

    @property
    def torque_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """The motors' range ``(low, high)`` [N m], paper order."""
        lo, hi = torque_ranges([self.model], self.idx.actuator)
        return lo[0], hi[0]

    def torque_from_action(self, action: np.ndarray) -> np.ndarray:
        """Torques [N m] of an action: the action itself, or with ``normalize_actions`` its
        linear map from [-1, 1] onto the motors' range."""
        if not self.normalize_actions:
            return action
        return torque_of_action(action, *self.torque_bounds)

    def action_from_torque(self, tau) -> np.ndarray:
        """The action that applies torques ``tau`` [N m] (a controller's output)."""
        tau = np.asarray(tau, dtype=np.float64)
        if not self.normalize_actions:
            return tau
        return action_of_torque(tau, *self.torque_bounds)

    # -- helpers --------------------------------------------------------------------------
    def _check_action(self, action) -> np.ndarray:
        raw = action if isinstance(action, np.ndarray) else None
        if raw is None:
            try:  # a list or scalar: numbers only, never strings, booleans or None
                raw = np.asarray(action)
            except (TypeError, ValueError, OverflowError):
                raw = np.asarray(None)
        if raw.dtype.kind not in "iuf":  # complex, bool, str, bytes, dates, objects
            raise ActionError(f"action must be 5 numbers [N m] (real, not {raw.dtype}), got {short_repr(action)}")
        try:
            tau = np.asarray(raw, dtype=np.float64)
        except (TypeError, ValueError, OverflowError):
            raise ActionError(f"action must be 5 numbers [N m], got {short_repr(action)}") from None
        if tau.shape != (5,):
            raise ActionError(f"action must have shape (5,) [N m, paper order], got shape {tau.shape}")
        if not np.all(np.isfinite(tau)):
            bad = {PAPER_JOINTS[i]: float(tau[i]) for i in np.flatnonzero(~np.isfinite(tau))}
            raise ActionError(f"action holds non-finite torques {bad}")
        return tau

    def _clearance(self) -> float:
        """The arm's clearance from the target and from the servicer's own body [m] at the
        current (forwarded) state."""
        return self._lockstep.clearance(0)

    def q(self) -> np.ndarray:
        """Generalised coordinates in paper order [rad]."""
        return self.data.qpos[self.idx.qpos].copy()

    def qdot(self) -> np.ndarray:
        return self.data.qvel[self.idx.dof].copy()

    def tracking_error(self) -> float:
        """``|x_C - x_e|`` [m] at the current state."""
        return core.tracking_error(self.data, self.idx)

    def capture_kinematics(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Capture point position, velocity and acceleration in N
        (:func:`~space_capture.envs.core.capture_kinematics`)."""
        return core.capture_kinematics(self.model, self.data, self.idx)

    def _get_obs(self) -> np.ndarray:
        return core.observe(self.model, self.data, self.idx, self._jac, self.base_idx)

    # -- pickling: constructor arguments (EzPickle) plus the simulation state ------------
    def __getstate__(self):
        state = utils.EzPickle.__getstate__(self)
        ep = self._episode
        state["_sim"] = {
            "scenario": self.scenario,
            "qpos": self.data.qpos.copy(),
            "qvel": self.data.qvel.copy(),
            "time": self.data.time,
            "ctrl": self.data.ctrl.copy(),
            "step": ep.step,
            "J": ep.J,
            "capture": ep.capture,
            "time_limit_steps": self.time_limit_steps,
            "reset_needed": self._reset_needed,
            # the reset noise's generator, so that a copy's next reset draws what the original's does
            "np_random": None if self._np_random is None else self._np_random.bit_generator.state,
            "np_random_seed": self._np_random_seed,
            "spec": self.spec,  # gym.make's, which a copy made from the arguments would lack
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
            self._lockstep.mark_good(0)
            ep = self._episode
            ep.step, ep.J = sim["step"], sim["J"]
            ep.capture = sim.get("capture", ep.capture)
            self.time_limit_steps = sim.get("time_limit_steps")
            self._reset_needed = sim.get("reset_needed", False)  # a never-reset env stays so
            self.spec = sim.get("spec", self.spec)
            if sim.get("np_random") is not None:
                self._np_random, _ = seeding.np_random()
                self._np_random.bit_generator.state = sim["np_random"]
                self._np_random_seed = sim.get("np_random_seed")
