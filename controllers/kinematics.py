"""The controller's own MuJoCo model: Jacobians, their rates and inverse dynamics.

Each controller compiles its own ``MjModel``/``MjData`` from the shipped MJCF and writes
only what it observes into it; it never touches the env's simulation. Optionally its
masses and inertias differ from the plant's (``model_error``), to study the modelling
errors the paper mentions.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import mujoco
import numpy as np

from space_capture.checks import is_count, is_real, short_repr
from space_capture.controllers import chain_jit
from space_capture.envs.model import ARM_BODIES, Indices, PhysicalParameters, load_model
from space_capture.errors import ControllerError
from space_capture.rotations import cross3, norm3

#: Bodies whose mass and inertia ``model_error`` perturbs.
PERTURBED_BODIES = ("servicer", *ARM_BODIES)
#: the explicit ``mass_scale`` factors taken [-]: a model a million times off is no model of the
#: arm (a factor of 1e300 made MuJoCo warn of a singular inertia and the torques 1e301)
MASS_SCALE_RANGE = (1e-3, 1e3)


class OwnModel:
    """Kinematics and dynamics of the SMS in the paper's coordinates.

    Args:
        model_error: relative standard deviation of a multiplicative perturbation of the
            mass and the inertia of the servicer and both links (0 = exact model).
        model_error_seed: seed of that perturbation.
        mass_scale: explicit factors ``(servicer, link1, link2)`` instead of a random draw.
    """

    #: The servicer's base in this model (``controllers.generalized`` has the free-floating one).
    base = "fixed"
    #: What CLIK calls the end-effector Jacobian of this model, and the error class of its
    #: singularity (``None``: :class:`~space_capture.controllers.clik.SingularJacobianError`).
    jacobian_name = "end-effector Jacobian"
    singular_error: type | None = None

    def __init__(
        self,
        model_error: float = 0.0,
        model_error_seed: int = 0,
        mass_scale: Sequence[float] | np.ndarray | None = None,
    ):
        if not (is_real(model_error) and 0 <= model_error < 0.5):
            raise ControllerError(f"model_error={short_repr(model_error)} must be a number in [0, 0.5)")
        if not is_count(model_error_seed):
            raise ControllerError(f"model_error_seed={short_repr(model_error_seed)} must be a whole number >= 0")
        self.model = load_model(scene=False, base=self.base)
        self.data = mujoco.MjData(self.model)
        self.idx = Indices.from_model(self.model)
        self.params = PhysicalParameters.from_model(self.model)
        self.target_scale: float | np.ndarray = 1.0
        if mass_scale is None and model_error > 0:
            rng = np.random.default_rng(model_error_seed)
            mass_scale = tuple(np.clip(1 + model_error * rng.standard_normal(3), 0.2, 5.0))
            # drawn after the SMS factors, so that those stay as they were before the target's
            self.target_scale = np.clip(1 + model_error * rng.standard_normal(3), 0.2, 5.0)
        #: the factors applied ``(servicer, link1, link2)`` [-]
        self.mass_scale = (1.0, 1.0, 1.0) if mass_scale is None else self._perturb(mass_scale)
        self.link2 = self.model.body("link2").id
        nv = self.model.nv
        self._jacp = np.zeros((3, nv))
        self._jdot = np.zeros((3, nv))
        self._jacr = np.zeros((3, nv))
        self._acc = np.zeros(nv)
        self._tau = np.zeros(nv)

    def _perturb(self, scale) -> tuple[float, float, float]:
        """Scale the masses and inertias of :data:`PERTURBED_BODIES` by ``scale`` (3,), each
        factor in [:data:`MASS_SCALE_RANGE`]; returns the factors as floats."""
        lo, hi = MASS_SCALE_RANGE
        try:  # any sequence of 3 numbers (a list, a tuple, an array, a range); nothing nested
            items = None if isinstance(scale, (str, bytes, dict)) else list(scale)
        except TypeError:  # a scalar
            items = None
        if items is None or len(items) != 3 or not all(is_real(k) and lo <= k <= hi for k in items):
            raise ControllerError(f"mass_scale={short_repr(scale)} must be 3 factors in [{lo:g}, {hi:g}]")
        factors = (float(items[0]), float(items[1]), float(items[2]))
        for name, k in zip(PERTURBED_BODIES, factors, strict=True):
            b = self.model.body(name).id
            self.model.body_mass[b] *= k
            self.model.body_inertia[b] *= k
        mujoco.mj_setConst(self.model, self.data)
        return factors

    def target_inertia(self, scenario=None) -> np.ndarray:
        """The controller's model of the target's principal moments [kg m^2]: the scenario's
        (the paper assumes them known), else the MJCF's, times the ``model_error`` factors."""
        nominal = getattr(scenario, "target_inertia", None)
        if nominal is None:
            nominal = self.params.inertia[3]
        return np.asarray(nominal, dtype=float) * self.target_scale

    # -- state ------------------------------------------------------------------------------
    def observe(self, o) -> None:
        """Take from an :class:`~space_capture.envs.observation.Observation` what the model
        needs beyond ``q`` and ``qdot``: nothing for the fixed base (the servicer's centre
        is the origin)."""

    def set_state(self, q, qdot) -> None:
        """Write ``q``, ``qdot`` (paper order) and update positions and velocities."""
        d = self.data
        d.qpos[self.idx.qpos] = q
        d.qvel[self.idx.dof] = qdot
        mujoco.mj_kinematics(self.model, d)
        mujoco.mj_comPos(self.model, d)
        mujoco.mj_comVel(self.model, d)

    def set_positions(self, q) -> None:
        """Write ``q`` only and update positions (for objective gradients)."""
        self.data.qpos[self.idx.qpos] = q
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_comPos(self.model, self.data)

    # -- kinematics -------------------------------------------------------------------------
    def ee_position(self) -> np.ndarray:
        return self.data.site_xpos[self.idx.ee_site].copy()

    def ee_jacobian(self) -> np.ndarray:
        """``J_e`` of eq. 23, (3, 5): end-effector velocity per paper-coordinate rate."""
        mujoco.mj_jacSite(self.model, self.data, self._jacp, None, self.idx.ee_site)
        return self._jacp[:, self.idx.dof].copy()

    def ee_jacobian_dot(self) -> np.ndarray:
        """``dJ_e/dt`` (3, 5) at the current state (``mj_jacDot``)."""
        point = self.data.site_xpos[self.idx.ee_site]
        mujoco.mj_jacDot(self.model, self.data, self._jdot, None, point, self.link2)
        return self._jdot[:, self.idx.dof].copy()

    def link2_axis(self) -> tuple[np.ndarray, np.ndarray]:
        """Link 2's axis (from joint 2 to the end-effector) in N and its rotational Jacobian
        (3, 5) at the positions last written."""
        mujoco.mj_jacBody(self.model, self.data, self._jacp, self._jacr, self.link2)
        return self.data.xmat[self.link2][0::3].copy(), self._jacr[:, self.idx.dof].copy()

    def link2_points(self, local_x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Positions (n, 3) and Jacobians (n, 3, 5) of points ``[x, 0, 0]`` of link 2.

        One ``mj_jacBody`` call: ``J_point = J_origin - [r]x J_rot`` with ``r`` the offset
        of the point from link 2's origin.
        """
        d = self.data
        origin = d.xpos[self.link2]
        x, y, z = d.xmat[self.link2][0::3]  # link 2's local x axis in N
        mujoco.mj_jacBody(self.model, d, self._jacp, self._jacr, self.link2)
        jp, jr = self._jacp[:, self.idx.dof], self._jacr[:, self.idx.dof]
        # every point lies on the axis, r = s a: J = jp - [r]x jr = jp + s (jr^T x a)^T
        skew = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
        K = -skew @ jr
        axis = np.array([x, y, z])
        return origin + np.outer(local_x, axis), jp[None] + local_x[:, None, None] * K[None]

    # -- dynamics ---------------------------------------------------------------------------
    def inverse_dynamics(self, qddot) -> np.ndarray:
        """``tau = H(q) qddot + C(q, qdot) qdot`` (eq. 10 without d) by ``mj_rne`` [N m]."""
        self._acc[:] = 0.0
        self._acc[self.idx.dof] = qddot
        self.data.qacc[:] = self._acc
        mujoco.mj_rne(self.model, self.data, 1, self._tau)
        return self._tau[self.idx.dof].copy()


def pose_difference(q, target, full_turn: np.ndarray) -> np.ndarray:
    """``q - target`` (paper order), each coordinate whose range is a full turn
    (``full_turn``, a mask: roll, yaw, joint 2) taken the short way, in ``[-pi, pi)``."""
    dq = np.asarray(q, dtype=float) - target
    dq[full_turn] = np.remainder(dq[full_turn] + math.pi, 2 * math.pi) - math.pi
    return dq


def full_turns(params: PhysicalParameters) -> np.ndarray:
    """The mask of the coordinates whose range is a full turn (``q`` and ``q + 2 pi`` are one pose)."""
    return params.q_range[:, 1] - params.q_range[:, 0] >= 2 * math.pi - 1e-9


def aligned_poses(params: PhysicalParameters, point, direction) -> list[np.ndarray]:
    """The configurations (paper order, up to 4) that put the end-effector at ``point``
    [m] with link 2 along the unit ``direction`` (in N), in closed form (beyond the paper:
    the docking poses of the predictive trajectory).

    Both arm joints turn about the servicer's z axis and joint 1 sits at ``rho_0`` on its
    x axis (eqs. 1-2), so the arm lies in a plane through the servicer centre: the plane of
    ``point`` and ``direction``. In it joint 2 is at ``W = point - 2 rho_2 direction``, and
    joint 1 where the circle of radius ``rho_0`` about the centre meets the circle of
    radius ``2 rho_1`` about W (two points, or none out of reach); each plane normal sign
    gives one attitude ``C_NS = [e_x e_y e_z]`` (its 3-2-1 Euler angles, eq. 8). Returns
    ``[]`` when the pose is out of reach or ``point`` lies along ``direction`` from the centre.
    """
    rho0, rho1, rho2, _ = params.rho
    point, a = np.asarray(point, dtype=float), np.asarray(direction, dtype=float)
    wrist = point - 2 * rho2 * a
    normal = cross3(point, a)
    size, d = norm3(normal), norm3(wrist)
    if size < 1e-9 or d < 1e-9:
        return []
    normal /= size
    b1 = wrist / d
    b2 = cross3(normal, b1)
    x = (d * d + rho0 * rho0 - 4 * rho1 * rho1) / (2 * d)
    if x * x > rho0 * rho0:
        return []
    out = []
    for side in (1.0, -1.0):
        mount = x * b1 + side * math.sqrt(rho0 * rho0 - x * x) * b2  # joint 1 [m]
        ex = mount / rho0
        for sign in (1.0, -1.0):
            ez = sign * normal
            ey = cross3(ez, ex)
            v = wrist - mount
            q1 = math.atan2(float(v @ ey), float(v @ ex))
            q12 = math.atan2(float(a @ ey), float(a @ ex))
            q2 = math.remainder(q12 - q1, 2 * math.pi)
            roll, pitch = math.atan2(ey[2], ez[2]), -math.asin(max(-1.0, min(1.0, float(ex[2]))))
            out.append(np.array([roll, pitch, math.atan2(ex[1], ex[0]), q1, q2]))
    return out


@dataclass(frozen=True)
class Link2Frames:
    """Link 2's origin (n, 3) [m], axis (n, 3) in N, and its body Jacobians ``jp``, ``jr``
    (n, 3, 5) at n configurations."""

    origin: np.ndarray
    axis: np.ndarray
    jp: np.ndarray
    jr: np.ndarray

    def points(self, local_x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Positions (n, m, 3) and Jacobians (n, m, 3, 5) of points ``[x, 0, 0]`` of link 2.

        Every point lies on the axis, ``r = s a``: ``J_point = J_origin - [r]x J_rot``.
        """
        pos = self.origin[:, None, :] + local_x[None, :, None] * self.axis[:, None, :]
        return pos, self.jp[:, None] + local_x[None, :, None, None] * self.axis_jac[:, None]

    @staticmethod
    def concatenate(frames: list) -> Link2Frames:
        """The rows of several :class:`Link2Frames`, in order."""
        return Link2Frames(*(np.concatenate([getattr(f, k) for f in frames]) for k in ("origin", "axis", "jp", "jr")))

    @cached_property
    def axis_jac(self) -> np.ndarray:
        """:meth:`axis_jacobian`, computed once."""
        return self.axis_jacobian()

    def axis_jacobian(self) -> np.ndarray:
        """``d a / dq`` (n, 3, 5) of the unit axis ``a``: ``-[a]x J_rot``, column i
        ``J_rot_i x a``; a point ``s a`` from the origin has the Jacobian ``jp + s da/dq``."""
        x, y, z = self.axis[:, 0:1], self.axis[:, 1:2], self.axis[:, 2:3]
        jx, jy, jz = self.jr[:, 0], self.jr[:, 1], self.jr[:, 2]
        K = np.empty_like(self.jr)
        K[:, 0], K[:, 1], K[:, 2] = z * jy - y * jz, x * jz - z * jx, y * jx - x * jy
        return K


@dataclass(frozen=True)
class RowKinematics:
    """The own model at n states (q, qdot): end-effector position (n, 3) [m], ``J_e`` and
    ``dJ_e/dt`` (n, 3, 5), and link 2's frames (:class:`Link2Frames`)."""

    ee: np.ndarray
    J: np.ndarray
    Jdot: np.ndarray
    link2: Link2Frames


class RowModels:
    """One ``MjData`` per row of a batch on an :class:`OwnModel`'s ``MjModel``: each row's
    state stays written from :meth:`states` to :meth:`inverse_dynamics`, so the inverse
    dynamics need no second forward pass. Configurations that are only visited (the
    ``lambda_dot`` differences) use the own model's ``MjData``."""

    def __init__(self, own: OwnModel, compiled: bool | None = None):
        self.own = own
        self.datas: list = []
        self._views: list = []  # per data: its qpos, qvel, site_xpos, xpos and xmat arrays
        # the compiled chain kernels (controllers.chain_jit) where numba is on (or
        # ``compiled``) and they cover the model; its constants are read at each states()
        use = chain_jit.ENABLED if compiled is None else bool(compiled)
        chain = chain_jit.chain_of(own.model, own.link2, own.idx.ee_site, own.idx.dof) if use else None
        self._chain = chain if own.base == "fixed" else None
        self._reader = None if self._chain is None else chain_jit.ConstantsReader(self._chain, own.model)
        self._consts = None if self._reader is None else self._reader()
        self._observe: Any = None  # row i's observation, for a model that needs more than q (states)

    def _rows(self, n: int) -> list:
        while len(self.datas) < n:
            self.datas.append(mujoco.MjData(self.own.model))
            self._views.append(_views(self.datas[-1]))
        return self.datas[:n]

    def __getstate__(self) -> dict:
        # the views belong to these datas: a copy (deepcopy, pickle) rebuilds them on its own
        return {k: v for k, v in self.__dict__.items() if k != "_views"}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._views = [_views(d) for d in self.datas]
        if "_reader" not in state:  # pickled before the reader existed
            self._reader = None if self._chain is None else chain_jit.ConstantsReader(self._chain, self.own.model)

    def constants(self) -> tuple | None:
        """The compiled chain kernels' model constants, read now (an edit to the model, or a
        replaced ``own.model``, is honoured), or None where the rows go through MuJoCo (no
        numba, or a free-floating base)."""
        if self._reader is None:
            return None
        if self._reader.model is not self.own.model:  # the own model's MjModel was replaced
            self._reader = chain_jit.ConstantsReader(self._reader.chain, self.own.model)
        self._consts = self._reader()
        return self._consts

    def keep(self, q: np.ndarray, qdot: np.ndarray, H: np.ndarray, bias: np.ndarray) -> None:
        """Take the n states (n, 5) and their eq. 10 ``H``, ``C qdot`` that a compiled
        control step (:mod:`~space_capture.controllers.step_jit`) computed, as
        :meth:`states` keeps its own, for :meth:`inverse_dynamics` and :meth:`link2_frames`."""
        self._q, self._qdot, self._observe, self._H, self._bias = q, qdot, None, H, bias

    def states(self, q: np.ndarray, qdot: np.ndarray, observe=None) -> RowKinematics:
        """Write n states (n, 5) (paper order) and read the kinematics of each.

        ``observe(i)`` gives row i's :class:`~space_capture.envs.observation.Observation`
        for a model that needs more than ``q`` (the free-floating base); such a model is
        used through its own methods, row after row, on its one ``MjData``.
        """
        self._q, self._qdot, self._observe = q, qdot, observe
        if self.own.base != "fixed":
            return self._states_generic(q, qdot, observe)
        consts = self.constants()
        if consts is not None:
            ee, J, Jdot, *frame, self._H, self._bias = chain_jit.states(consts, q, qdot)
            return RowKinematics(ee, J, Jdot, Link2Frames(*frame))
        own, m = self.own, self.own.model
        n = len(q)
        dof, site, body = own.idx.dof, own.idx.ee_site, own.link2
        datas = self._rows(n)
        qpos, qvel = self._full(datas, "qpos", own.idx.qpos, q), self._full(datas, "qvel", dof, qdot)
        ee, origin, axis = np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 3))
        jac = [np.empty((n, 3, m.nv)) for _ in range(4)]  # J_e, dJ_e/dt, link 2's jp, jr; MuJoCo's dofs
        for i, (d, (d_qpos, d_qvel, d_site, d_xpos, d_xmat)) in enumerate(zip(datas, self._views, strict=False)):
            d_qpos[:], d_qvel[:] = qpos[i], qvel[i]
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            mujoco.mj_comVel(m, d)
            ee[i] = d_site[site]
            mujoco.mj_jacSite(m, d, jac[0][i], None, site)
            mujoco.mj_jacDot(m, d, jac[1][i], None, d_site[site], body)
            mujoco.mj_jacBody(m, d, jac[2][i], jac[3][i], body)
            origin[i], axis[i] = d_xpos[body], d_xmat[body, 0::3]
        J, Jdot, jp, jr = (np.take(a, dof, axis=2) for a in jac)  # C-contiguous, as the products below expect
        return RowKinematics(ee, J, Jdot, Link2Frames(origin, axis, jp, jr))

    @staticmethod
    def _full(datas: list, field: str, index: np.ndarray, values: np.ndarray) -> np.ndarray:
        """Whole ``qpos`` or ``qvel`` vectors (n, nq or nv) for the rows: each row's own, with
        the paper coordinates ``values`` (n, 5) written at ``index``."""
        out = np.array([getattr(d, field) for d in datas])
        out[:, index] = values
        return out

    def _states_generic(self, q, qdot, observe) -> RowKinematics:
        own, n = self.own, len(q)
        ee, J, Jdot = np.empty((n, 3)), np.empty((n, 3, 5)), np.empty((n, 3, 5))
        frames = []
        for i in range(n):
            own.observe(observe(i))
            own.set_state(q[i], qdot[i])
            ee[i], J[i], Jdot[i] = own.ee_position(), own.ee_jacobian(), own.ee_jacobian_dot()
            frames.append(self._frame())
        return RowKinematics(ee, J, Jdot, _stack_frames(frames))

    def _frame(self) -> tuple:
        """Link 2's frame at the positions last written, through the model's own methods
        (its point Jacobians carry the model's corrections, e.g. ``- J_com`` when floating)."""
        pos, jac = self.own.link2_points(np.zeros(1))
        axis, jr = self.own.link2_axis()
        return pos[0], axis, jac[0], jr

    def link2_frames(self, q: np.ndarray) -> Link2Frames:
        """Link 2's frames at m configurations (m, 5), through the own model's ``MjData``;
        configuration i belongs to row ``i mod n`` of the n rows last given to :meth:`states`
        (their observations)."""
        own = self.own
        n = len(q)
        if own.base != "fixed":
            frames = []
            for i in range(n):
                own.observe(self._observe(i % len(self._q)))
                own.set_positions(q[i])
                frames.append(self._frame())
            return _stack_frames(frames)
        if self._consts is not None:
            return Link2Frames(*chain_jit.frames(self._consts, q))
        m, d, body = own.model, own.data, own.link2
        d_qpos, d_xpos, d_xmat = d.qpos, d.xpos, d.xmat  # views, fetched once
        qpos = np.repeat(d_qpos[None], n, axis=0)
        qpos[:, own.idx.qpos] = q
        origin, axis, jacp, jacr = np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 3, m.nv)), np.empty((n, 3, m.nv))
        for i in range(n):
            d_qpos[:] = qpos[i]  # set_positions
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            mujoco.mj_jacBody(m, d, jacp[i], jacr[i], body)
            origin[i], axis[i] = d_xpos[body], d_xmat[body, 0::3]
        jp, jr = np.take(jacp, own.idx.dof, axis=2), np.take(jacr, own.idx.dof, axis=2)
        return Link2Frames(origin, axis, jp, jr)

    def inverse_dynamics(self, qddot: np.ndarray) -> np.ndarray:
        """``tau = H(q) qddot + C(q, qdot) qdot`` (eq. 10 without d) [N m], (n, 5), by
        ``mj_rne`` at the states last written by :meth:`states`."""
        own, m = self.own, self.own.model
        tau = np.empty((len(qddot), 5))
        if own.base != "fixed":
            for i in range(len(qddot)):
                own.observe(self._observe(i))
                own.set_state(self._q[i], self._qdot[i])
                tau[i] = own.inverse_dynamics(qddot[i])
            return tau
        if self._consts is not None:
            return np.einsum("nij,nj->ni", self._H[: len(qddot)], qddot) + self._bias[: len(qddot)]
        dof = own.idx.dof
        acc = np.zeros((len(qddot), m.nv))
        acc[:, dof] = qddot
        out = np.empty((len(qddot), m.nv))
        for i, d in enumerate(self._rows(len(qddot))):
            d.qacc[:] = acc[i]
            mujoco.mj_rne(m, d, 1, out[i])
        return np.take(out, dof, axis=1)


def _views(d: mujoco.MjData) -> tuple:
    """``d``'s qpos, qvel, site_xpos, xpos and xmat arrays (views into it)."""
    return d.qpos, d.qvel, d.site_xpos, d.xpos, d.xmat


def _stack_frames(frames: list) -> Link2Frames:
    return Link2Frames(*(np.array([f[k] for f in frames]) for k in range(4)))
