"""The compiled chain kinematics and dynamics (controllers.chain_jit) equal MuJoCo's.

Each test runs the kernels twice where numba is installed: compiled, and as the plain
Python of their source (``py_func``); without numba only the plain Python. MuJoCo is the
reference: ``mj_kinematics``, ``mj_jacSite``, ``mj_jacDot``, ``mj_jacBody``, ``mj_fullM``
and ``mj_rne``, to 1e-12 of each quantity's scale.
"""

import mujoco
import numpy as np
import pytest

from space_capture.controllers import chain_jit
from space_capture.controllers.generalized import FloatingOwnModel
from space_capture.controllers.kinematics import OwnModel, RowModels
from space_capture.errors import ControllerError

MODES = ["python", pytest.param("compiled", marks=pytest.mark.skipif(not chain_jit.ENABLED, reason="needs numba"))]
KERNELS = ("_dcm", "_cross", "_mat", "_axis_angle", "_joint_rates", "_forward", "_point_jacobian",
           "_point_jacobian_dot", "_tip_frame", "_dynamics", "_states", "_frames")  # fmt: skip

#: a chain beyond the shipped arm: a slide, a hinge off its body's origin, a body rotated in
#: its parent, an offset and tilted inertia, a hinge reference angle, and gravity
GENERAL = """
<mujoco>
  <compiler angle="radian"/>
  <option gravity="0.3 -0.2 -9.81"/>
  <worldbody>
    <body name="a" pos="0.1 0.2 0.3" quat="0.9 0.1 0.3 0.2">
      <joint name="s" type="slide" axis="0.3 0.4 1"/>
      <joint name="h0" type="hinge" axis="1 0 0" pos="0 0.1 0" ref="0.4"/>
      <inertial pos="0.05 0 0.02" quat="0.8 0.2 0.1 0.3" mass="3" diaginertia="0.5 0.3 0.2"/>
      <body name="b" pos="0.5 0 0.1" quat="0.7 0 0.7 0.1">
        <joint name="h1" type="hinge" axis="0 1 1" pos="0.05 0 0"/>
        <inertial pos="0.2 0.01 0" mass="1.5" diaginertia="0.1 0.2 0.15"/>
        <site name="tip" pos="0.4 0.05 -0.02"/>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


@pytest.fixture(params=MODES)
def kernels(request, monkeypatch):
    """The kernels: compiled, or their plain Python."""
    if request.param == "python":
        for name in KERNELS:
            f = getattr(chain_jit, name)
            monkeypatch.setattr(chain_jit, name, getattr(f, "py_func", f))
    return request.param


def _general():
    m = mujoco.MjModel.from_xml_string(GENERAL)
    dofs = [m.joint(n).dofadr[0] for n in ("h1", "s", "h0")]  # a paper order of its own
    return m, m.body("b").id, m.site("tip").id, np.array(dofs)


def _models():
    """(model, tip body, site, dofs in paper order) of the shipped arm and of GENERAL."""
    own = OwnModel(model_error=0.2, model_error_seed=3)  # perturbed masses and inertias
    return [(own.model, own.link2, own.idx.ee_site, own.idx.dof), _general()]


def _reference(m, tip, site, dofs, q, qd, qdd):
    """MuJoCo's values at one state, on the paper columns."""
    d = mujoco.MjData(m)
    qposadr = [m.jnt_qposadr[np.flatnonzero(m.jnt_dofadr == k)[0]] for k in dofs]
    d.qpos[qposadr], d.qvel[dofs] = q, qd
    mujoco.mj_forward(m, d)
    jac, jdot, jp, jr = (np.zeros((3, m.nv)) for _ in range(4))
    mujoco.mj_jacSite(m, d, jac, None, site)
    mujoco.mj_jacDot(m, d, jdot, None, d.site_xpos[site], tip)
    mujoco.mj_jacBody(m, d, jp, jr, tip)

    def rne(acc):  # M acc + C qdot - g (mj_rne with its acceleration term)
        d.qacc[:] = 0.0
        d.qacc[dofs] = acc
        out = np.zeros(m.nv)
        mujoco.mj_rne(m, d, 1, out)
        return out[dofs]

    bias = rne(np.zeros(len(dofs)))
    H = np.array([rne(e) - bias for e in np.eye(len(dofs))]).T  # column k: M e_k
    return {
        "ee": d.site_xpos[site].copy(),
        "J": jac[:, dofs],
        "Jdot": jdot[:, dofs],
        "origin": d.xpos[tip].copy(),
        "axis": d.xmat[tip][0::3].copy(),
        "jp": jp[:, dofs],
        "jr": jr[:, dofs],
        "H": H,
        "bias": bias,
        "tau": rne(qdd),
    }


def _consts(m, tip, site, dofs) -> tuple:
    chain = chain_jit.chain_of(m, tip, site, dofs)
    assert chain is not None
    return chain.constants(m)


def _states(rng, n, ncol):
    return rng.uniform(-3, 3, (n, ncol)), rng.uniform(-2, 2, (n, ncol)), rng.uniform(-2, 2, (n, ncol))


def _close(a, b, name):
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-12 * max(1.0, np.max(np.abs(b))), err_msg=name)


@pytest.mark.parametrize("which", [0, 1], ids=["arm", "general-chain"])
def test_states_equal_mujocos_kinematics_and_dynamics_row_by_row(kernels, which, rng):
    m, tip, site, dofs = _models()[which]
    q, qd, qdd = _states(rng, 6, len(dofs))
    ee, J, Jdot, origin, axis, jp, jr, H, bias = chain_jit.states(_consts(m, tip, site, dofs), q, qd)
    got = {"ee": ee, "J": J, "Jdot": Jdot, "origin": origin, "axis": axis, "jp": jp, "jr": jr, "H": H, "bias": bias}
    for i in range(len(q)):
        want = _reference(m, tip, site, dofs, q[i], qd[i], qdd[i])
        for key, value in got.items():
            _close(value[i], want[key], key)
        _close(H[i] @ qdd[i] + bias[i], want["tau"], "tau")


@pytest.mark.parametrize("which", [0, 1], ids=["arm", "general-chain"])
def test_frames_equal_mujocos_body_frames_and_jacobians(kernels, which, rng):
    m, tip, site, dofs = _models()[which]
    consts = _consts(m, tip, site, dofs)
    q = _states(rng, 9, len(dofs))[0]
    origin, axis, jp, jr = chain_jit.frames(consts, q)
    for i in range(len(q)):
        want = _reference(m, tip, site, dofs, q[i], np.zeros(len(dofs)), np.zeros(len(dofs)))
        for key, value in (("origin", origin), ("axis", axis), ("jp", jp), ("jr", jr)):
            _close(value[i], want[key], key)


def test_jacobian_rate_is_the_central_difference_of_the_jacobian(kernels, rng):
    m, tip, site, dofs = _general()
    consts = _consts(m, tip, site, dofs)
    q, qd, _ = _states(rng, 4, len(dofs))
    h = 1e-6
    Jdot = chain_jit.states(consts, q, qd)[2]
    fd = (chain_jit.states(consts, q + h * qd, qd)[1] - chain_jit.states(consts, q - h * qd, qd)[1]) / (2 * h)
    np.testing.assert_allclose(Jdot, fd, atol=1e-7 * np.max(np.abs(Jdot)))
    assert np.max(np.abs(Jdot)) > 0.1  # the check sees a moving chain


def test_mass_matrix_is_symmetric_and_positive_definite(kernels, rng):
    m, tip, site, dofs = _general()
    q, qd, _ = _states(rng, 5, len(dofs))
    H = chain_jit.states(_consts(m, tip, site, dofs), q, qd)[7]
    np.testing.assert_allclose(H, np.swapaxes(H, 1, 2), atol=1e-12)
    assert (np.linalg.eigvalsh(H) > 0).all()


def test_row_models_use_the_kernels_for_the_fixed_base_and_agree_with_mujoco(kernels, rng):
    own = OwnModel(model_error=0.2, model_error_seed=3)
    ref, new = RowModels(own, compiled=False), RowModels(own, compiled=True)
    assert ref._consts is None and new._consts is not None
    q, qd, qdd = _states(rng, 5, 5)
    a, b = ref.states(q, qd), new.states(q, qd)
    for key in ("ee", "J", "Jdot"):
        _close(getattr(b, key), getattr(a, key), key)
    for key in ("origin", "axis", "jp", "jr"):
        _close(getattr(b.link2, key), getattr(a.link2, key), key)
    _close(new.inverse_dynamics(qdd), ref.inverse_dynamics(qdd), "tau")
    _close(new.inverse_dynamics(qdd[:2]), ref.inverse_dynamics(qdd[:2]), "tau of the first rows")
    qs = np.concatenate([q + 0.01, q - 0.01])
    fa, fb = ref.link2_frames(qs), new.link2_frames(qs)
    for key in ("origin", "axis", "jp", "jr"):
        _close(getattr(fb, key), getattr(fa, key), key)


def test_models_outside_the_kernels_are_left_to_mujoco():
    own = OwnModel()
    m = own.model
    assert chain_jit.chain_of(m, own.link2, own.idx.ee_site, own.idx.dof) is not None
    assert chain_jit.chain_of(m, own.model.body("link1").id, own.idx.ee_site, own.idx.dof) is None  # site off the tip
    assert chain_jit.chain_of(m, own.link2, own.idx.ee_site, own.idx.dof[:4]) is None  # a chain dof not a paper one
    ball = mujoco.MjModel.from_xml_string(GENERAL.replace('type="hinge" axis="0 1 1"', 'type="ball"'))
    assert chain_jit.chain_of(ball, ball.body("b").id, ball.site("tip").id, [0, 1, 2]) is None
    floating = FloatingOwnModel()
    assert RowModels(floating, compiled=True)._consts is None  # the free-floating base: its own methods


TOOL = '<body name="tool" pos="0.4 0 0"><inertial pos="0 0 0" mass="0.5" diaginertia="0.01 0.01 0.01"/></body>'
PANEL = '<body name="panel" pos="0 0.3 0"><geom type="box" size="0.1 0.1 0.01"/></body>'


@pytest.mark.parametrize(
    "edit",
    [('<site name="tip"', TOOL + '<site name="tip"'), ('<body name="b"', PANEL + '<body name="b"')],
    ids=["welded-tool-on-the-tip", "massive-branch-on-the-chain"],
)
def test_a_chain_with_mass_off_it_is_left_to_mujoco(edit):
    # the kernels sum the chain's bodies only; mj_rne the whole tree
    m = mujoco.MjModel.from_xml_string(GENERAL.replace(*edit))
    assert (
        chain_jit.chain_of(m, m.body("b").id, m.site("tip").id, [m.joint(n).dofadr[0] for n in ("h1", "s", "h0")])
        is None
    )


def test_disabled_gravity_is_left_out_as_mj_rne_does(kernels, rng):
    m, tip, site, dofs = _general()
    m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_GRAVITY
    q, qd, qdd = _states(rng, 3, len(dofs))
    H, bias = chain_jit.states(_consts(m, tip, site, dofs), q, qd)[7:]
    for i in range(len(q)):
        _close(H[i] @ qdd[i] + bias[i], _reference(m, tip, site, dofs, q[i], qd[i], qdd[i])["tau"], "tau")


def test_row_models_read_the_model_as_it_is_at_each_step(kernels, rng):
    own = OwnModel()
    ref, new = RowModels(own, compiled=False), RowModels(own, compiled=True)
    own.model.body_mass[own.link2] *= 2.0  # edited after the rows were made
    q, qd, qdd = _states(rng, 3, 5)
    ref.states(q, qd), new.states(q, qd)
    _close(new.inverse_dynamics(qdd), ref.inverse_dynamics(qdd), "tau")


def test_rows_of_the_wrong_shape_are_refused_naming_it():
    consts = _consts(*_models()[0])
    with pytest.raises(ControllerError, match=r"\(4, 5\) and qdot of shape \(2, 5\)"):
        chain_jit.states(consts, np.zeros((4, 5)), np.zeros((2, 5)))
    with pytest.raises(ControllerError, match=r"rows of shape \(4, 3\)"):
        chain_jit.frames(consts, np.zeros((4, 3)))
    assert chain_jit.frames(consts, [[0.0] * 5])[0].shape == (1, 3)  # a list is rows too


@pytest.mark.parametrize("which", [0, 1], ids=["arm", "general-chain"])
def test_the_constants_reader_equals_the_numpy_gather_after_edits_and_copies(which):
    import copy
    import pickle

    m, tip, site, dofs = _models()[which]
    chain = chain_jit.chain_of(m, tip, site, dofs)
    assert chain is not None
    reader = chain_jit.ConstantsReader(chain, m)

    def same(r, model):
        for a, b in zip(r(), chain.constants(model), strict=True):
            np.testing.assert_array_equal(a, b)

    same(reader, m)
    m.body_mass[chain.bodies[-1]] *= 3.0
    m.body_quat[chain.bodies[0]] = [0.0, 1.0, 0.0, 0.0]
    m.jnt_axis[chain.joints[-1]] = [0.0, 1.0, 0.0]
    m.qpos0[m.jnt_qposadr[chain.joints[0]]] = 0.25
    m.site_pos[site] += 0.1
    m.opt.gravity[:] = [0.0, 0.0, -9.81]
    same(reader, m)
    m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_GRAVITY
    same(reader, m)
    assert not reader()[5].any()
    for twin in (pickle.loads(pickle.dumps(reader)), copy.deepcopy(reader)):
        twin.model.body_mass[chain.bodies[-1]] = 7.0  # the copy's model, not the original's
        same(twin, twin.model)
        assert twin()[0][-1, 14] == 7.0 and reader()[0][-1, 14] != 7.0


def test_row_models_read_a_replaced_own_model(kernels, rng):
    """``own.model`` replaced by an edited copy after the rows were made: the compiled rows
    read the new model, as MuJoCo's row by row do."""
    import copy

    own = OwnModel()
    ref, new = RowModels(own, compiled=False), RowModels(own, compiled=True)
    q, qd, qdd = _states(rng, 3, 5)
    new.states(q, qd)
    edited = copy.deepcopy(own.model)
    edited.body_mass[own.link2] *= 2.0
    own.model = edited
    ref.states(q, qd), new.states(q, qd)
    _close(new.inverse_dynamics(qdd), ref.inverse_dynamics(qdd), "tau")
