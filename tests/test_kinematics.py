"""The controller's own model: Jacobians match finite differences, inverse dynamics eq. 10."""

import numpy as np
import pytest
from conftest import one_line_error

from space_capture.controllers.kinematics import OwnModel
from space_capture.envs.paper_dynamics import PaperDynamics
from space_capture.errors import ControllerError


def _state(rng):
    q = np.array(
        [rng.uniform(-3, 3), rng.uniform(-1.3, 1.3), rng.uniform(-3, 3), rng.uniform(-1.5, 1.5), rng.uniform(-3, 3)]
    )
    return q, rng.normal(scale=0.5, size=5)


def test_end_effector_jacobian_matches_finite_differences(rng):
    own = OwnModel()
    for _ in range(10):
        q, qd = _state(rng)
        own.set_state(q, qd)
        J = own.ee_jacobian()
        fd = np.zeros((3, 5))
        for i in range(5):
            dq = np.zeros(5)
            dq[i] = 1e-6
            own.set_positions(q + dq)
            xp = own.ee_position()
            own.set_positions(q - dq)
            fd[:, i] = (xp - own.ee_position()) / 2e-6
        np.testing.assert_allclose(J, fd, atol=1e-8)


def test_jacobian_rate_matches_finite_difference_along_the_motion(rng):
    own = OwnModel()
    h = 1e-6
    for _ in range(10):
        q, qd = _state(rng)
        own.set_state(q, qd)
        Jdot = own.ee_jacobian_dot()
        own.set_state(q + h * qd, qd)
        Jp = own.ee_jacobian()
        own.set_state(q - h * qd, qd)
        np.testing.assert_allclose(Jdot, (Jp - own.ee_jacobian()) / (2 * h), atol=1e-7)


def test_link2_point_jacobians_match_finite_differences(rng):
    own = OwnModel()
    x = np.array([0.25, 0.5, 0.75])
    q, _qd = _state(rng)
    own.set_positions(q)
    _pts, jac = own.link2_points(x)
    for i in range(5):
        dq = np.zeros(5)
        dq[i] = 1e-6
        own.set_positions(q + dq)
        pp, _ = own.link2_points(x)
        own.set_positions(q - dq)
        pm, _ = own.link2_points(x)
        np.testing.assert_allclose(jac[:, :, i], (pp - pm) / 2e-6, atol=1e-8)


def test_inverse_dynamics_is_h_qdd_plus_c_qdot(rng):
    own = OwnModel()
    ref = PaperDynamics(own.params)
    for _ in range(10):
        q, qd = _state(rng)
        qdd = rng.normal(size=5)
        own.set_state(q, qd)
        tau = own.inverse_dynamics(qdd)
        expected = ref.mass_matrix(q) @ qdd + ref.bias(q, qd)
        np.testing.assert_allclose(tau, expected, rtol=1e-9, atol=1e-9)


def test_model_error_really_changes_the_torques(rng):
    exact, wrong = OwnModel(), OwnModel(model_error=0.2, model_error_seed=3)
    assert wrong.mass_scale != (1.0, 1.0, 1.0)
    q, qd = _state(rng)
    for own in (exact, wrong):
        own.set_state(q, qd)
    qdd = rng.normal(size=5)
    assert np.abs(exact.inverse_dynamics(qdd) - wrong.inverse_dynamics(qdd)).max() > 1e-2


def test_bad_model_error_is_rejected():
    with pytest.raises(ControllerError, match="model_error"):
        OwnModel(model_error=-0.1)
    with pytest.raises(ControllerError, match="mass_scale"):
        OwnModel(mass_scale=(1.0, -1.0, 1.0))


@pytest.mark.parametrize(
    "scale", [5, float("nan"), "abc", (1.0, 1.0), [1.0, 1.0, 1e300], [True, 1.0, 1.0], [1.0, [1.0], 1.0], {"a": 1}]
)
def test_mass_scales_that_are_not_three_factors_in_range_are_controller_errors_naming_them(scale):
    message = one_line_error(lambda: OwnModel(mass_scale=scale), ControllerError)
    assert message.startswith("mass_scale=") and "3 factors in [0.001, 1000]" in message


@pytest.mark.parametrize("scale", [np.array([1.0, 2.0, 0.5]), (1, 2, 0.5), [np.float32(1), 2, 0.5]])
def test_mass_scale_as_any_sequence_of_three_numbers_is_taken_as_floats(scale):
    own = OwnModel(mass_scale=scale)
    assert own.mass_scale == (1.0, 2.0, 0.5) and all(type(k) is float for k in own.mass_scale)


def test_row_models_equal_the_single_model_row_by_row(rng):
    from space_capture.controllers.kinematics import RowModels

    own = OwnModel(model_error=0.2, model_error_seed=3)
    rows = RowModels(own, compiled=False)  # MuJoCo row by row (tests/test_chain_jit.py: the kernels)
    q = np.array([0.1, -0.2, 0.3, -0.5, -0.4]) + rng.normal(scale=0.3, size=(4, 5))
    qd, qdd = rng.normal(size=(4, 5)), rng.normal(size=(4, 5))
    kin = rows.states(q, qd)
    frames = rows.link2_frames(q + 0.01)
    tau = rows.inverse_dynamics(qdd)
    local = np.array([0.1, 0.3])
    pos, jac = kin.link2.points(local)
    for i in range(4):
        own.set_state(q[i], qd[i])
        np.testing.assert_array_equal(kin.ee[i], own.ee_position())
        np.testing.assert_array_equal(kin.J[i], own.ee_jacobian())
        np.testing.assert_array_equal(kin.Jdot[i], own.ee_jacobian_dot())
        np.testing.assert_allclose(tau[i], own.inverse_dynamics(qdd[i]), rtol=1e-12, atol=1e-12)
        p1, j1 = own.link2_points(local)
        np.testing.assert_allclose(pos[i], p1, atol=1e-12)
        np.testing.assert_allclose(jac[i], j1, atol=1e-12)
        own.set_positions(q[i] + 0.01)
        axis, jr = own.link2_axis()
        np.testing.assert_array_equal(frames.axis[i], axis)
        np.testing.assert_array_equal(frames.jr[i], jr)


def test_link2_frames_of_several_configurations_per_row_follow_row_i_mod_n(rng):
    from space_capture.controllers.kinematics import Link2Frames, RowModels

    own = OwnModel()
    rows = RowModels(own, compiled=False)  # MuJoCo row by row (tests/test_chain_jit.py: the kernels)
    q = np.array([0.1, -0.2, 0.3, -0.5, -0.4]) + rng.normal(scale=0.3, size=(3, 5))
    rows.states(q, rng.normal(size=(3, 5)))
    both = rows.link2_frames(np.concatenate([q + 0.01, q - 0.01]))
    joined = Link2Frames.concatenate([rows.link2_frames(q + 0.01), rows.link2_frames(q - 0.01)])
    for name in ("origin", "axis", "jp", "jr", "axis_jac"):
        np.testing.assert_array_equal(getattr(both, name), getattr(joined, name))
    assert both.jp.flags["C_CONTIGUOUS"] and both.jp.shape == (6, 3, 5)


def test_aligned_poses_put_the_end_effector_on_the_point_with_link_2_along_the_direction(rng):
    from space_capture.controllers.kinematics import aligned_poses

    own = OwnModel()
    for _ in range(50):
        q = rng.uniform(-1.4, 1.4, 5)
        own.set_positions(q)
        point, direction = own.ee_position(), own.link2_axis()[0]
        poses = aligned_poses(own.params, point, direction)
        assert 2 <= len(poses) <= 4 and any(np.allclose(p, q, atol=1e-9) for p in poses)
        for p in poses:  # every one is exact on the MuJoCo model
            own.set_positions(p)
            np.testing.assert_allclose(own.ee_position(), point, atol=1e-12)
            np.testing.assert_allclose(own.link2_axis()[0], direction, atol=1e-12)


def test_aligned_poses_out_of_reach_or_along_the_centre_line_are_none():
    from space_capture.controllers.kinematics import aligned_poses

    params = OwnModel().params
    assert aligned_poses(params, np.array([4.0, 0.0, 0.0]), np.array([0.0, 0.0, -1.0])) == []  # too far
    assert aligned_poses(params, np.array([2.0, 0.0, 0.0]), np.array([1.0, 0.0, 0.0])) == []  # no plane


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"model_error": "x"}, "model_error"),
        ({"model_error": 0.7}, "model_error"),
        ({"model_error_seed": -1}, "model_error_seed"),
        ({"model_error_seed": 1.5}, "model_error_seed"),
    ],
)
def test_own_model_refuses_a_model_error_or_seed_of_the_wrong_kind(kwargs, field):
    with pytest.raises(ControllerError, match=rf"^{field}="):
        OwnModel(**kwargs)


def test_row_models_pickled_before_the_constants_reader_still_step():
    """A RowModels whose pickled state predates ``_reader`` (8c43b88's) builds it on load."""
    import pickle

    from space_capture.controllers.kinematics import OwnModel, RowModels

    rows = RowModels(OwnModel(), compiled=True)
    state = rows.__getstate__()
    state.pop("_reader", None)
    old = RowModels.__new__(RowModels)
    old.__setstate__(pickle.loads(pickle.dumps(state)))
    q, qd = np.full((2, 5), 0.1), np.full((2, 5), 0.2)
    a, b = old.states(q, qd), rows.states(q, qd)
    np.testing.assert_array_equal(a.J, b.J)
    np.testing.assert_array_equal(old.inverse_dynamics(qd), rows.inverse_dynamics(qd))
