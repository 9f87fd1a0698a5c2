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
these functions. Where numba is on, three of them run as compiled twins
(:mod:`~space_capture.envs.core_jit`): :func:`interval_checks`, the observation
(:func:`_observation_numpy`) and :func:`step_terms`; the numpy functions here are the
definition and the reference the tests hold the twins to.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import mujoco
import mujoco.rollout
import numpy as np

from space_capture.envs import core_jit, floating
from space_capture.envs.capture import CaptureMonitor
from space_capture.envs.model import COLLISION_GROUP, CONSTRAINED_JOINTS, PAPER_JOINTS, Indices
from space_capture.envs.observation import OBS_BOUND, OBS_DIM, OBS_DIM_FLOATING, SLICES
from space_capture.envs.scenario import Scenario
from space_capture.errors import EnvError, ScenarioError
from space_capture.rotations import cross3, euler321_to_quat

#: the MJCF's clearance sensors: the arm's collision geoms from the target's, then (beyond
#: the paper) link 2's and the end-effector tool's from the servicer's own box, which link 1
#: is mounted on; a collision is either
CLEARANCE_SENSORS = (
    "clearance_link1_target",
    "clearance_link2_target",
    "clearance_link2_servicer",
    "clearance_tool_servicer",
)
#: how many of :data:`CLEARANCE_SENSORS`, from the first, measure the clearance from the target
N_TARGET_SENSORS = 2
_STATE = mujoco.mjtState.mjSTATE_FULLPHYSICS
_CONTROL = mujoco.mjtState.mjSTATE_CTRL | mujoco.mjtState.mjSTATE_QFRC_APPLIED
#: an interval's end as written back into a row's data: its state, then the controls held over it
_END = _STATE | _CONTROL
#: the clock's column in a FULLPHYSICS state vector
_TIME = 0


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
                f"the MJCF has no <distance> sensor named {name!r}: it measures the arm's clearance "
                "from the target or from the servicer's own body"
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


#: Joints whose start must lie inside their MJCF ``range``: the arm's (eq. 35; on
#: a bound the first step is a violation) and the servicer's pitch (its Euler angles lock
#: at +-pi/2, where the simulation diverges). The yaw and the roll wrap and are not checked.
START_RANGE_JOINTS: tuple[str, ...] = (*CONSTRAINED_JOINTS, "servicer_pitch")
#: How far inside those ranges a start must lie [rad]: the pitch 1e-12 rad short of its lock
#: was inside, but its first forward pass was singular and the episode diverged at once.
START_MARGIN = 1e-3


@dataclass(frozen=True)
class StartChecks:
    """What :func:`check_start` reads from a model, looked up once per env by :func:`start_checks`."""

    paper: np.ndarray  # paper index of each of START_RANGE_JOINTS
    lo: np.ndarray  # their MJCF ranges [rad]
    hi: np.ndarray
    names: tuple[str, ...]
    servicer_geoms: np.ndarray  # collision geoms of the servicer's own body
    target_geoms: np.ndarray  # collision geoms of the target


def start_checks(model: mujoco.MjModel, idx: Indices) -> StartChecks:
    """:class:`StartChecks` of ``model`` (joint ranges and collision geoms, by MJCF name); a
    joint without a ``range`` in the MJCF (MuJoCo stores ``0 0``) is not checked."""
    names = tuple(j for j in START_RANGE_JOINTS if np.diff(model.jnt_range[model.joint(j).id])[0] > 0)
    rng = model.jnt_range[[model.joint(j).id for j in names]].reshape(-1, 2)
    servicer = model.body("servicer").id
    own = np.flatnonzero((model.geom_bodyid == servicer) & (model.geom_group == COLLISION_GROUP))
    paper = np.array([PAPER_JOINTS.index(j) for j in names], dtype=int)
    return StartChecks(paper, rng[:, 0].copy(), rng[:, 1].copy(), names, own, idx.target_geoms.copy())


def outside_range(checks: StartChecks, q: np.ndarray) -> int | None:
    """The first of ``checks``' joints whose coordinate in ``q`` (paper order [rad]) does not
    lie :data:`START_MARGIN` inside its range (or is not finite), as an index into
    ``checks.names``; else None."""
    x = np.asarray(q, dtype=float)[checks.paper]
    bad = np.flatnonzero(~((x >= checks.lo + START_MARGIN) & (x <= checks.hi - START_MARGIN)))
    return int(bad[0]) if len(bad) else None


def target_gap(model: mujoco.MjModel, data: mujoco.MjData, checks: StartChecks) -> float:
    """The least distance [m] between the target's and the servicer's collision geoms at
    ``data``'s (forwarded) positions, negative where they overlap (``mj_geomDistance``, up
    to 10 m). No sensor measures it: the target only turns in place, so it is checked at a
    start, not at every step."""
    fromto = np.empty(6)
    return min(
        float(mujoco.mj_geomDistance(model, data, int(a), int(b), 10.0, fromto))
        for a in checks.servicer_geoms
        for b in checks.target_geoms
    )


def check_q0(scenario: Scenario, checks: StartChecks) -> None:
    """Refuse, with a one-line :class:`~space_capture.errors.ScenarioError` naming ``q0``, a
    scenario whose ``q0`` leaves the range of one of :data:`START_RANGE_JOINTS` (before the
    state is written: at the pitch's lock even the first forward pass is singular)."""
    k = outside_range(checks, np.asarray(scenario.q0))
    if k is not None:
        q0 = [round(float(x), 3) for x in scenario.q0]
        i, lo, hi = int(checks.paper[k]), float(checks.lo[k]), float(checks.hi[k])
        raise ScenarioError(
            f"{scenario.source}: key 'q0' = {q0}: entry {i} ({checks.names[k]}) = {float(scenario.q0[i])!r} rad "
            f"must lie at least {START_MARGIN} rad inside its range ({lo!r}, {hi!r}) rad"
        )


def start_refusal(scenario: Scenario, clearances: np.ndarray, margin: float, gap: float = np.inf) -> str | None:
    """The one-line message refusing a start whose target lies within ``margin`` [m] of the
    servicer's own body (``gap``, :func:`target_gap`), or whose arm lies within ``margin``
    of the target or of the servicer's body (or inside one): its episode would end in a
    collision before any control. ``None`` for a clear start. ``clearances`` [m] are the
    sensors' values at the start, in :data:`CLEARANCE_SENSORS`' order."""
    position = [round(float(x), 3) for x in scenario.target_position]
    if not gap >= margin:
        return (
            f"{scenario.source}: key 'target.position' = {position}: the target starts {gap:.3f} m from the "
            f"servicer's own body (negative: overlapping), within collision_margin={margin!r}; move it farther"
        )
    target, own = float(np.min(clearances[:N_TARGET_SENSORS])), float(np.min(clearances[N_TARGET_SENSORS:]))
    if not target >= margin:
        return (
            f"{scenario.source}: key 'target.position' = {position}: the arm starts {target:.3f} m "
            f"from the target, within collision_margin={margin!r}; move the target or the servicer's q0"
        )
    if not own >= margin:
        q0 = [round(float(x), 3) for x in scenario.q0]
        return (
            f"{scenario.source}: key 'q0' = {q0}: link 2 or its tool starts {own:.3f} m from the servicer's own "
            f"body, within collision_margin={margin!r}; choose a q0 with the arm clear of it"
        )
    return None


def check_start(scenario: Scenario, clearances: np.ndarray, margin: float, gap: float = np.inf) -> None:
    """Refuse, with a one-line :class:`~space_capture.errors.ScenarioError` naming the key,
    a start that :func:`start_refusal` refuses."""
    message = start_refusal(scenario, clearances, margin, gap)
    if message is not None:
        raise ScenarioError(message)


_NEXT, _LAST = np.array([1, 2, 0]), np.array([2, 0, 1])


def cross_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross products of (k, 3) arrays, with the arithmetic of
    :func:`~space_capture.rotations.cross3` (component i is ``a_{i+1} b_{i+2} - a_{i+2}
    b_{i+1}``), so a row's result is that of ``cross3``."""
    return a[:, _NEXT] * b[:, _LAST] - a[:, _LAST] * b[:, _NEXT]


def _mv(A: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Row-wise ``A_i @ x_i``; numpy's stacked matmul gives each row the bits of its own
    ``A_i @ x_i``, which a single env computes."""
    return np.matmul(A, x[..., None])[..., 0]


def _dots(x: np.ndarray) -> np.ndarray:
    """Row-wise ``x_i @ x_i``, bit for bit each row's own dot product."""
    if len(x) == 1:  # one row: the same arithmetic without the batch's overhead
        return np.array([x[0] @ x[0]])
    return np.matmul(x[:, None, :], x[:, :, None])[:, 0, 0]


def _norms(x: np.ndarray) -> np.ndarray:
    """Row-wise ``sqrt(x_i @ x_i)``, bit for bit ``np.linalg.norm`` of each row."""
    return np.sqrt(_dots(x))


def _capture_rows(R, w, wdot, p) -> tuple[np.ndarray, np.ndarray]:
    """Velocity and acceleration of the capture point (:func:`capture_kinematics`), per row."""
    if len(R) == 1:  # one row (the single env): the same arithmetic without the batch's overhead
        r, w0, wdot0, p0 = R[0], w[0], wdot[0], p[0]
        wxp0 = cross3(w0, p0)
        return (r @ wxp0)[None], (r @ (cross3(wdot0, p0) + cross3(w0, wxp0)))[None]
    wxp = cross_rows(w, p)
    return _mv(R, wxp), _mv(R, cross_rows(wdot, p) + cross_rows(w, wxp))


def capture_kinematics(model, data, idx: Indices) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Capture point position, velocity and acceleration in N.

    Velocity is ``C_NT (omega_T x p)`` with ``p = [0, 0, rho_3]``: eq. 22 prints the cross
    product as ``p x omega_T``, which has the wrong sign (``v = omega x r``). The
    acceleration is ``C_NT (omega_dot x p + omega x (omega x p))`` with ``omega_dot`` from
    the target's Euler equations as integrated by MuJoCo (``qacc``).
    """
    d = data
    R = d.xmat[idx.target_body].reshape(1, 3, 3)
    w = d.qvel[idx.target_dof : idx.target_dof + 3][None]
    wdot = d.qacc[idx.target_dof : idx.target_dof + 3][None]
    vel, acc = _capture_rows(R, w, wdot, model.site_pos[idx.capture_site][None])
    return d.site_xpos[idx.capture_site].copy(), vel[0], acc[0]


def observe_rows(models, datas, idx: Indices, jacs: np.ndarray, base_idx=None) -> np.ndarray:
    """The observations (k, dim) (:mod:`~space_capture.envs.observation`) of k forwarded
    ``datas``, computed together; ``jacs`` (k, 3, nv) is scratch for the end-effector
    Jacobians. On the free-floating base (``base_idx``) the base's position and velocity are
    appended. :func:`observe` is its k = 1 case."""
    _ee_jacobians(models, datas, idx, jacs)
    tb, td = idx.target_body, idx.target_dof
    if len(datas) == 1:  # one row (the single env): views, no copies
        d = datas[0]
        return _observation(
            idx, d.qpos[None], d.qvel[None], d.qacc[None, td : td + 3], d.xmat[tb].reshape(1, 3, 3),
            d.xpos[None, tb], d.site_xpos[None], models[0].site_pos[None, idx.capture_site], jacs, base_idx,
        )  # fmt: skip
    return _observed_views(
        idx,
        np.array([d.qpos for d in datas]),
        np.array([d.qvel for d in datas]),
        _transposed([_observed_fields(d, idx) for d in datas]),
        np.array([m.site_pos[idx.capture_site] for m in models]),
        jacs,
        base_idx,
    )


def _ee_jacobians(models, datas, idx: Indices, jacs: np.ndarray) -> None:
    """The end-effector Jacobians (k, 3, nv) of k forwarded datas, into ``jacs``."""
    for m, d, jac in zip(models, datas, jacs, strict=True):
        mujoco.mj_jacSite(m, d, jac, None, idx.ee_site)


def _observed_views(idx: Indices, qpos, qvel, fields: tuple, p, jacs, base_idx) -> np.ndarray:
    """:func:`_observation` of k rows whose target and site quantities are read through
    views of their datas' arrays: ``fields`` holds, per quantity of :func:`_observed_fields`,
    the k rows' views."""
    wdot, R, centre, sites = fields
    k = len(wdot)
    return _observation(
        idx, qpos, qvel, np.array(wdot), np.array(R).reshape(k, 3, 3), np.array(centre), np.array(sites), p, jacs,
        base_idx,
    )  # fmt: skip


def _observed_fields(d: mujoco.MjData, idx: Indices) -> tuple:
    """The views of ``d``'s arrays that an observation reads beyond ``qpos`` and ``qvel``:
    the target's angular acceleration (its ``qacc``), attitude (``xmat``) and centre, and the
    ``site_xpos`` (valid as long as ``d``)."""
    tb, td = idx.target_body, idx.target_dof
    return d.qacc[td : td + 3], d.xmat[tb], d.xpos[tb], d.site_xpos


def _transposed(per_row: list) -> tuple:
    """Per-row tuples as one list per entry."""
    return tuple(list(entry) for entry in zip(*per_row, strict=True))


def _observation(idx: Indices, qpos, qvel, wdot, R, centre, sites, p, jacs, base_idx) -> np.ndarray:
    """The observations (k, dim) from k rows' ``qpos``, ``qvel``, the target's angular
    acceleration ``wdot`` (its ``qacc``), attitude ``R`` and centre, the ``site_xpos``, the
    capture point ``p`` in the target frame and the end-effector Jacobians ``jacs``: by the
    compiled kernel (:func:`~space_capture.envs.core_jit.observation`) where numba is on,
    else by :func:`_observation_numpy`, the reference."""
    if not core_jit.ENABLED:
        return _observation_numpy(idx, qpos, qvel, wdot, R, centre, sites, p, jacs, base_idx)
    obs = core_jit.observation(idx, qpos, qvel, wdot, R, centre, sites, p, jacs, _dim(base_idx))
    if base_idx is not None:
        _base_fields(obs, qpos, qvel, base_idx)
    return obs


def _dim(base_idx) -> int:
    return OBS_DIM if base_idx is None else OBS_DIM_FLOATING


def _base_fields(obs: np.ndarray, qpos, qvel, base_idx) -> None:
    """The free-floating base's fields of the observations (:data:`~space_capture.envs.observation.FLOATING_FIELDS`)."""
    obs[:, SLICES["base_pos"]] = qpos[:, base_idx.qpos]
    obs[:, SLICES["base_vel"]] = qvel[:, base_idx.dof]


def _observation_numpy(idx: Indices, qpos, qvel, wdot, R, centre, sites, p, jacs, base_idx) -> np.ndarray:
    """:func:`_observation` in numpy: the reference (and the path without numba)."""
    k = len(qpos)
    tq, td = idx.target_qpos, idx.target_dof
    obs = np.empty((k, _dim(base_idx)))
    w = qvel[:, td : td + 3]
    obs[:, SLICES["q"]] = qpos[:, idx.qpos]
    obs[:, SLICES["qdot"]] = qvel[:, idx.dof]
    obs[:, SLICES["target_quat"]] = qpos[:, tq : tq + 4]
    obs[:, SLICES["target_omega"]] = w
    obs[:, SLICES["target_position"]] = centre
    obs[:, SLICES["capture_pos"]] = sites[:, idx.capture_site]
    obs[:, SLICES["capture_vel"]], obs[:, SLICES["capture_acc"]] = _capture_rows(R, w, wdot, p)
    obs[:, SLICES["ee_pos"]] = sites[:, idx.ee_site]
    obs[:, SLICES["ee_vel"]] = (jacs[0] @ qvel[0])[None] if k == 1 else _mv(jacs[:k], qvel)
    if base_idx is not None:
        _base_fields(obs, qpos, qvel, base_idx)
    return obs


def observe(model, data, idx: Indices, jac: np.ndarray, base_idx=None) -> np.ndarray:
    """The observation of one forwarded ``data`` (:func:`observe_rows` of one row)."""
    return observe_rows([model], [data], idx, jac.reshape(1, *jac.shape), base_idx)[0]


def capture_errors(obs: np.ndarray) -> tuple[float, float]:
    """``|x_C - x_e|`` [m] and ``|v_C - v_e|`` [m/s] of an observation (the capture test)."""
    dist, speed = capture_errors_rows(obs[None])
    return float(dist[0]), float(speed[0])


def capture_errors_rows(obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`capture_errors` of observations (k, dim): two arrays (k,)."""
    pos, ee, vel, ee_vel = (SLICES[k] for k in ("capture_pos", "ee_pos", "capture_vel", "ee_vel"))
    return _norms(obs[:, pos] - obs[:, ee]), _norms(obs[:, vel] - obs[:, ee_vel])


def tracking_error(data, idx: Indices) -> float:
    """``|x_C - x_e|`` [m] of a forwarded ``data``."""
    return float(np.linalg.norm(data.site_xpos[idx.capture_site] - data.site_xpos[idx.ee_site]))


# -- physics ----------------------------------------------------------------------------------
#: The most sets of rows whose look-ups a lockstep or a vector env keeps (:class:`_RowSet`):
#: an episode's rows step as one set until one ends, so a batch meets a few sets, not many.
MAX_ROW_SETS = 64


def per_row_set(cache: dict, rows: list, build: Callable[[], Any]) -> Any:
    """``cache``'s entry for the set of rows ``rows``, made by ``build()`` once per set (an
    episode's rows step as the same set until one ends); the cache is emptied once it holds
    :data:`MAX_ROW_SETS` sets, most of them of ended episodes."""
    key = tuple(rows)
    value = cache.get(key)
    if value is None:
        if len(cache) >= MAX_ROW_SETS:
            cache.clear()
        value = cache[key] = build()
    return value


class _RowSet(NamedTuple):
    """What :class:`Lockstep` reads per row of a set of rows, fetched once: the rows' models,
    datas, the views an observation reads (:func:`_observed_fields`, one list per field) and
    their ``sensordata``, and their indices."""

    models: list
    datas: list
    fields: tuple
    sensordata: list
    ids: np.ndarray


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
        # one persistent rollout object (with nthread = 0 it runs on the calling thread): the
        # module-level function would build one per call
        self._pool: mujoco.rollout.Rollout | None = mujoco.rollout.Rollout(nthread=self.nthread)
        # _END's vector is the state, then the controls, only where no plugin holds a state
        # (a plugin's state comes last in both)
        if mujoco.mj_stateSize(m0, mujoco.mjtState.mjSTATE_PLUGIN):
            raise EnvError("Lockstep: a model whose plugins hold a state is not supported")
        self._state0 = np.empty((self.n, self.nstate))
        self._good = np.empty((self.n, self.nstate))  # each row's last finite state
        self._end = np.zeros((self.n, self.nstate + self.nu + self.nv))  # _END vectors written back
        self._fields = [_observed_fields(d, idx) for d in self.datas]
        self._sensordata = [d.sensordata for d in self.datas]
        self._rowsets: dict[tuple, _RowSet] = {}  # per set of rows stepped together (_rowset)
        self._step_index = np.arange(1, self.frame_skip + 1)
        # per row, read at its reset (mark_good): the clock's expected advance over an
        # interval [s] and the tolerance of that test, and the capture point in the target frame [m]
        self._advance_s = np.empty((self.n, self.frame_skip))
        self._clock_tol = np.empty((self.n, 1))
        self._capture_local = np.empty((self.n, 3))
        for r in range(self.n):
            self.mark_good(r)
        self._control = np.zeros((self.n, self.frame_skip, self.nu + self.nv))
        self._states = np.empty((self.n, self.frame_skip, self.nstate))
        self._sensor = np.empty((self.n, self.frame_skip, m0.nsensordata))
        # positions of qpos and qvel inside a FULLPHYSICS state vector (the clock is at _TIME)
        self._qpos = slice(1, 1 + m0.nq)
        self._qvel = slice(1 + m0.nq, 1 + m0.nq + m0.nv)
        self._qpos_qvel = slice(self._qpos.start, self._qvel.stop)
        # a row runs away past these bounds of |qpos| [m, rad] and |qvel| [rad/s] at an interval's end
        self._runaway = np.concatenate([np.full(m0.nq, OBS_BOUND), np.full(m0.nv, self.divergence_speed)])
        # every buffer is allocated here with the shapes the rollout needs, so its argument
        # checks (tens of microseconds a call) are skipped
        self._rollout_args = {"control_spec": _CONTROL, "skip_checks": True, "nstep": self.frame_skip}

    @property
    def closed(self) -> bool:
        return self._pool is None

    def close(self) -> None:
        if self._pool is not None:
            self._pool.close()
            self._pool = None

    def mark_good(self, row: int) -> None:
        """Remember ``row``'s current state as the one a divergence goes back to (call it
        after a reset), and read the row's constants that a reset may change."""
        m = self.models[row]
        mujoco.mj_getState(m, self.datas[row], self._good[row], _STATE)
        h = float(m.opt.timestep)
        self._advance_s[row] = h * self._step_index
        self._clock_tol[row] = 1e-6 * h + 1e-12
        self._capture_local[row] = m.site_pos[self.idx.capture_site]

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

    def controls(self, rows, tau: np.ndarray, disturbances: list) -> np.ndarray:
        """The controls of the coming interval of ``rows`` (len(rows), frame_skip, nu + nv),
        as :meth:`advance` hands them to ``mujoco.rollout`` (``ctrl`` then
        ``qfrc_applied``): the torques held, the disturbance at each physics step's clock.
        A view of the lockstep's buffer, valid until the next call."""
        ctrl = self._control[: len(rows)]
        ctrl[:] = 0.0
        ctrl[:, :, self.idx.actuator] = np.asarray(tau, dtype=np.float64)[:, None, :]
        for j, r in enumerate(rows):
            if disturbances[j] is not None:
                ctrl[j][:, self.nu + self.idx.dof] = disturbances[j].at(self.times(r))
        return ctrl

    def advance(self, rows, tau: np.ndarray, disturbances: list) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Step ``rows`` (indices) one control interval with torques ``tau`` (len(rows), 5)
        [N m, paper order] and, per row, a :class:`~space_capture.envs.scenario.Disturbance` or None.

        Returns, per row, ``(clearance [m], violated, diverged)``: the least clearance and
        whether an eq. 35 range was left, over the interval's physics states; a diverged row
        is put back to its last finite state (:meth:`mark_good`).
        """
        rows = list(rows)
        k = len(rows)
        ctrl = self.controls(rows, tau, disturbances)
        rs = self._rowset(rows)
        state0 = self._state0[:k]
        for m, d, s0 in zip(rs.models, rs.datas, state0, strict=True):
            mujoco.mj_getState(m, d, s0, _STATE)
        states, sensors = self._states[:k], self._sensor[:k]
        if self._pool is None:  # closed
            raise EnvError("the lockstep is closed")
        self._pool.rollout(
            rs.models, self._scratch, state0, ctrl, state=states, sensordata=sensors, **self._rollout_args
        )
        checks = core_jit.interval if core_jit.ENABLED else interval_checks
        clearance, violated, diverged = checks(
            states, sensors, rs.ids, state0[:, _TIME], self._advance_s, self._clock_tol,
            self._qpos_qvel, self._runaway, self.limit_adr, self.limit_lo, self.limit_hi, self.sensors,
        )  # fmt: skip
        self._write_back(rs, ctrl[:, -1], diverged)
        # sensors read the state at the start of each step: the end state is read here
        if k == 1:  # one row (the single env): the same values without the batch's overhead
            end1 = self.clearance(rows[0])
            clearance[0] = end1 if diverged[0] else min(clearance[0], end1)
            return clearance, violated, diverged
        end = np.array(rs.sensordata)[:, self.sensors].min(axis=1)
        return np.where(diverged, end, np.minimum(clearance, end)), violated, diverged

    def _rowset(self, rows: list) -> _RowSet:
        """The :class:`_RowSet` of ``rows`` (:func:`per_row_set`)."""
        return per_row_set(
            self._rowsets,
            rows,
            lambda: _RowSet(
                [self.models[r] for r in rows],
                [self.datas[r] for r in rows],
                _transposed([self._fields[r] for r in rows]),
                [self._sensordata[r] for r in rows],
                np.asarray(rows, dtype=np.int64),
            ),
        )

    def _write_back(self, rs: _RowSet, last_control: np.ndarray, diverged: np.ndarray) -> None:
        """Write each row's interval end into its data and forward it: the end state and the
        controls held over the interval (``last_control``, ``ctrl`` then ``qfrc_applied``),
        or, diverged, the last finite state and no controls, so that obs and info never
        hold NaN. One ``mj_setState`` per row (:data:`_END`)."""
        ns, index, k = self.nstate, rs.ids, len(rs.ids)
        end = self._end[:k]
        end[:, :ns] = self._states[:k, -1]
        end[:, ns:] = last_control
        if diverged.any():
            bad = np.flatnonzero(diverged)
            end[bad, :ns] = self._good[index[bad]]
            end[bad, ns:] = 0.0
            ok = np.flatnonzero(~diverged)
            self._good[index[ok]] = end[ok, :ns]
        else:
            self._good[index] = end[:, :ns]
        for m, d, e in zip(rs.models, rs.datas, end, strict=True):
            mujoco.mj_setState(m, d, e, _END)
            mujoco.mj_forward(m, d)

    def observe(self, rows, jacs: np.ndarray, base_idx=None) -> np.ndarray:
        """The observations of ``rows`` after :meth:`advance`: :func:`observe_rows`' values,
        read through each data's arrays fetched once and the end states just written back."""
        rs = self._rowset(rows)
        _ee_jacobians(rs.models, rs.datas, self.idx, jacs)
        end = self._end[: len(rows)]
        return _observed_views(
            self.idx, end[:, self._qpos], end[:, self._qvel], rs.fields, self._capture_local[rs.ids], jacs, base_idx
        )

    def clock(self, k: int) -> np.ndarray:
        """The clock [s] of the states the last :meth:`advance` wrote back into its k rows."""
        return self._end[:k, _TIME].copy()

    def clearance(self, row: int) -> float:
        """Row ``row``'s clearance [m] at its current, forwarded state (the sensors' least)."""
        return float(self.clearances(row).min())

    def clearances(self, row: int) -> np.ndarray:
        """Row ``row``'s sensors' clearances [m], in :data:`CLEARANCE_SENSORS`' order (a copy:
        an index array copies)."""
        return self._sensordata[row][self.sensors]


def interval_checks(
    states: np.ndarray,
    sensors: np.ndarray,
    rows: np.ndarray,
    state0_time: np.ndarray,
    advance_s: np.ndarray,
    clock_tol: np.ndarray,
    qpos_qvel: slice,
    runaway: np.ndarray,
    limit_adr: np.ndarray,
    limit_lo: np.ndarray,
    limit_hi: np.ndarray,
    sensor_adr: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The checks of k rows' interval (step 2 of the module docstring), on its recorded
    physics states ``states`` (k, frame_skip, nstate) (FULLPHYSICS vectors, the clock first)
    and the ``sensors`` (k, frame_skip, nsensordata) each state's step read.

    ``rows`` are the rows' lockstep indices into the per-row ``advance_s`` (n, frame_skip),
    the clock's advance at each state [s], and ``clock_tol`` (n, 1) [s]; ``state0_time`` (k,)
    the clocks before the interval [s]; ``qpos_qvel`` the columns of qpos then qvel;
    ``runaway`` their bounds at the interval's end [m, rad, rad/s]; ``limit_adr`` the eq. 35
    joints' qpos addresses and ``limit_lo``, ``limit_hi`` their ranges; ``sensor_adr`` the
    clearance sensors' addresses. Returns ``(clearance, violated, diverged)`` (k,): the least
    clearance [m] over the inner states (the sensors of the first state read the state before
    the interval; ``inf`` when there is none), whether a state left an eq. 35 range, and
    whether the row diverged -- a non-finite state, a runaway at the end, or a clock that
    MuJoCo reset (it resets a bad state to qpos0, clock 0, and warns) -- which overrides
    ``violated``. NaN compares False, and a non-finite state is caught as such.
    :func:`~space_capture.envs.core_jit.interval` is its compiled twin.
    """
    k = len(states)
    expected = state0_time[:, None] + advance_s[rows]
    reset = (np.abs(states[:, :, _TIME] - expected) > clock_tol[rows]).any(axis=1)
    x = states[:, :, qpos_qvel]  # qpos then qvel
    finite = np.isfinite(x).reshape(k, -1).all(axis=1)
    runaway_ = (np.abs(x[:, -1]) > runaway).any(axis=1)
    lim = x[:, :, limit_adr]
    violated = ((lim <= limit_lo) | (lim >= limit_hi)).reshape(k, -1).any(axis=1)
    diverged = reset | ~finite | runaway_
    violated &= ~diverged
    inner = sensors[:, 1:, sensor_adr].reshape(k, -1)
    clearance = inner.min(axis=1) if inner.shape[1] else np.full(k, np.inf)
    return clearance, violated, diverged


# -- the outcome of a step --------------------------------------------------------------------
def worst_step_cost(sem: Semantics, lo: np.ndarray, hi: np.ndarray, dt: float) -> float:
    """An upper bound of one step's cost that does not end the episode: the violation
    penalty, the tracking term at 6 m (farther than the arm and the capture point can be
    apart) and the effort at full torque on every motor."""
    full = float(np.sum(np.maximum(lo * lo, hi * hi))) * dt
    return sem.violation_penalty + sem.tracking_weight * 6.0 + sem.effort_weight * full


def outcome_rows(
    sem: Semantics,
    episodes: list,
    obs: np.ndarray,
    times: np.ndarray,
    tau: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    dt: np.ndarray,
    clearance: np.ndarray,
    violated: np.ndarray,
    diverged: np.ndarray,
    horizons: np.ndarray,
    truncate: bool = False,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict]:
    """``(reward, terminated, truncated, info)`` of k rows whose physics is done (module
    docstring), each an array over the rows (``info``: one array per key); updates each
    row's :class:`Episode`. ``obs`` (k, dim) are the rows' new observations at clock
    ``times`` [s]; ``tau``, ``lo`` and ``hi`` (k, 5) the commanded torques and the motors'
    range [N m]; ``dt`` the control steps [s]. ``horizons`` are the time limits [steps]: a
    failure that ends the episode pays for every step up to it. With ``truncate`` an episode
    is truncated at it (the vector env); else a ``TimeLimit`` wrapper does that (the single
    env). :func:`outcome` is its k = 1 case."""
    k = len(episodes)
    diverged, violated = np.asarray(diverged, dtype=bool), np.asarray(violated, dtype=bool)
    clearance = np.asarray(clearance, dtype=float)
    terms = core_jit.step_terms if core_jit.ENABLED else step_terms
    effort, error, speed, collided, saturated = terms(sem, obs, tau, lo, hi, dt, clearance, diverged)
    bad = collided | violated | diverged
    J, steps = np.empty(k), np.empty(k, dtype=int)
    captured = np.empty(k, dtype=bool)
    capture_time = np.empty(k, dtype=object)
    rows = zip(
        episodes,
        effort.tolist(),
        np.asarray(times, dtype=float).tolist(),
        error.tolist(),
        speed.tolist(),
        bad.tolist(),
        strict=True,
    )
    for j, (ep, effort_j, t_j, error_j, speed_j, bad_j) in enumerate(rows):
        ep.step += 1
        ep.J += effort_j
        J[j], steps[j] = ep.J, ep.step
        captured[j] = ep.capture.update(t_j, error_j, speed_j, failed=bad_j)
        capture_time[j] = ep.capture.capture_time
    failed_out = (diverged | collided | violated) if sem.terminate_on_violation else diverged
    penalty = np.where(bad, -sem.violation_penalty, 0.0)
    if failed_out.any():  # a failure that ends the episode pays for every step it skips
        for i in np.flatnonzero(failed_out).tolist():
            skipped = max(int(horizons[i]) - int(steps[i]), 0) + 1
            penalty[i] = -worst_step_cost(sem, lo[i], hi[i], float(dt[i])) * skipped
    info: dict[str, Any] = {
        "effort": effort,
        "J": J,
        "tracking_error": error,
        "min_clearance": clearance,
        "collided": collided,
        "joint_limit_violated": violated.copy(),
        "diverged": diverged.copy(),
        "saturated": saturated,
        "time": np.asarray(times, dtype=float),
        "captured": captured,
        "capture_time_s": capture_time,
        "reward_tracking": -sem.tracking_weight * error,
        "reward_effort": -sem.effort_weight * effort,
        "reward_penalty": penalty,
    }
    reward = info["reward_tracking"] + info["reward_effort"] + penalty
    terminated = (failed_out | captured) if sem.terminate_on_capture else failed_out.copy()
    for j, ep in enumerate(episodes):
        ep.terminated = bool(terminated[j])
    # as Gymnasium's TimeLimit: truncated at the limit, whether or not the step also terminated
    truncated = steps >= horizons if truncate else np.zeros(k, dtype=bool)
    return reward, terminated, truncated, info


def step_terms(
    sem: Semantics,
    obs: np.ndarray,
    tau: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    dt: np.ndarray,
    clearance: np.ndarray,
    diverged: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The per-row numbers of :func:`outcome_rows`: ``(effort, error, speed, collided,
    saturated)`` (k,) each. ``effort`` is ``tau^T tau dt`` of the applied torques (``tau``
    clipped to ``[lo, hi]``) [N^2 m^2 s], 0 where the row diverged (its step never happened);
    ``error`` and ``speed`` the capture test's ``|x_C - x_e|`` [m] and ``|v_C - v_e|`` [m/s] of
    the observations ``obs``; ``collided`` a clearance [m] below ``collision_margin`` of a row
    that did not diverge; ``saturated`` whether a torque was clipped. The numpy reference;
    :func:`~space_capture.envs.core_jit.step_terms` is its compiled twin."""
    applied = np.minimum(np.maximum(tau, lo), hi)  # np.clip's values, at a fraction of its overhead
    effort = _dots(applied) * dt
    if diverged.any():
        effort = np.where(diverged, 0.0, effort)
    collided = (clearance < sem.collision_margin) & ~diverged
    error, speed = capture_errors_rows(obs)
    return effort, error, speed, collided, (applied != tau).any(axis=1)


def row_info(info: dict, j: int) -> dict:
    """Row ``j`` of :func:`outcome_rows`' ``info`` as the single env's ``info``: Python
    floats, bools and None."""
    return {key: v.tolist()[j] for key, v in info.items()}


def outcome(
    sem: Semantics,
    ep: Episode,
    data,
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
    """``(reward, terminated, truncated, info)`` of one step (:func:`outcome_rows` of one
    row); ``data`` gives the clock."""
    reward, terminated, truncated, info = outcome_rows(
        sem, [ep], obs[None], np.array([data.time]), np.asarray(tau, dtype=float)[None], lo[None], hi[None],
        np.array([dt]), np.array([clearance]), np.array([violated]), np.array([diverged]), np.array([horizon]),
        truncate,
    )  # fmt: skip
    return float(reward[0]), bool(terminated[0]), bool(truncated[0]), row_info(info, 0)
