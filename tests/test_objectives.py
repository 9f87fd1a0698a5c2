"""gamma_1 and gamma_2 (eqs. 31-33): obstacle points, nearest pairs, gradients."""

import numpy as np
import pytest

from space_capture.controllers.kinematics import OwnModel
from space_capture.controllers.objectives import Objectives, obstacle_points
from space_capture.rotations import euler321_to_matrix


def test_there_are_25_obstacle_points_without_the_capture_face_centre():
    ops = obstacle_points(0.5)
    assert ops.shape == (25, 3)
    assert len(np.unique(ops, axis=0)) == 25
    assert not np.any(np.all(np.isclose(ops, [0, 0, 0.5]), axis=1))
    nonzero = np.count_nonzero(ops, axis=1)
    assert (nonzero == 1).sum() == 5 and (nonzero == 2).sum() == 12 and (nonzero == 3).sum() == 8


def test_gradient_of_gamma_matches_finite_differences(rng):
    obj = Objectives(OwnModel())
    R = euler321_to_matrix([0.1, -0.2, 0.3])
    op_pos, op_vel = obj.target_ops(np.array([2.5, 0, 0]), R, np.array([0.1, -0.3, 0.25]))
    for _ in range(5):
        q = np.array([1.5, -1.0, 0.1, -0.4, -0.6]) + rng.normal(scale=0.2, size=5)
        p, w = rng.uniform(0.5, 2, 5), rng.uniform(0.01, 0.1, (3, 2))
        obj.own.set_state(q, np.zeros(5))
        prox = obj.proximity(np.zeros(5), op_pos, op_vel)

        def gamma(qq, p=p, w=w, prox=prox):
            obj.own.set_positions(qq)
            cps, _ = obj.own.link2_points(obj.cp_local)
            d = np.linalg.norm(cps[:, None] - prox.op, axis=2)
            return obj.gamma1(qq, p) + np.sum(w / d**2)

        fd = np.array([(gamma(q + e) - gamma(q - e)) / 2e-6 for e in np.eye(5) * 1e-6])
        np.testing.assert_allclose(obj.gradient(q, p, prox.op, w), fd, rtol=1e-5, atol=1e-8)


def test_two_nearest_obstacle_points_are_chosen_per_critical_point(rng):
    obj = Objectives(OwnModel())
    op_pos, op_vel = obj.target_ops(np.array([2.5, 0, 0]), np.eye(3), np.zeros(3))
    q = np.array([1.57, -1.0, 0.0, -0.3, -0.1])
    obj.own.set_state(q, np.zeros(5))
    prox = obj.proximity(np.zeros(5), op_pos, op_vel)
    cps, _ = obj.own.link2_points(obj.cp_local)
    for j in range(3):
        all_d = np.sort(np.linalg.norm(op_pos - cps[j], axis=1))
        np.testing.assert_allclose(prox.distance[j], all_d[:2])


def test_distance_rate_matches_finite_difference(rng):
    obj = Objectives(OwnModel())
    R0, w = np.eye(3), np.array([0.1, -0.3, 0.25])
    q, qd = np.array([1.5, -1.0, 0.1, -0.4, -0.6]), rng.normal(scale=0.3, size=5)
    op_pos, op_vel = obj.target_ops(np.array([2.5, 0, 0]), R0, w)
    obj.own.set_state(q, qd)
    prox = obj.proximity(qd, op_pos, op_vel)
    h = 1e-6

    def dist(sign):
        obj.own.set_positions(q + sign * h * qd)
        cps, _ = obj.own.link2_points(obj.cp_local)
        ops = op_pos[prox.op_index] + sign * h * op_vel[prox.op_index]
        return np.linalg.norm(cps[:, None] - ops, axis=2)

    np.testing.assert_allclose(prox.rate, (dist(1) - dist(-1)) / (2 * h), atol=1e-6)


def test_gamma1_is_zero_at_range_centres_and_grows_towards_limits():
    obj = Objectives(OwnModel())
    p = np.ones(5)
    assert obj.gamma1(obj.q_mid, p) == 0.0
    q = obj.q_mid.copy()
    values = []
    for frac in (0.1, 0.3, 0.45):
        q[3] = obj.q_mid[3] + frac * obj.q_span[3]
        values.append(obj.gamma1(q, p))
    assert values == sorted(values) and values[0] > 0


def test_aim_gradient_is_k_times_the_wrapped_difference_capped_at_its_speed(rng):
    obj = Objectives(OwnModel())
    q = np.array([[3.0, 0.2, -3.0, 0.1, -0.2], [0.0, 0.0, 0.0, 0.0, 0.0]])
    aim = np.array([-3.0, 0.1, 3.0, 0.3, -0.1])  # roll and yaw 0.28 rad away the short way
    g = obj.grad_aim_rows(q, [(aim, 2.0, 10.0), None])
    wrapped = np.array([6.0 - 2 * np.pi, 0.1, 2 * np.pi - 6.0, -0.2, -0.1])
    np.testing.assert_allclose(g[0], 2.0 * wrapped, atol=1e-12)
    assert not g[1].any()
    capped = obj.grad_aim_rows(q[:1], [(aim, 2.0, 0.1)])[0]
    assert np.linalg.norm(capped) == pytest.approx(0.1) and np.allclose(capped / 0.1, g[0] / np.linalg.norm(g[0]))
    # uncapped, it is the gradient of k/2 |q - q_aim|^2 (away from the wrap)
    q0, near = rng.normal(scale=0.3, size=5), rng.normal(scale=0.3, size=5)

    def gamma5(qq):
        return 0.5 * 2.0 * float((qq - near) @ (qq - near))

    fd = np.array([(gamma5(q0 + e) - gamma5(q0 - e)) / 2e-6 for e in np.eye(5) * 1e-6])
    np.testing.assert_allclose(obj.grad_aim_rows(q0[None], [(near, 2.0, 100.0)])[0], fd, rtol=1e-6)
