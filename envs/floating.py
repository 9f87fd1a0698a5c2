"""The free-floating servicer base (beyond the paper): the same MJCF with three slides.

The paper fixes the servicer's centre at the origin (``r_S = 0``, eq. 1): its thrusters
hold its position. With ``base="free-floating"`` the thrusters are off: the servicer's
centre translates freely. The model is built from the shipped MJCF (nothing is copied)
with :class:`mujoco.MjSpec`, by putting three unactuated slide joints
``servicer_x``, ``servicer_y``, ``servicer_z`` (along N's axes) in front of the servicer's
three attitude hinges. MuJoCo composes the joints of one body in order, so the slides
translate the servicer's centre to ``r_S = [x, y, z]`` and the hinges then turn it about
that centre exactly as before (``C_NS = Rz(psi) Ry(theta) Rx(phi)``, eq. 8). The attitude
and the arm keep their motors (eq. 10); the slides have none.

Generalised coordinates of the 8-DOF servicer-arm system (MuJoCo's dof order):
``[x, y, z, psi, theta, phi, theta1, theta2]``; the target keeps its ball joint.

With gravity zero and contacts off, the only forces on the servicer-arm system are the
motors' (internal, or pure torques on the servicer) and the disturbance (torques on the
attitude and the arm, eq. 10), so its linear momentum ``p = sum_i m_i v_i`` is conserved
and its centre of mass stays where it starts. A scenario starts with ``p = 0``
(:func:`zero_momentum_base_velocity`).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from space_capture.errors import ModelError

BASES: tuple[str, ...] = ("fixed", "free-floating")
#: The three slides of the free-floating base, along N's x, y, z [m].
BASE_JOINTS: tuple[str, ...] = ("servicer_x", "servicer_y", "servicer_z")
#: The body that carries the slides; it and its subtree (the arm) form the momentum system.
BASE_BODY = "servicer"
_JOINT_ATTRS = (
    "type",
    "axis",
    "pos",
    "range",
    "limited",
    "damping",
    "armature",
    "frictionloss",
    "stiffness",
    "springref",
    "ref",
    "margin",
    "group",
    "actfrclimited",
    "actfrcrange",
    "solref_limit",
    "solimp_limit",
    "solref_friction",
    "solimp_friction",
)


def check_base(base, what: str = "base") -> str:
    """``base`` if it names a base, else :class:`ModelError` naming ``what`` and the value."""
    if base not in BASES:
        raise ModelError(f"{what}={base!r}: unknown base, choose one of {list(BASES)}")
    return base


def free_floating_spec(path: str | Path) -> mujoco.MjSpec:
    """The MJCF at ``path`` with the servicer's three slides added in front of its hinges.

    MjSpec appends joints, so the hinges are removed and added again, attribute by
    attribute, behind the slides; their names (and the motors that name them) stay.
    """
    spec = mujoco.MjSpec.from_file(str(path))
    body = spec.body(BASE_BODY)
    if body is None:
        raise ModelError(f"{path}: MJCF model has no body named {BASE_BODY!r}")
    hinges = [{a: _copy(getattr(j, a)) for a in _JOINT_ATTRS} | {"name": j.name} for j in body.joints]
    for j in list(body.joints):  # MuJoCo 4: spec.delete(element); 3.3: element.delete()
        spec.delete(j) if hasattr(spec, "delete") else j.delete()
    for name, axis in zip(BASE_JOINTS, np.eye(3), strict=True):
        body.add_joint(name=name, type=mujoco.mjtJoint.mjJNT_SLIDE, axis=axis, limited=0)
    for attrs in hinges:
        body.add_joint(**attrs)
    for key in spec.keys:  # keyframes gain the base's three coordinates (at the origin)
        if len(key.qpos):
            key.qpos = np.concatenate([np.zeros(3), np.asarray(key.qpos)]).tolist()
    _add_start_marker(spec)
    return spec


def _add_start_marker(spec: mujoco.MjSpec) -> None:
    """Visual marks of the base's start, fixed in N, so that videos show its drift: a
    translucent ghost of the servicer box at the origin and axes through its centre.
    Visual only (no mass, no collision group)."""
    visual = spec.geom("servicer_visual")
    half = np.asarray(visual.size if visual is not None else (0.5, 0.5, 0.5), dtype=float)
    world = spec.worldbody
    common = dict(contype=0, conaffinity=0, group=2, density=0)
    world.add_geom(
        name="base_start_ghost", type=mujoco.mjtGeom.mjGEOM_BOX, size=half * 1.001, rgba=[0.6, 0.9, 1.0, 0.22], **common
    )
    for name, axis, rgba in (
        ("base_start_axis_y", 1, [0.2, 1.0, 0.3, 0.9]),
        ("base_start_axis_z", 2, [0.3, 0.5, 1.0, 0.9]),
    ):
        end = np.zeros(3)
        end[axis] = 2.0 * half[axis]
        world.add_geom(
            name=name,
            type=mujoco.mjtGeom.mjGEOM_CAPSULE,
            fromto=[*(-end), *end],
            size=[0.008, 0, 0],
            rgba=rgba,
            **common,
        )


def _copy(v):
    """A value detached from the spec (MuJoCo 3.3 returns enums and arrays that view it)."""
    if isinstance(v, np.ndarray):
        return v.copy()
    if isinstance(v, (bool, int, float)):
        return v
    return type(v)(int(v)) if hasattr(v, "__int__") else list(v)


_COMPILED: dict[tuple, mujoco.MjModel] = {}


def _stamp(path: Path) -> tuple:
    """What identifies the MJCF's compiled form: every XML file beside it (the scene
    includes the model), by name, size and modification time [ns]."""
    files = sorted({path, *path.parent.glob("*.xml")})
    return tuple((f.name, *((s := f.stat()).st_size, s.st_mtime_ns)) for f in files if f.exists())


def compile_model(path: str | Path, base: str = "fixed") -> mujoco.MjModel:
    """Compile the MJCF at ``path`` with the given base (``"fixed"``: the file as it is).

    The compiled model is kept per process, keyed by the files' names, sizes and times,
    and each call returns its own copy: a vector env of N sub-envs parses the XML once
    (24 ms each on this host) instead of N times, and a caller may change its copy."""
    path, base = Path(path).resolve(), check_base(base)
    key = (str(path), base, _stamp(path))
    model = _COMPILED.get(key)
    if model is None:
        if not path.is_file():
            raise ModelError(f"MJCF {str(path)!r}: no such file")
        try:
            fixed = base == "fixed"
            model = mujoco.MjModel.from_xml_path(str(path)) if fixed else free_floating_spec(path).compile()
        except ValueError as exc:  # MuJoCo's parse and compile errors, several lines
            reason = " ".join(str(exc).split())
            raise ModelError(f"MJCF {str(path)!r}: MuJoCo cannot load it: {reason}") from None
        _COMPILED[key] = model
    return copy.copy(model)


@dataclass(frozen=True)
class BaseIndices:
    """Where the free-floating base lives in MuJoCo's arrays."""

    qpos: np.ndarray  # qpos address of x, y, z, shape (3,)
    dof: np.ndarray  # dof address of x, y, z, shape (3,)
    body: int  # the servicer body (root of the servicer-arm subtree)

    @classmethod
    def from_model(cls, model: mujoco.MjModel) -> BaseIndices:
        ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in BASE_JOINTS]
        if min(ids) < 0:
            raise ModelError(f"model has no free-floating base: joints {list(BASE_JOINTS)} missing")
        return cls(
            model.jnt_qposadr[ids].copy(),
            model.jnt_dofadr[ids].copy(),
            mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, BASE_BODY),
        )


def system_mass(model: mujoco.MjModel, base: BaseIndices) -> float:
    """Mass of the servicer-arm system [kg]."""
    return float(model.body_subtreemass[base.body])


def com_jacobian(model: mujoco.MjModel, data: mujoco.MjData, base: BaseIndices) -> np.ndarray:
    """Jacobian (3, nv) of the servicer-arm system's centre of mass (positions in ``data``)."""
    jac = np.zeros((3, model.nv))
    mujoco.mj_jacSubtreeCom(model, data, jac, base.body)
    return jac


def linear_momentum(model: mujoco.MjModel, data: mujoco.MjData, base: BaseIndices) -> np.ndarray:
    """``p = M r_com_dot`` of the servicer-arm system [kg m/s], from the state in ``data``
    (after ``mj_forward``)."""
    return system_mass(model, base) * (com_jacobian(model, data, base) @ data.qvel)


def arm_momentum(model: mujoco.MjModel, data: mujoco.MjData, bodies) -> np.ndarray:
    """``sum_i m_i v_i`` of the given bodies' centres of mass [kg m/s] (after mj_forward)."""
    jac = np.zeros((3, model.nv))
    p = np.zeros(3)
    for b in bodies:
        mujoco.mj_jacBodyCom(model, data, jac, None, b)
        p += model.body_mass[b] * (jac @ data.qvel)
    return p


def zero_momentum_base_velocity(model: mujoco.MjModel, data: mujoco.MjData, base: BaseIndices) -> np.ndarray:
    """The base velocity [m/s] that makes ``p = 0`` for the other rates in ``data``.

    The slides translate every body of the system, so the centre of mass's Jacobian has
    ``J_b = I`` on them and ``r_com_dot = v_b + J_a qdot_a``: ``v_b = -J_a qdot_a``
    (``-H_bb^-1 H_ba qdot_a`` in mass-matrix form, ``H_bb = M I``). Needs ``mj_forward``."""
    qvel = data.qvel.copy()
    qvel[base.dof] = 0.0
    return -(com_jacobian(model, data, base) @ qvel)
