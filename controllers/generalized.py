"""The controller's model of the free-floating base: the Generalized Jacobian (beyond the paper).

On the free-floating base (:mod:`space_capture.envs.floating`) the servicer's centre
``r_b`` translates, unactuated; the actuated coordinates are the paper's
``q_a = [phi, theta, psi, theta1, theta2]`` (eq. 9). Partition the 8-DOF inertia matrix
(:class:`~space_capture.envs.paper_dynamics.FreeFloatingDynamics`) and the bias forces

``[[H_bb, H_ba], [H_ab, H_aa]] [rdd_b; qdd_a] + [c_b; c_a] = [0; tau]``    (eq. 10 + base)

with ``H_bb = M 1`` (``M`` the servicer-arm mass) and ``H_ba = M J_com,a``, ``J_com`` the
Jacobian of the system's centre of mass (``J_com,b = 1``: the slides move every body).

**Momentum.** The base rows are ``dp/dt = 0`` with ``p = H_bb v_b + H_ba qdot_a``. The
system starts at rest (``p = 0``), so ``v_b = -H_bb^-1 H_ba qdot_a = -J_com,a qdot_a``
and, integrated, the centre of mass ``r_com`` stays fixed: ``r_b(q_a) = r_com - c(q_a)``,
``c`` the centre of mass seen from the base.

**Generalized Jacobian** (Umetani & Yoshida 1989). Any point of the servicer or the arm
moves with ``xdot = J_b v_b + J_a qdot_a``, ``J_b = 1``, hence

``xdot = J* qdot_a``,  ``J* = J_a - J_b H_bb^-1 H_ba = J_a - J_com,a``,

and ``d/dt J* = Jdot_a - Jdot_com,a`` (``Jdot_com = sum_i m_i Jdot_i / M`` over the bodies'
centres). CLIK (eqs. 24-33) uses ``J*`` for the end-effector and for the critical points
of gamma_2; the positions it evaluates (also at ``q +- h qdot`` for ``lambda_dot``) put the
base at ``r_com - c(q_a)``. Rotations are not affected by the base's translation.

**Torques** by inverse dynamics on the full model with the base unactuated: the base rows
give ``rdd_b = -H_bb^-1 (H_ba qdd_a + c_b)``; substituted into the actuated rows,

``tau = H* qdd_a + c*``, ``H* = H_aa - H_ab H_bb^-1 H_ba``, ``c* = c_a - H_ab H_bb^-1 c_b``.

With ``f = RNE(qdd = [0, qdd_a])`` (so ``f_b = H_ba qdd_a + c_b``, ``f_a = H_aa qdd_a + c_a``)
and ``H_ab H_bb^-1 = J_com,a^T`` this is ``tau = f_a - J_com,a^T f_b``, one ``mj_rne`` call.
``H*`` is the Schur complement of a positive-definite matrix, hence positive definite:
the singularities of the free-floating arm are those of ``J*``, which depend on the masses,
the *dynamic singularities* of Papadopoulos & Dubowsky (1991); CLIK reports them as
:class:`DynamicSingularityError`.

``generalized=False`` is the ablation: the paper's fixed-base model (``J_e``, ``H_s``)
placed at the observed base position, blind to the base's motion.
"""

from __future__ import annotations

import mujoco
import numpy as np

from space_capture.controllers.clik import SingularJacobianError
from space_capture.controllers.kinematics import OwnModel
from space_capture.envs.floating import BASES, BaseIndices, check_base, system_mass
from space_capture.errors import ControllerError

#: ``jacobian=`` choices of the CLIK family on the free-floating base.
JACOBIANS = ("generalized", "fixed")


class DynamicSingularityError(SingularJacobianError):
    """The Generalized Jacobian ``J*`` of the free-floating arm is (near) singular."""


class FloatingOwnModel(OwnModel):
    """:class:`OwnModel` of the free-floating base (see the module docstring).

    Args:
        generalized: use the Generalized Jacobian and the reduced inverse dynamics
            (``True``), or the fixed-base Jacobian and inverse dynamics (the ablation).
        model_error, model_error_seed, mass_scale: as :class:`OwnModel`.
    """

    base = "free-floating"
    singular_error: type[SingularJacobianError] = DynamicSingularityError
    jacobian_name = "generalized Jacobian J* (dynamic singularity)"

    def __init__(self, model_error: float = 0.0, model_error_seed: int = 0, mass_scale=None, generalized: bool = True):
        super().__init__(model_error, model_error_seed, mass_scale)
        self.generalized = bool(generalized)
        if not self.generalized:
            self.jacobian_name = "fixed-base end-effector Jacobian"
            self.singular_error = SingularJacobianError
        self.bidx = BaseIndices.from_model(self.model)
        self.total_mass = system_mass(self.model, self.bidx)
        self.bodies = np.flatnonzero(self.model.body_rootid == self.bidx.body)
        self.com = np.zeros(3)  # the system's centre of mass in N [m], from observe()
        self.base_pos = np.zeros(3)  # the observed base position [m]
        self._jcom = np.zeros((3, self.model.nv))
        self._jcom_a = np.zeros((3, 5))
        self._jb = np.zeros((3, self.model.nv))
        self._base_acc = np.zeros(3)

    # -- state ------------------------------------------------------------------------------
    def observe(self, o) -> None:
        """Read the base position and locate the centre of mass ``r_com = r_b + c(q_a)``."""
        if o.base_pos is None:
            raise ControllerError(
                "a free-floating controller needs the free-floating observation "
                "(41 entries, base_pos and base_vel); make the env with "
                "base='free-floating'"
            )
        d, bq = self.data, self.bidx.qpos
        self.base_pos = np.array(o.base_pos, dtype=float)
        d.qpos[self.idx.qpos] = o.q
        d.qpos[bq] = self.base_pos
        mujoco.mj_kinematics(self.model, d)
        mujoco.mj_comPos(self.model, d)
        self.com = d.subtree_com[self.bidx.body].copy()

    def _place(self, q) -> None:
        d, bq = self.data, self.bidx.qpos
        d.qpos[self.idx.qpos] = q
        if self.generalized:  # r_b = r_com - c(q_a): first c(q_a) with the base at 0
            d.qpos[bq] = 0.0
            mujoco.mj_kinematics(self.model, d)
            mujoco.mj_comPos(self.model, d)
            d.qpos[bq] = self.com - d.subtree_com[self.bidx.body]
        else:
            d.qpos[bq] = self.base_pos
        mujoco.mj_kinematics(self.model, d)
        mujoco.mj_comPos(self.model, d)
        mujoco.mj_jacSubtreeCom(self.model, d, self._jcom, self.bidx.body)
        self._jcom_a = self._jcom[:, self.idx.dof].copy() if self.generalized else np.zeros((3, 5))

    def set_positions(self, q) -> None:
        """Write ``q_a`` and place the base where the momentum constraint puts it."""
        self._place(q)

    def set_state(self, q, qdot) -> None:
        """Write ``q_a``, ``qdot_a`` and the base's position and velocity (``v_b = -J_com,a
        qdot_a``; 0 for the fixed-base ablation)."""
        self._place(q)
        d = self.data
        d.qvel[self.idx.dof] = qdot
        d.qvel[self.bidx.dof] = -self._jcom_a @ np.asarray(qdot, dtype=float)
        mujoco.mj_comVel(self.model, d)

    # -- kinematics -------------------------------------------------------------------------
    def ee_jacobian(self) -> np.ndarray:
        """``J* = J_a - J_com,a`` (3, 5), or ``J_e`` for the ablation."""
        return super().ee_jacobian() - self._jcom_a

    def com_jacobian_dot(self) -> np.ndarray:
        """``d/dt J_com,a`` (3, 5): the mass-weighted ``mj_jacDot`` of the bodies' centres."""
        out = np.zeros((3, self.model.nv))
        for b in self.bodies:
            mujoco.mj_jacDot(self.model, self.data, self._jdot, None, self.data.xipos[b], int(b))
            out += self.model.body_mass[b] * self._jdot
        return out[:, self.idx.dof] / self.total_mass

    def ee_jacobian_dot(self) -> np.ndarray:
        """``d/dt J*`` (3, 5), or ``dJ_e/dt`` for the ablation."""
        jd = super().ee_jacobian_dot()
        return jd - self.com_jacobian_dot() if self.generalized else jd

    def link2_points(self, local_x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Positions and Generalized Jacobians ``J_a - J_com,a`` of points of link 2."""
        pos, jac = super().link2_points(local_x)
        return pos, jac - self._jcom_a[None]

    # -- dynamics ---------------------------------------------------------------------------
    def inverse_dynamics(self, qddot) -> np.ndarray:
        """``tau = H* qdd_a + c* = f_a - J_com,a^T f_b`` with ``f = RNE(0, qdd_a)`` [N m];
        the fixed-base ablation returns ``f_a = H_aa qdd_a + c_a`` (eq. 10)."""
        self._acc[:] = 0.0
        self._acc[self.idx.dof] = qddot
        self.data.qacc[:] = self._acc
        mujoco.mj_rne(self.model, self.data, 1, self._tau)
        f_a, f_b = self._tau[self.idx.dof], self._tau[self.bidx.dof]
        self._base_acc = -f_b / self.total_mass if self.generalized else np.zeros(3)
        return f_a - self._jcom_a.T @ f_b if self.generalized else f_a.copy()

    @property
    def base_acceleration(self) -> np.ndarray:
        """``rdd_b = -H_bb^-1 (H_ba qdd_a + c_b)`` [m/s^2] of the last :meth:`inverse_dynamics`."""
        return self._base_acc.copy()


def check_model_choice(base: str, jacobian: str) -> None:
    """``base`` a base and ``jacobian`` one of :data:`JACOBIANS`, else one line naming it."""
    check_base(base, "controller base")
    if jacobian not in JACOBIANS:
        raise ControllerError(f"jacobian={jacobian!r}: choose one of {list(JACOBIANS)}")


def make_own_model(base: str = "fixed", jacobian: str = "generalized", **kwargs) -> OwnModel:
    """The controller's model for a base: :class:`OwnModel` (fixed, the paper) or
    :class:`FloatingOwnModel` with the Generalized (``jacobian="generalized"``) or the
    fixed-base Jacobian (``"fixed"``, the ablation)."""
    check_model_choice(base, jacobian)
    if base == "fixed":
        return OwnModel(**kwargs)
    return FloatingOwnModel(generalized=jacobian == "generalized", **kwargs)


__all__ = ["BASES", "JACOBIANS", "DynamicSingularityError", "FloatingOwnModel", "check_model_choice", "make_own_model"]
