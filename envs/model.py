"""Load the MJCF model and read the paper's constants back from it by name.

The MJCF (``assets/space_capture.xml``) is the only place where a physical constant is
written down. This module maps the public MJCF names onto the paper's symbols and the
paper's coordinate order ``q_s = [phi, theta, psi, theta1, theta2]`` (eq. 9).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from space_capture.assets import MODEL_XML, SCENE_XML
from space_capture.errors import ModelError

#: Joints of the generalised coordinates, in the paper's order (eq. 9).
PAPER_JOINTS: tuple[str, ...] = (
    "servicer_roll",
    "servicer_pitch",
    "servicer_yaw",
    "arm_joint1",
    "arm_joint2",
)
#: Joints whose range is a physical constraint of the arm (eq. 35).
CONSTRAINED_JOINTS: tuple[str, ...] = ("arm_joint1", "arm_joint2")
TARGET_JOINT = "target_rotation"
BODIES: tuple[str, ...] = ("servicer", "link1", "link2", "target")
ARM_BODIES: tuple[str, ...] = ("link1", "link2")
END_EFFECTOR_SITE = "end_effector"
CAPTURE_SITE = "capture_point"
#: Geom group holding collision geometry (the ``collision`` default class).
COLLISION_GROUP = 3
N_Q = len(PAPER_JOINTS)


def load_model(scene: bool = True, path: str | Path | None = None, base: str = "fixed") -> mujoco.MjModel:
    """Compile the shipped MJCF (``scene.xml`` with lights and cameras, or the bare model);
    ``base="free-floating"`` adds the base's slides (:mod:`space_capture.envs.floating`)."""
    from space_capture.envs.floating import compile_model

    xml = Path(path) if path is not None else (SCENE_XML if scene else MODEL_XML)
    model = compile_model(xml, base)
    check_public_names(model)
    return model


def _id(model: mujoco.MjModel, objtype: mujoco.mjtObj, name: str) -> int:
    idx = mujoco.mj_name2id(model, objtype, name)
    if idx < 0:
        raise ModelError(f"MJCF model has no {objtype.name[6:].lower()} named {name!r}")
    return idx


def check_public_names(model: mujoco.MjModel) -> None:
    """Raise :class:`ModelError` if a public MJCF name is missing."""
    for name in (*PAPER_JOINTS, TARGET_JOINT):
        _id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
    for name in BODIES:
        _id(model, mujoco.mjtObj.mjOBJ_BODY, name)
    for name in (END_EFFECTOR_SITE, CAPTURE_SITE):
        _id(model, mujoco.mjtObj.mjOBJ_SITE, name)


@dataclass(frozen=True)
class Indices:
    """Index maps between MuJoCo's arrays and the paper's coordinate order."""

    qpos: np.ndarray  # qpos address of each paper coordinate, shape (5,)
    dof: np.ndarray  # dof address of each paper coordinate, shape (5,)
    actuator: np.ndarray  # actuator driving each paper coordinate, shape (5,)
    target_qpos: int  # first qpos address of the target's quaternion (w, x, y, z)
    target_dof: int  # first dof address of the target's body rates
    ee_site: int
    capture_site: int
    target_body: int
    arm_geoms: np.ndarray  # collision geoms of link1 and link2 (tool segment excluded)
    target_geoms: np.ndarray  # collision geoms of the target

    @classmethod
    def from_model(cls, model: mujoco.MjModel) -> Indices:
        joints = [_id(model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in PAPER_JOINTS]
        actuator = []
        for j in joints:
            hits = np.flatnonzero(
                (model.actuator_trntype == mujoco.mjtTrn.mjTRN_JOINT) & (model.actuator_trnid[:, 0] == j)
            )
            if len(hits) != 1:
                raise ModelError(f"joint {model.joint(j).name!r} needs exactly one motor")
            actuator.append(int(hits[0]))
        tj = _id(model, mujoco.mjtObj.mjOBJ_JOINT, TARGET_JOINT)
        arm_bodies = [_id(model, mujoco.mjtObj.mjOBJ_BODY, b) for b in ARM_BODIES]
        target_body = _id(model, mujoco.mjtObj.mjOBJ_BODY, "target")
        coll = model.geom_group == COLLISION_GROUP
        return cls(
            qpos=model.jnt_qposadr[joints].copy(),
            dof=model.jnt_dofadr[joints].copy(),
            actuator=np.asarray(actuator),
            target_qpos=int(model.jnt_qposadr[tj]),
            target_dof=int(model.jnt_dofadr[tj]),
            ee_site=_id(model, mujoco.mjtObj.mjOBJ_SITE, END_EFFECTOR_SITE),
            capture_site=_id(model, mujoco.mjtObj.mjOBJ_SITE, CAPTURE_SITE),
            target_body=target_body,
            arm_geoms=np.flatnonzero(coll & np.isin(model.geom_bodyid, arm_bodies)),
            target_geoms=np.flatnonzero(coll & (model.geom_bodyid == target_body)),
        )


@dataclass(frozen=True)
class PhysicalParameters:
    """Table 3 and eqs. 1-2, 21, 35 as read from the compiled model.

    Lengths in [m], masses in [kg], inertias in [kg m^2], angles in [rad].
    """

    rho: tuple[float, float, float, float]  # rho_0..rho_3 (Table 3)
    mass: tuple[float, float, float, float]  # m_0..m_3
    inertia: np.ndarray  # (4, 3) principal moments I_0..I_3
    target_position: np.ndarray  # r_T (Fig. 8)
    q_range: np.ndarray  # (5, 2) [min, max] of each paper coordinate (eq. 32, 35)

    @property
    def reach(self) -> float:
        """The arm's reach from the servicer centre, ``rho_0 + 2 rho_1 + 2 rho_2`` [m]."""
        rho0, rho1, rho2, _ = self.rho
        return rho0 + 2 * rho1 + 2 * rho2

    @classmethod
    def from_model(cls, model: mujoco.MjModel) -> PhysicalParameters:
        body = {b: _id(model, mujoco.mjtObj.mjOBJ_BODY, b) for b in BODIES}
        link1, link2 = body["link1"], body["link2"]
        rho0 = float(model.body_pos[link1][0])
        rho1 = float(model.body_ipos[link1][0])
        rho2 = float(model.body_ipos[link2][0])
        if not np.isclose(model.body_pos[link2][0], 2 * rho1):
            raise ModelError("joint 2 must sit at the tip of link 1 (2 rho_1, eq. 2)")
        ee = _id(model, mujoco.mjtObj.mjOBJ_SITE, END_EFFECTOR_SITE)
        if model.site_bodyid[ee] != link2 or not np.isclose(model.site_pos[ee][0], 2 * rho2):
            raise ModelError("the end_effector site must be the tip of link 2 (2 rho_2)")
        cap = _id(model, mujoco.mjtObj.mjOBJ_SITE, CAPTURE_SITE)
        rho3 = float(model.site_pos[cap][2])
        names = ("servicer", "link1", "link2", "target")
        m0, m1, m2, m3 = (float(model.body_mass[body[n]]) for n in names)
        joints = [_id(model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in PAPER_JOINTS]
        return cls(
            rho=(rho0, rho1, rho2, rho3),
            mass=(m0, m1, m2, m3),
            inertia=np.array([model.body_inertia[body[n]] for n in names]),
            target_position=model.body_pos[body["target"]].copy(),
            q_range=model.jnt_range[joints].copy(),
        )
