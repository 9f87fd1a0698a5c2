"""Optional numba kernels of the own model's kinematics and inverse dynamics (issue 8, item 5).

:class:`~space_capture.controllers.kinematics.RowModels` asks MuJoCo, row after row, for
the end-effector's position, ``J_e`` and ``dJ_e/dt`` (eqs. 23-24), link 2's frame and body
Jacobians at ``q`` and at ``q +- h qdot``, and ``tau = H qdd + C qdot`` (eq. 10 without d)
by ``mj_rne``. For a serial chain of hinge and slide joints (the servicer's three attitude
hinges and the two arm joints of the fixed-base model), these kernels compute the same
quantities for every row in one compiled loop, from the model's own constants (read from
the ``MjModel`` at each control step, by :meth:`RowModels.states`):

* forward kinematics as ``mj_kinematics`` composes it: each body at ``body_pos``,
  ``body_quat`` in its parent, then each joint's rotation about its anchor (a hinge by
  ``q - qpos0`` about ``jnt_axis`` through ``jnt_pos``) or its translation (a slide);
* point Jacobians, column j ``a_j x (p - x_j)`` and ``a_j`` for a hinge with world axis
  ``a_j`` through ``x_j`` (``a_j`` and 0 for a slide), and their time derivatives, column
  j ``(w_j x a_j) x (p - x_j) + a_j x (pdot - xdot_j)``, ``w_j`` the angular velocity of
  the frame that carries joint j's axis (``mj_jacDot``);
* eq. 10's ``H(q)`` and ``C(q, qdot) qdot`` as sums over the bodies at their centres of
  mass, ``Jp^T m Jp + Jr^T I Jr`` and ``Jp^T m (dJp/dt qdot - g) + Jr^T (I dJr/dt qdot +
  w x I w)``, so that ``tau = H qdd + C qdot`` is what ``mj_rne`` evaluates by recursive
  Newton-Euler (neither has armature).

MuJoCo stays the reference: the tests compare every output with its functions to 1e-12,
compiled and as plain Python. :func:`chain_of` returns None for a model these kernels do
not cover (then MuJoCo is used): a joint that is neither hinge nor slide on the chain, a
dof of the chain that is not a paper coordinate or a paper coordinate off it, an
end-effector site off the tip body, or mass in the chain's tree off the chain (a welded
tool, a branch: the kernels sum the chain's bodies, ``mj_rne`` the whole tree).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from space_capture.errors import ControllerError
from space_capture.jit import _c, jit, numba
from space_capture.jit import cross as _cross

#: whether the kernels are the compiled ones (and :class:`RowModels` uses them)
ENABLED = numba is not None

_HINGE, _SLIDE = int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)


@dataclass(frozen=True)
class Chain:
    """Which bodies and joints of an ``MjModel`` make the serial chain from the world to
    the tip body (ids, root first), and the paper column of each joint's dof."""

    bodies: np.ndarray  # (nb,) body ids, root first
    joints: np.ndarray  # (nj,) joint ids, in the order MuJoCo applies them
    body_end: np.ndarray  # (nb,) the number of the chain's joints up to and including each body
    cols: np.ndarray  # (nj,) each joint's column among the paper coordinates
    site: int  # the end-effector site, on the tip body

    def constants(self, model: mujoco.MjModel) -> tuple:
        """The model's values the kernels read: ``(bodies, body_end, jtype, joints, cols,
        gravity, site_pos)``, ``bodies`` (nb, 18) each body's ``pos``, ``quat``, ``ipos``,
        ``iquat``, mass and principal inertia, ``joints`` (nj, 7) each joint's ``pos``,
        ``axis`` and ``qpos0``."""
        b, j = self.bodies, self.joints
        bodies = np.concatenate(
            [model.body_pos[b], model.body_quat[b], model.body_ipos[b], model.body_iquat[b],
             model.body_mass[b, None], model.body_inertia[b]], axis=1)  # fmt: skip
        joints = np.concatenate([model.jnt_pos[j], model.jnt_axis[j], model.qpos0[model.jnt_qposadr[j], None]], axis=1)
        jtype = model.jnt_type[j].astype(np.int64)
        gravity = np.array(model.opt.gravity, dtype=np.float64)
        if model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_GRAVITY:
            gravity[:] = 0.0  # as mj_rne leaves it out
        return bodies, self.body_end, jtype, joints, self.cols, gravity, np.array(model.site_pos[self.site])


class ConstantsReader:
    """:meth:`Chain.constants` of ``model`` at each call, re-read from the model's arrays
    (an edit is honoured) into buffers made once, by a compiled gather where numba is on:
    the numpy gather's dozen small copies cost a tenth of a single row's control step. The
    arrays it returns are overwritten by its next call. Its copies (pickle, deepcopy) read
    the copy's model."""

    def __init__(self, chain: Chain, model: mujoco.MjModel):
        self.chain, self.model = chain, model
        self._bodies, self._joints = np.empty((len(chain.bodies), 18)), np.empty((len(chain.joints), 7))
        self._jtype = model.jnt_type[chain.joints].astype(np.int64)  # a joint's type cannot change
        self._gravity = np.empty(3)
        self._sources()

    def _sources(self) -> None:
        m = self.model
        # views of the model's own arrays, fetched once
        self._src = (m.body_pos, m.body_quat, m.body_ipos, m.body_iquat, m.body_mass, m.body_inertia, m.jnt_pos,
                     m.jnt_axis, m.qpos0, m.jnt_qposadr)  # fmt: skip
        self._site_pos, self._opt = m.site_pos[self.chain.site], m.opt

    def __getstate__(self) -> dict:
        return {k: v for k, v in self.__dict__.items() if k not in ("_src", "_site_pos", "_opt")}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._sources()

    def __call__(self) -> tuple:
        c, opt = self.chain, self._opt
        _gather(*self._src, c.bodies, c.joints, self._bodies, self._joints)
        self._gravity[:] = 0.0 if opt.disableflags & mujoco.mjtDisableBit.mjDSBL_GRAVITY else opt.gravity
        return self._bodies, c.body_end, self._jtype, self._joints, c.cols, self._gravity, self._site_pos.copy()


def _gather(body_pos, body_quat, body_ipos, body_iquat, body_mass, body_inertia, jnt_pos, jnt_axis, qpos0, qposadr,
            b, j, bodies, joints):  # fmt: skip
    """:meth:`Chain.constants`' ``bodies`` (nb, 18) and ``joints`` (nj, 7) of the chain's
    bodies ``b`` and joints ``j``, from the model's arrays."""
    for k in range(b.shape[0]):
        i = b[k]
        for c in range(3):
            bodies[k, c] = body_pos[i, c]
            bodies[k, 7 + c] = body_ipos[i, c]
            bodies[k, 15 + c] = body_inertia[i, c]
        for c in range(4):
            bodies[k, 3 + c] = body_quat[i, c]
            bodies[k, 10 + c] = body_iquat[i, c]
        bodies[k, 14] = body_mass[i]
    for k in range(j.shape[0]):
        i = j[k]
        for c in range(3):
            joints[k, c] = jnt_pos[i, c]
            joints[k, 3 + c] = jnt_axis[i, c]
        joints[k, 6] = qpos0[qposadr[i]]


def chain_of(model: mujoco.MjModel, tip: int, site: int, dofs) -> Chain | None:
    """The :class:`Chain` from the world to body ``tip`` whose dofs are the paper
    coordinates ``dofs`` (MuJoCo dof ids in paper order), or None where the kernels do not
    cover the model."""
    if model.site_bodyid[site] != tip:
        return None
    path = []
    b = int(tip)
    while b != 0:
        path.append(b)
        b = int(model.body_parentid[b])
    bodies = np.array(path[::-1], dtype=np.int64)
    joints, ends, cols = [], [], []
    paper = {int(d): c for c, d in enumerate(dofs)}
    for body in bodies:
        for j in range(model.body_jntadr[body], model.body_jntadr[body] + model.body_jntnum[body]):
            if model.jnt_type[j] not in (_HINGE, _SLIDE) or int(model.jnt_dofadr[j]) not in paper:
                return None
            joints.append(j)
            cols.append(paper[int(model.jnt_dofadr[j])])
        ends.append(len(joints))
    if sorted(cols) != list(range(len(paper))):
        return None
    # every other body that moves with the chain must be massless: the kernels sum the
    # chain's bodies only, mj_rne the whole tree (a welded tool, a panel on a branch)
    tree = np.flatnonzero(model.body_rootid == bodies[0])
    others = np.setdiff1d(tree, bodies)
    if np.any(model.body_mass[others] > 0) or np.any(model.body_inertia[others] > 0):
        return None
    as_int = lambda x: np.array(x, dtype=np.int64)  # noqa: E731
    return Chain(bodies, as_int(joints), as_int(ends), as_int(cols), int(site))


# -- per-row building blocks (compiled with the kernels) ------------------------------------


def _dcm(quat, R):
    """``R`` (3, 3) of the quaternion (w, x, y, z), normalised first:
    ``C = (w^2 - v.v) I + 2 v v^T + 2 w [v]x``."""
    s = math.sqrt(quat[0] * quat[0] + quat[1] * quat[1] + quat[2] * quat[2] + quat[3] * quat[3])
    w, x, y, z = quat[0] / s, quat[1] / s, quat[2] / s, quat[3] / s
    c = w * w - (x * x + y * y + z * z)
    R[0, 0], R[0, 1], R[0, 2] = 2.0 * x * x + c, 2.0 * x * y - 2.0 * w * z, 2.0 * x * z + 2.0 * w * y
    R[1, 0], R[1, 1], R[1, 2] = 2.0 * y * x + 2.0 * w * z, 2.0 * y * y + c, 2.0 * y * z - 2.0 * w * x
    R[2, 0], R[2, 1], R[2, 2] = 2.0 * z * x - 2.0 * w * y, 2.0 * z * y + 2.0 * w * x, 2.0 * z * z + c


def _mat(A, B, out):
    """``out = A B`` for small matrices (``A.T`` or ``B.T`` for a transposed factor)."""
    for r in range(A.shape[0]):
        for c in range(B.shape[1]):
            acc = 0.0
            for k in range(A.shape[1]):
                acc += A[r, k] * B[k, c]
            out[r, c] = acc


def _axis_angle(u, angle, R):
    """The rotation by ``angle`` [rad] about the unit axis ``u``."""
    c, s = math.cos(angle), math.sin(angle)
    t = 1.0 - c
    R[0, 0], R[0, 1], R[0, 2] = c + t * u[0] * u[0], t * u[0] * u[1] - s * u[2], t * u[0] * u[2] + s * u[1]
    R[1, 0], R[1, 1], R[1, 2] = t * u[1] * u[0] + s * u[2], c + t * u[1] * u[1], t * u[1] * u[2] - s * u[0]
    R[2, 0], R[2, 1], R[2, 2] = t * u[2] * u[0] - s * u[1], t * u[2] * u[1] + s * u[0], c + t * u[2] * u[2]


def _forward(bodies, body_end, jtype, joints, cols, q, xpos, xmat, anchor, axis, M, v):
    """Row ``q``'s body frames ``xpos`` (nb, 3), ``xmat`` (nb, 3, 3) and each joint's world
    anchor and axis (nj, 3), composed as ``mj_kinematics`` does (``M`` (3, 3, 3) and ``v``
    (2, 3) are scratch)."""
    jpos, jaxis, jref = joints[:, 0:3], joints[:, 3:6], joints[:, 6]
    R, Rb, tmp = M[0], M[1], M[2]
    pos, off = v[0], v[1]
    pos[:] = 0.0
    R[:, :] = 0.0
    R[0, 0], R[1, 1], R[2, 2] = 1.0, 1.0, 1.0
    j = 0
    for k in range(bodies.shape[0]):
        for r in range(3):
            pos[r] += R[r, 0] * bodies[k, 0] + R[r, 1] * bodies[k, 1] + R[r, 2] * bodies[k, 2]
        _dcm(bodies[k, 3:7], Rb)
        _mat(R, Rb, tmp)
        R[:, :] = tmp
        while j < body_end[k]:
            u = jaxis[j]
            for r in range(3):
                anchor[j, r] = pos[r] + R[r, 0] * jpos[j, 0] + R[r, 1] * jpos[j, 1] + R[r, 2] * jpos[j, 2]
                axis[j, r] = R[r, 0] * u[0] + R[r, 1] * u[1] + R[r, 2] * u[2]
            x = q[cols[j]] - jref[j]
            if jtype[j] == _HINGE:
                _axis_angle(u, x, Rb)
                _mat(R, Rb, tmp)
                R[:, :] = tmp
                for r in range(3):  # the anchor stays where it is
                    off[r] = R[r, 0] * jpos[j, 0] + R[r, 1] * jpos[j, 1] + R[r, 2] * jpos[j, 2]
                for r in range(3):
                    pos[r] = anchor[j, r] - off[r]
            else:
                for r in range(3):
                    pos[r] += axis[j, r] * x
            j += 1
        xpos[k] = pos
        xmat[k] = R


def _joint_rates(jtype, cols, anchor, axis, qdot, wa, xdot, t):
    """Per joint j: ``w_j x a_j`` (its axis' rate, ``w_j`` the angular velocity of the frame
    that carries it) and its anchor's velocity ``xdot_j``, from the joints before it."""
    w = t[0]
    w[:] = 0.0
    for j in range(jtype.shape[0]):
        for i in range(3):
            xdot[j, i] = 0.0
        for k in range(j):
            if jtype[k] == _HINGE:
                for i in range(3):
                    t[1, i] = anchor[j, i] - anchor[k, i]
                _cross(axis[k], t[1], t[2])
                for i in range(3):
                    xdot[j, i] += t[2, i] * qdot[cols[k]]
            else:
                for i in range(3):
                    xdot[j, i] += axis[k, i] * qdot[cols[k]]
        if jtype[j] == _HINGE:
            for i in range(3):
                w[i] += axis[j, i] * qdot[cols[j]]  # its own turn leaves its axis where it is
        _cross(w, axis[j], wa[j])


def _point_jacobian(p, nj, jtype, cols, anchor, axis, Jp, Jr, t):
    """``Jp``, ``Jr`` (3, ncol) of the point ``p`` moving with the frame after joint
    ``nj - 1`` (the columns of the joints past it are 0)."""
    Jp[:, :] = 0.0
    Jr[:, :] = 0.0
    for j in range(nj):
        c = cols[j]
        if jtype[j] == _HINGE:
            for i in range(3):
                t[0, i] = p[i] - anchor[j, i]
            _cross(axis[j], t[0], t[1])
            for i in range(3):
                Jp[i, c] = t[1, i]
                Jr[i, c] = axis[j, i]
        else:
            for i in range(3):
                Jp[i, c] = axis[j, i]


def _point_jacobian_dot(p, nj, jtype, cols, anchor, axis, wa, xdot, qdot, Jp, Jpdot, Jrdot, t):
    """``dJp/dt``, ``dJr/dt`` (3, ncol) of that point, given its ``Jp`` (``mj_jacDot``):
    column j ``(w_j x a_j) x (p - x_j) + a_j x (pdot - xdot_j)`` for a hinge."""
    Jpdot[:, :] = 0.0
    Jrdot[:, :] = 0.0
    pdot = t[0]
    for i in range(3):
        pdot[i] = 0.0
        for c in range(Jp.shape[1]):
            pdot[i] += Jp[i, c] * qdot[c]
    for j in range(nj):
        c = cols[j]
        if jtype[j] == _HINGE:
            for i in range(3):
                t[1, i] = p[i] - anchor[j, i]
                t[2, i] = pdot[i] - xdot[j, i]
            _cross(wa[j], t[1], t[3])
            _cross(axis[j], t[2], t[4])
            for i in range(3):
                Jpdot[i, c] = t[3, i] + t[4, i]
                Jrdot[i, c] = wa[j, i]
        else:
            for i in range(3):
                Jpdot[i, c] = wa[j, i]


def _dynamics(bodies, body_end, jtype, cols, gravity, xpos, xmat, anchor, axis, wa, xdot, qdot, H, bias, w):
    """One row's ``H(q)`` (ncol, ncol) and ``C(q, qdot) qdot - g`` terms (ncol,) of eq. 10,
    summed over the bodies at their centres of mass: ``Jp^T m Jp + Jr^T I Jr`` and
    ``Jp^T m (dJp/dt qdot - g) + Jr^T (I dJr/dt qdot + w x I w)``. ``bodies`` (nb, 18) holds
    each body's ``ipos``, ``iquat``, mass and principal inertia from column 7; ``w`` is
    scratch."""
    ncol = qdot.shape[0]
    Jp, Jr, Jpdot, Jrdot, Ri, Rc, In, t, b = w  # In: the body's inertia about its centre, in the world
    H[:, :] = 0.0
    bias[:] = 0.0
    for k in range(bodies.shape[0]):
        mass = bodies[k, 14]
        if mass == 0.0 and bodies[k, 15] == 0.0 and bodies[k, 16] == 0.0 and bodies[k, 17] == 0.0:
            continue
        _dcm(bodies[k, 10:14], Ri)
        _mat(xmat[k], Ri, Rc)  # the principal axes in the world
        com = b[0]
        for r in range(3):
            com[r] = xpos[k, r] + xmat[k, r, 0] * bodies[k, 7] + xmat[k, r, 1] * bodies[k, 8]
            com[r] += xmat[k, r, 2] * bodies[k, 9]
        for r in range(3):
            for s in range(3):
                In[r, s] = (
                    Rc[r, 0] * bodies[k, 15] * Rc[s, 0]
                    + Rc[r, 1] * bodies[k, 16] * Rc[s, 1]
                    + Rc[r, 2] * bodies[k, 17] * Rc[s, 2]
                )
        ne = body_end[k]
        _point_jacobian(com, ne, jtype, cols, anchor, axis, Jp, Jr, t)
        _point_jacobian_dot(com, ne, jtype, cols, anchor, axis, wa, xdot, qdot, Jp, Jpdot, Jrdot, t)
        a, al, om, Iw, f, m_, IJ = b[1], b[2], b[3], b[4], b[5], b[6], b[7]
        for r in range(3):
            a[r], al[r], om[r] = 0.0, 0.0, 0.0
            for c in range(ncol):
                a[r] += Jpdot[r, c] * qdot[c]
                al[r] += Jrdot[r, c] * qdot[c]
                om[r] += Jr[r, c] * qdot[c]
        for r in range(3):
            Iw[r] = In[r, 0] * om[0] + In[r, 1] * om[1] + In[r, 2] * om[2]
        _cross(om, Iw, IJ)
        for r in range(3):
            f[r] = mass * (a[r] - gravity[r])
            m_[r] = In[r, 0] * al[0] + In[r, 1] * al[1] + In[r, 2] * al[2] + IJ[r]
        for c in range(ncol):
            bias[c] += Jp[0, c] * f[0] + Jp[1, c] * f[1] + Jp[2, c] * f[2]
            bias[c] += Jr[0, c] * m_[0] + Jr[1, c] * m_[1] + Jr[2, c] * m_[2]
            for r in range(3):  # I Jr, column c
                IJ[r] = In[r, 0] * Jr[0, c] + In[r, 1] * Jr[1, c] + In[r, 2] * Jr[2, c]
            for e in range(ncol):
                H[e, c] += mass * (Jp[0, e] * Jp[0, c] + Jp[1, e] * Jp[1, c] + Jp[2, e] * Jp[2, c])
                H[e, c] += Jr[0, e] * IJ[0] + Jr[1, e] * IJ[1] + Jr[2, e] * IJ[2]


def _tip_frame(xpos, xmat, jtype, cols, anchor, axis, origin, laxis, jp, jr, t):
    """One row's tip body (the last of ``xpos``, ``xmat``): its origin, x axis and body
    Jacobians (``mj_jacBody``)."""
    tip = xpos.shape[0] - 1
    for r in range(3):
        origin[r] = xpos[tip, r]
        laxis[r] = xmat[tip, r, 0]
    _point_jacobian(origin, jtype.shape[0], jtype, cols, anchor, axis, jp, jr, t)


def _states(
    bodies, body_end, jtype, joints, cols, gravity, site_pos, q, qdot, ee, J, Jdot, origin, laxis, jp, jr, H, bias
):
    """:meth:`RowModels.states` of n rows: the end-effector site's position, ``J_e`` and
    ``dJ_e/dt``, the tip body's origin, x axis and body Jacobians, and eq. 10's ``H`` and
    ``C qdot`` (``bodies`` (nb, 18): ``pos``, ``quat``, ``ipos``, ``iquat``, mass, inertia;
    ``joints`` (nj, 7): ``pos``, ``axis``, ``qpos0``)."""
    nb, nj, ncol = bodies.shape[0], jtype.shape[0], q.shape[1]
    xpos, xmat, M, t = np.empty((nb, 3)), np.empty((nb, 3, 3)), np.empty((3, 3, 3)), np.empty((5, 3))
    anchor, axis, wa, xdot = np.empty((nj, 3)), np.empty((nj, 3)), np.empty((nj, 3)), np.empty((nj, 3))
    Jr, Jrdot = np.empty((3, ncol)), np.empty((3, ncol))
    w = (
        np.empty((3, ncol)),
        np.empty((3, ncol)),
        np.empty((3, ncol)),
        np.empty((3, ncol)),
        np.empty((3, 3)),
        np.empty((3, 3)),
        np.empty((3, 3)),
        t,
        np.empty((8, 3)),
    )
    tip = nb - 1
    for i in range(q.shape[0]):
        _forward(bodies, body_end, jtype, joints, cols, q[i], xpos, xmat, anchor, axis, M, t)
        for r in range(3):
            ee[i, r] = xpos[tip, r] + xmat[tip, r, 0] * site_pos[0] + xmat[tip, r, 1] * site_pos[1]
            ee[i, r] += xmat[tip, r, 2] * site_pos[2]
        _tip_frame(xpos, xmat, jtype, cols, anchor, axis, origin[i], laxis[i], jp[i], jr[i], t)
        _joint_rates(jtype, cols, anchor, axis, qdot[i], wa, xdot, t)
        _point_jacobian(ee[i], nj, jtype, cols, anchor, axis, J[i], Jr, t)
        _point_jacobian_dot(ee[i], nj, jtype, cols, anchor, axis, wa, xdot, qdot[i], J[i], Jdot[i], Jrdot, t)
        _dynamics(bodies, body_end, jtype, cols, gravity, xpos, xmat, anchor, axis, wa, xdot, qdot[i], H[i], bias[i], w)


def _frames(bodies, body_end, jtype, joints, cols, q, origin, laxis, jp, jr):
    """The tip body's origin, x axis and body Jacobians at n configurations."""
    nb, nj = bodies.shape[0], jtype.shape[0]
    xpos, xmat, M, t = np.empty((nb, 3)), np.empty((nb, 3, 3)), np.empty((3, 3, 3)), np.empty((5, 3))
    anchor, axis = np.empty((nj, 3)), np.empty((nj, 3))
    for i in range(q.shape[0]):
        _forward(bodies, body_end, jtype, joints, cols, q[i], xpos, xmat, anchor, axis, M, t)
        _tip_frame(xpos, xmat, jtype, cols, anchor, axis, origin[i], laxis[i], jp[i], jr[i], t)


if numba is not None:  # ENABLED

    def _jit(fn):
        return jit(fn, error_model="numpy")  # IEEE results (inf, NaN), as numpy's, not ZeroDivisionError

    _dcm = _jit(_dcm)
    _mat, _axis_angle, _joint_rates = _jit(_mat), _jit(_axis_angle), _jit(_joint_rates)
    _forward, _point_jacobian, _point_jacobian_dot = _jit(_forward), _jit(_point_jacobian), _jit(_point_jacobian_dot)
    _tip_frame, _dynamics, _states, _frames = _jit(_tip_frame), _jit(_dynamics), _jit(_states), _jit(_frames)
    _gather = _jit(_gather)


def _rows(x, consts: tuple) -> np.ndarray:
    """``x`` as rows (n, ncol) of the chain's paper coordinates (C-contiguous float64), or a
    :class:`ControllerError` naming its shape (the kernels would read past its end)."""
    x = _c(np.asarray(x, dtype=np.float64))
    ncol = len(consts[4])
    if x.ndim != 2 or x.shape[1] != ncol:
        raise ControllerError(f"chain kernels: rows of shape {x.shape}, expected (n, {ncol})")
    return x


def states(consts: tuple, q, qdot) -> tuple:
    """``(ee, J, Jdot, origin, axis, jp, jr, H, bias)`` of n rows (n, 5) of ``q``, ``qdot``
    (``H`` (n, 5, 5), ``bias`` (n, 5): ``tau = H qdd + bias``); ``consts`` is
    :meth:`Chain.constants` of the model."""
    q, qdot = _rows(q, consts), _rows(qdot, consts)
    if qdot.shape != q.shape:
        raise ControllerError(f"chain states: q of shape {q.shape} and qdot of shape {qdot.shape} differ")
    n, ncol = q.shape
    ee, origin, laxis = np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 3))
    J, Jdot, jp, jr = np.empty((n, 3, ncol)), np.empty((n, 3, ncol)), np.empty((n, 3, ncol)), np.empty((n, 3, ncol))
    H, bias = np.empty((n, ncol, ncol)), np.empty((n, ncol))
    bodies, body_end, jtype, joints, cols, gravity, site_pos = consts
    _states(bodies, body_end, jtype, joints, cols, gravity, site_pos, q, qdot, ee, J, Jdot, origin, laxis,
            jp, jr, H, bias)  # fmt: skip
    return ee, J, Jdot, origin, laxis, jp, jr, H, bias


def frames(consts: tuple, q) -> tuple:
    """``(origin, axis, jp, jr)`` of the tip body at the m configurations ``q`` (m, 5)."""
    q = _rows(q, consts)
    n, ncol = q.shape
    origin, laxis = np.empty((n, 3)), np.empty((n, 3))
    jp, jr = np.empty((n, 3, ncol)), np.empty((n, 3, ncol))
    bodies, body_end, jtype, joints, cols = consts[:5]
    _frames(bodies, body_end, jtype, joints, cols, q, origin, laxis, jp, jr)
    return origin, laxis, jp, jr
