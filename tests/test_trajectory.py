"""Desired trajectories (controllers/trajectory.py): the paper's direct reference, smooth
blends, and a planner that never leads the arm through the target."""

import gymnasium as gym
import numpy as np
import pytest

from space_capture.controllers import CLIK, make_controller
from space_capture.controllers.kinematics import OwnModel
from space_capture.controllers.trajectory import ArcBlend, Blend, Direct, Fixed, OnNormal, Predictive, TargetState
from space_capture.envs.observation import Observation
from space_capture.errors import ControllerError
from space_capture.rollout import rollout


def test_direct_reference_is_the_capture_point_of_the_observation(env):
    o = Observation.parse(env.reset()[0])
    x, v, a = Direct()(o)
    assert x is o.capture_pos and v is o.capture_vel and a is o.capture_acc


def test_on_normal_at_zero_height_is_the_capture_point_and_blends_are_c2(env):
    obs, _ = env.reset()
    for _ in range(3):
        obs, *_ = env.step(np.zeros(5))
    o = Observation.parse(obs)
    own = OwnModel()
    from space_capture.controllers.tumble import euler_acceleration
    from space_capture.rotations import quat_to_matrix

    s = TargetState(
        o.target_position,
        quat_to_matrix(o.target_quat),
        o.target_omega,
        euler_acceleration(o.target_omega, own.target_inertia(env.scenario)),
    )
    x, v, a = OnNormal(own.params.rho[3], 0.0).at(0.0, s)
    np.testing.assert_allclose(x, o.capture_pos, atol=1e-12)
    np.testing.assert_allclose(v, o.capture_vel, atol=1e-12)
    np.testing.assert_allclose(a, o.capture_acc, atol=1e-9)
    # a blend between two moving points: its rates are the derivatives of its position
    # (the target frame held, so only the time scaling moves)
    b = Blend(Fixed(np.array([1.0, 0.0, 0.0])), Fixed(np.array([1.5, 0.5, -0.2])), 1.0, 2.0)
    h = 1e-5
    for t in (1.1, 1.7, 2.5, 2.95):
        (_, v0, a0), (xp, vp, _), (xm, vm, _) = b.at(t, s), b.at(t + h, s), b.at(t - h, s)
        np.testing.assert_allclose(v0, (xp - xm) / (2 * h), atol=1e-6)
        np.testing.assert_allclose(a0, (vp - vm) / (2 * h), atol=1e-5)
    for t in (1.0, 3.0):  # rest at both ends
        assert np.abs(b.at(t, s)[1]).max() < 1e-12 and np.abs(b.at(t, s)[2]).max() < 1e-12


def test_unknown_trajectory_and_bad_options_are_rejected():
    with pytest.raises(ControllerError, match="trajectory='curvy'"):
        make_controller("clik", trajectory="curvy")
    with pytest.raises(ControllerError, match="standoff"):
        Predictive(standoff=-1.0)
    with pytest.raises(ControllerError, match="standoff=True"):
        Predictive(standoff=True)
    with pytest.raises(ControllerError, match="spec='x'"):
        Predictive(spec="x")  # type: ignore[arg-type]  # the wrong type is the test
    ctrl = CLIK(trajectory="predictive")
    with pytest.raises(ControllerError, match="reset"):
        ctrl(gym.make("SpaceCapture-v0").reset()[0])


@pytest.mark.parametrize("name", ["training", "testing"])
def test_predictive_captures_the_paper_scenarios_without_collision(name):
    r = rollout(gym.make("SpaceCapture-v0", scenario=name), make_controller("clik", trajectory="predictive"))
    assert r.captured and not r.failed
    assert r.trajectory == "predictive" and {"hold", "transfer", "dock", "track"} <= set(r.phase)
    assert r.min_clearance_m > 0.0


def test_planner_never_leads_the_arm_into_tumbles_that_tempt_a_direct_approach():
    """Tumbles whose capture point sweeps past the arm with the face turned away: the direct
    reference drives the arm into the target in each; the planner holds where no window
    exists (and says so), captures where one does, and never touches the target."""
    from space_capture.envs.envelope import envelope_suite, oracle

    tumbles = envelope_suite(5, 42, duration=10.0)  # seed 42: direct collides in all five
    for s in tumbles:
        direct = rollout(gym.make("SpaceCapture-v0", scenario=s), make_controller("clik"), catch_errors=True)
        planned = rollout(
            gym.make("SpaceCapture-v0", scenario=s), make_controller("clik", trajectory="predictive"), catch_errors=True
        )
        assert direct.collided, s.name
        assert not planned.failed and planned.min_clearance_m > 0.0, s.name
        if oracle(s).label == "none":
            assert set(planned.phase) == {"hold"} and all(w is None for w in planned.window)
        if oracle(s).label == "clear":
            assert planned.captured, s.name


def test_max_tilt_is_read_from_the_mjcf_capsule_of_link_2():
    """cos(max_tilt) = (capsule radius + tilt_margin) / (end-effector - capsule end)."""
    import math

    from space_capture.envs.model import load_model

    m = load_model()
    g = m.geom("link2_collision")
    gap = m.site("end_effector").pos[0] - (g.pos[0] + g.size[1])
    planner = Predictive()
    assert planner._max_tilt(m) == pytest.approx(math.acos((g.size[0] + planner.tilt_margin) / gap))
    thicker = load_model()
    thicker.geom_size[thicker.geom("link2_collision").id, 0] = 2 * g.size[0]
    assert planner._max_tilt(thicker) < planner._max_tilt(m)


def test_a_link_tilting_past_max_tilt_while_docked_retreats_at_once(monkeypatch):
    """When the face turns faster than link 2 follows, the planner leaves before the capsule
    reaches the face: a tilt past max_tilt on entering the track turns it into a retreat."""
    ctrl = make_controller("clik", trajectory="predictive")
    tilt = Predictive._tilt
    monkeypatch.setattr(Predictive, "_tilt", lambda self, o, s: 3.0 if self.phase == "track" else tilt(self, o, s))
    r = rollout(gym.make("SpaceCapture-v0", scenario="training"), ctrl)
    phases = list(r.phase)
    assert "dock" in phases and "track" not in phases and not r.captured and not r.failed
    k = len(phases) - phases[::-1].index("dock")  # the step after the last docking step
    assert phases[k] == "retreat"


def test_a_coordinate_driven_to_its_end_while_aligning_makes_the_arm_give_the_window_up(monkeypatch):
    ctrl = make_controller("clik", trajectory="predictive")
    monkeypatch.setattr(Predictive, "_nearing_limit", lambda self, o: True)  # consulted only while aligning
    monkeypatch.setattr(Predictive, "_aligned", lambda self, o, s: False)  # the docking waits, aligning
    r = rollout(gym.make("SpaceCapture-v0", scenario="training"), ctrl)
    phases = list(r.phase)
    k = phases.index("align")
    assert phases[k + 1] == "withdraw" and not r.failed


def test_nearing_limit_reads_the_ranged_coordinates_moving_outward_past_the_guard():
    traj = Predictive()
    traj.reset(None, OwnModel())
    mid, half, ranged = traj._pose_mid, traj._half_range, ~traj._full_turn
    assert ranged.tolist() == [False, True, False, True, False]  # the pitch and arm joint 1

    def obs(q, qdot):
        vectors = {k: np.zeros(3) for k in _VECTORS}
        return Observation(q=q, qdot=qdot, target_quat=np.array([1.0, 0.0, 0.0, 0.0]), **vectors)

    for i in range(5):
        for side in (-1.0, 1.0):
            q, qdot = mid.copy(), np.zeros(5)
            q[i] = mid[i] + side * 0.95 * half[i] if ranged[i] else mid[i] + side * 3.0
            qdot[i] = side * 0.1  # outward
            assert traj._nearing_limit(obs(q, qdot)) == bool(ranged[i])
            assert not traj._nearing_limit(obs(q, -qdot))  # coming back
            q[i] = mid[i] + side * 0.85 * half[i]
            assert not traj._nearing_limit(obs(q, qdot))  # short of the guard
    traj.limit_guard = None
    q = mid.copy()
    q[3] = mid[3] + 0.99 * half[3]
    assert not traj._nearing_limit(obs(q, np.full(5, 1.0)))


@pytest.mark.parametrize("guard", [Predictive.limit_guard, None])
def test_the_red_teams_align_stall_past_joint_1s_limit_is_withdrawn_from_and_captured(guard):
    """envelope-77-047: waiting at the standoff point without a docking pose, the arm drove
    joint 1 past -pi/2; with the guard it withdraws and captures at the next window."""
    from space_capture.envs.envelope import envelope_suite

    tumble = envelope_suite(48, 77)[47]
    traj = Predictive()
    traj.limit_guard = guard
    env = gym.make("SpaceCapture-v0", scenario=tumble, terminate_on_capture=True)
    r = rollout(env, make_controller("clik", trajectory=traj))
    assert not r.collided
    if guard is None:
        assert r.joint_limit_violated and not r.captured  # as shipped before the guard
    else:
        assert not r.joint_limit_violated and r.captured and "withdraw" in r.phase


_VECTORS = ("target_omega", "target_position", "capture_pos", "capture_vel", "capture_acc", "ee_pos", "ee_vel")


def test_the_planner_moves_a_docking_without_a_docking_pose_and_aims_at_one():
    """envelope-5-002: at the earliest docking time (4.5 s) no docking pose keeps joint 1
    inside its barrier; the planner docks at the first time with one instead and draws the
    arm towards it (gamma_5) only while transferring and aligning."""
    from space_capture.envs.envelope import envelope_suite

    scenario = envelope_suite(3, 5)[2]
    env = gym.make("SpaceCapture-v0", scenario=scenario)
    ctrl = make_controller("clik", trajectory="predictive")
    obs, _ = env.reset()
    ctrl.reset(scenario)
    plan = ctrl.trajectory  # type: ignore[attr-defined]
    assert isinstance(plan, Predictive)
    ctrl(obs)
    o = Observation.parse(obs)
    normals = plan._pred.normals()
    assert plan._docking_pose(o, normals[plan._grid_index(4.5)]) is None
    w = plan.window
    assert w is not None and w.dock > 4.5 and plan.aim_pose is not None
    assert w.dock + 2.2 + plan.aim_margin <= w.close + 1e-9
    own = OwnModel()
    own.set_positions(plan.aim_pose)  # the aim is an exact docking pose at the standoff point
    n = normals[plan._grid_index(w.dock)]
    np.testing.assert_allclose(own.ee_position(), o.target_position + (plan.rho3 + plan.standoff) * n, atol=1e-12)
    np.testing.assert_allclose(own.link2_axis()[0], -n, atol=1e-12)
    import dataclasses

    shifted = dataclasses.replace(o, base_pos=np.array([0.1, -0.2, 0.05]))  # a free-floating base
    pose = plan._docking_pose(shifted, n)
    assert pose is not None
    own.set_positions(pose)  # relative to the servicer centre where it is
    np.testing.assert_allclose(
        own.ee_position() + shifted.base_pos, o.target_position + (plan.rho3 + plan.standoff) * n, atol=1e-12
    )
    seen = set()
    for _ in range(120):
        obs, *_ = env.step(ctrl(obs))
        seen.add((plan.phase, plan.aim(Observation.parse(obs)) is not None))
    assert ("transfer", True) in seen and ("dock", True) not in seen and ("hold", True) not in seen
    assert Direct().aim(o) is None


@pytest.mark.parametrize("distance", [4.0, 5.0])
@pytest.mark.parametrize("name", ["clik", "fis-clik"])
def test_a_target_beyond_the_reach_is_held_at_the_margin_without_violation_or_divergence(name, distance):
    from space_capture.envs import load_scenario

    s = load_scenario("training").with_(
        duration=30.0, target_position=(distance, 0.0, 0.0), target_omega0=(0.0, 0.1, 0.2)
    )
    env = gym.make("SpaceCapture-v0", scenario=s)
    ctrl = make_controller(name, trajectory="predictive")
    assert isinstance(ctrl, CLIK)
    r = rollout(env, ctrl, scenario=s)
    assert not (r.joint_limit_violated or r.diverged or r.collided or r.captured)
    planner = ctrl.trajectory
    assert isinstance(planner, Predictive)
    assert np.linalg.norm(planner.hold) <= planner.r_max + 1e-12 and planner.hold[0] > 0


def _first_segment(position):
    """The planner's first hold point and segment for the training servicer with the target at ``position``."""
    from space_capture.envs import load_scenario

    s = load_scenario("training").with_(duration=30.0, target_position=position, target_omega0=(0.3, 0.1, 0.2))
    env = gym.make("SpaceCapture-v0", scenario=s)
    ctrl = make_controller("clik", trajectory="predictive")
    assert isinstance(ctrl, CLIK)
    obs, _ = env.reset()
    ctrl.reset(s)
    ctrl(obs)
    planner = ctrl.trajectory
    assert isinstance(planner, Predictive)
    return s, planner, Observation.parse(obs)


def test_the_paper_scenarios_first_move_is_the_straight_blend_of_hold_time_to_the_point_short_of_the_target():
    _, planner, _ = _first_segment((2.5, 0.0, 0.0))
    seg = planner.segment
    assert type(seg) is Blend and seg.duration == planner.hold_time
    np.testing.assert_array_equal(planner.hold, [2.5 - planner.hold_distance, 0.0, 0.0])


@pytest.mark.parametrize(
    ("position", "turns"),
    [
        ((-2.5, 0.0, 0.0), True),
        ((-4.46, -1.35, 0.0), True),
        ((-1.33, 0.29, 0.0), False),
        ((0.3, -2.6, -0.4), True),
        ((-1.46, -0.46, 1.88), True),  # the straight line passes over the servicer, steeply
    ],
)
@pytest.mark.parametrize("name", ["clik", "fis-clik"])
def test_a_target_behind_or_beside_the_servicer_is_reached_around_it_without_touch_violation_or_divergence(
    name, position, turns
):
    """The straight line from the arm to the hold point would cross the servicer, pass steeply
    over it or turn the arm past 90 degrees, which the arm cannot follow (joint 1 left its
    range, then the base diverged): the first move turns about the servicer's yaw axis
    instead, outside its keep-out."""
    s, planner, o = _first_segment(position)
    seg = planner.segment
    straight = np.linspace(0.0, 1.0, 41)[:, None] * (planner.hold - o.ee_pos) + o.ee_pos
    crosses = np.linalg.norm(straight, axis=1).min() < planner.keep_out
    # through the keep-out, through the steep cone, or a turn past 90 degrees
    around = crosses or bool(planner._steep(straight).any()) or float(o.ee_pos @ planner.hold) < 0.0
    assert around == turns  # (-1.33, 0.29, 0): near, held beside it on the arm's side, straight
    assert isinstance(seg, ArcBlend) == around and (not around or seg.pivot is not None)
    radii = [np.linalg.norm(seg.at(t, planner._target)[0]) for t in np.linspace(0.0, seg.duration, 41)]
    assert min(radii) >= planner.keep_out
    r = rollout(gym.make("SpaceCapture-v0", scenario=s), make_controller(name, trajectory="predictive"), scenario=s)
    assert not (r.collided or r.joint_limit_violated or r.diverged) and r.min_clearance_m > 0.0


@pytest.mark.parametrize("position", [(1.2, 0.0, 0.0), (1.24, 0.0, 0.0), (0.46, -1.07, 0.0), (-0.41, 0.1, 1.69)])
@pytest.mark.parametrize("name", ["clik", "fis-clik"])
def test_a_target_too_near_for_the_hold_point_on_the_line_is_held_beside_it_and_never_touched(name, position):
    """hold_distance short of a target nearer than about 2.3 m lies inside the servicer's
    keep-out: the arm is held stretched to the reach margin, turned away until the whole arm
    (joint 1's circle out) keeps hold_distance from the target centre."""
    s, planner, _ = _first_segment(position)
    hold = planner.hold
    assert np.linalg.norm(hold) == pytest.approx(planner.r_max)
    rho0 = planner._model.params.rho[0]
    ray = np.linspace(rho0, planner.r_max, 200)[:, None] * hold / np.linalg.norm(hold)
    assert np.linalg.norm(ray - np.asarray(position), axis=1).min() >= planner.hold_distance - 1e-9
    r = rollout(gym.make("SpaceCapture-v0", scenario=s), make_controller(name, trajectory="predictive"), scenario=s)
    assert not (r.collided or r.joint_limit_violated or r.diverged) and r.min_clearance_m > 0.0


def test_an_arc_across_the_vertical_over_the_servicer_is_over_the_top_and_one_beside_it_is_not():
    _, planner, _ = _first_segment((2.5, 0.0, 0.0))
    still = TargetState(np.array([0.0, -1.6, 1.9]), np.eye(3), np.zeros(3), np.zeros(3))
    across = ArcBlend(Fixed(np.array([0.1, -0.75, 2.2])), Fixed(np.array([0.2, 1.25, 1.9])), 0.0, 4.0)
    assert planner._over_the_top(across, 0.0, 4.0, still, np.zeros(3))  # 4 degrees from the vertical
    down = ArcBlend(Fixed(np.array([0.1, -0.75, 2.2])), Fixed(np.array([0.0, -0.9, 1.0])), 0.0, 2.5)
    assert not planner._over_the_top(down, 0.0, 2.5, still, np.zeros(3))  # away from the vertical
    level = ArcBlend(Fixed(np.array([2.0, -1.0, 0.0])), Fixed(np.array([2.0, 1.0, 0.0])), 0.0, 2.0)
    assert not planner._over_the_top(level, 0.0, 2.0, still, np.zeros(3))  # far from the steep cone


@pytest.mark.parametrize("name", ["clik", "fis-clik"])
def test_the_withdrawal_after_a_steep_capture_keeps_off_the_vertical_and_the_episode_runs_on(name):
    """Beyond the paper: a target 2.5 m away, 40 degrees from straight above (azimuth 270
    degrees), is captured with link 2 19 degrees from the vertical; the withdrawal's arc to
    the point beside the target passed 4 degrees from the vertical, the base pitched into its
    gimbal lock and the simulation diverged 2 s after the capture. It now withdraws to the
    point on the line to the target, and the 30 s episode runs on."""
    from space_capture.envs import load_scenario

    polar, azimuth = np.radians(40.0), np.radians(270.0)
    u = np.array([np.sin(polar) * np.cos(azimuth), np.sin(polar) * np.sin(azimuth), np.cos(polar)])
    s = load_scenario("training").with_(
        duration=30.0, target_position=tuple(float(x) for x in 2.5 * u), target_omega0=(0.3, 0.1, 0.2)
    )
    r = rollout(gym.make("SpaceCapture-v0", scenario=s), make_controller(name, trajectory="predictive"), scenario=s)
    assert r.captured and not (r.collided or r.joint_limit_violated or r.diverged) and len(r.tau) == 300


def test_an_arc_about_a_pivot_between_opposite_points_turns_through_a_perpendicular_with_consistent_rates():
    pivot = np.zeros(3)
    arc = ArcBlend(Fixed(np.array([2.0, 0.0, 0.0])), Fixed(np.array([-1.5, 0.0, 0.0])), 0.0, 4.0, pivot=pivot)
    s = TargetState(np.full(3, 9.0), np.eye(3), np.zeros(3), np.zeros(3))  # ignored with a pivot
    ts = np.linspace(0.0, 4.0, 81)
    xs = np.array([arc.at(t, s)[0] for t in ts])
    np.testing.assert_allclose(xs[0], [2.0, 0.0, 0.0])
    np.testing.assert_allclose(xs[-1], [-1.5, 0.0, 0.0], atol=1e-12)
    r = np.linalg.norm(xs, axis=1)
    assert r.min() >= 1.5 - 1e-12 and r.max() <= 2.0 + 1e-12
    assert xs[40, 2] > 1.5  # over the top (+z), the perpendicular chosen
    for t in (0.7, 2.0, 3.3):
        _, v, a = arc.at(t, s)
        h = 1e-4
        np.testing.assert_allclose(v, (arc.at(t + h, s)[0] - arc.at(t - h, s)[0]) / (2 * h), atol=1e-5)
        np.testing.assert_allclose(a, (arc.at(t + h, s)[1] - arc.at(t - h, s)[1]) / (2 * h), atol=1e-3)
    assert arc.length() == pytest.approx(np.linalg.norm(np.diff(xs, axis=0), axis=1).sum(), rel=1e-3)


@pytest.mark.parametrize("position", [(0.0, 0.0, 2.5), (0.434, 0.0, 2.462), (0.0, -0.434, 2.462)])
@pytest.mark.parametrize("name", ["clik", "fis-clik"])
def test_a_target_steeply_above_the_servicer_is_held_out_of_the_pitch_cone_without_divergence(name, position):
    """A hold point on the line to a target above the servicer lies within 33 degrees of the
    vertical: reaching it pitched the base into its Euler angles' gimbal lock and the
    simulation diverged in 0.8 s. The hold turns out of that cone, clear of the target."""
    s, planner, _ = _first_segment(position)
    hold = planner.hold
    assert not planner._steep(hold) and np.linalg.norm(hold) == pytest.approx(planner.r_max)
    r = rollout(gym.make("SpaceCapture-v0", scenario=s), make_controller(name, trajectory="predictive"), scenario=s)
    assert not (r.collided or r.joint_limit_violated or r.diverged) and r.min_clearance_m > 0.0


def test_an_arc_about_an_axis_takes_any_length_of_axis_and_ends_on_it_and_no_duration():
    s = TargetState(np.zeros(3), np.eye(3), np.zeros(3), np.zeros(3))
    a, b = Fixed(np.array([2.0, 0.0, 1.0])), Fixed(np.array([0.0, 2.0, 0.5]))
    unit = ArcBlend(a, b, 0.0, 2.0, pivot=np.zeros(3), axis=np.array([0.0, 0.0, 1.0]))
    long = ArcBlend(a, b, 0.0, 2.0, pivot=np.zeros(3), axis=np.array([0.0, 0.0, 2.0]))
    for t in (0.5, 1.0, 1.5):
        np.testing.assert_allclose(long.at(t, s)[0], unit.at(t, s)[0], atol=1e-12)
    np.testing.assert_allclose(unit.at(1.0, s)[0][:2], np.sqrt(2.0) * np.ones(2), atol=1e-12)  # halfway round
    on_axis = ArcBlend(Fixed(np.array([0.0, 0.0, 2.0])), b, 0.0, 2.0, pivot=np.zeros(3), axis=np.array([0.0, 0.0, 1.0]))
    assert all(np.isfinite(on_axis.at(t, s)[k]).all() for t in (0.3, 1.0, 1.7) for k in range(3))
    assert ArcBlend(a, b, 0.0, 0.0, pivot=np.zeros(3)).length() == 0.0


def _direction(distance, polar, azimuth):
    """The point ``distance`` [m] from the servicer centre, ``polar`` [deg] from straight above
    and at ``azimuth`` [deg] about the vertical from the x axis."""
    t, a = np.radians(polar), np.radians(azimuth)
    return tuple(float(x) for x in distance * np.array([np.sin(t) * np.cos(a), np.sin(t) * np.sin(a), np.cos(t)]))


#: how near the servicer's pitch may come to its Euler angles' gimbal lock at pi/2 [rad]: these
#: episodes reached 1.49-1.57 rad and diverged before, 1.33-1.44 rad after
GIMBAL_MARGIN = 0.1

#: targets 34-50 degrees from the vertical at 2.3-2.6 m, out of the arm's plane (the x-z plane
#: of the training servicer's start) and in front of it, where the hold point on the line
#: lies just outside the steep cone and is reached with the arm folded
STEEP_FOLDED = [(0.0, 1.48, 1.76), _direction(2.5, 40, 270), _direction(2.3, 45, 90), _direction(2.6, 35, 30)]


@pytest.mark.parametrize("position", STEEP_FOLDED)
@pytest.mark.parametrize("name", ["clik", "fis-clik"])
def test_a_target_34_to_50_degrees_from_the_vertical_at_2_3_to_2_6_m_is_held_until_capture_off_the_gimbal_lock(
    name, position
):
    """Until capture, as benchmarks/target_placement.py runs it. Reached with the arm folded,
    the hold point on the line pitched the base through its barrier into the gimbal lock
    within 1 s and the simulation diverged: a straight move out of the arm's plane now goes
    at the transfer speed there, and a hold the folded arm would reach only with joint 1 in
    the steep cone is replaced by one beside the target."""
    s, _, _ = _first_segment(position)
    env = gym.make("SpaceCapture-v0", scenario=s, terminate_on_capture=True)
    r = rollout(env, make_controller(name, trajectory="predictive"), scenario=s)
    assert not (r.collided or r.joint_limit_violated or r.diverged) and r.min_clearance_m > 0.0
    assert np.abs(r.q[:, 1]).max() < np.pi / 2 - GIMBAL_MARGIN


def test_a_straight_first_move_out_of_the_arms_plane_takes_that_part_at_the_transfer_speed():
    """The way in the arm's plane at hold_speed and the way out of it, which only the base's
    turn covers, at transfer_speed; in the paper's scenarios the hold lies in the plane."""
    _, planner, o = _first_segment((0.0, 1.48, 1.76))
    seg = planner.segment
    assert type(seg) is Blend
    d = planner.hold - o.ee_pos
    normal = planner._arm_normal(o)
    assert abs(normal @ o.ee_pos) < 1e-12  # the end-effector lies in the arm's plane
    out = abs(d @ normal)
    inside = np.linalg.norm(d - (d @ normal) * normal)
    assert out > 0.5 and seg.duration == pytest.approx(inside / planner.hold_speed + out / planner.transfer_speed)
    assert seg.duration > planner.hold_time
    _, paper, o = _first_segment((2.5, 0.0, 0.0))
    assert abs((paper.hold - o.ee_pos) @ paper._arm_normal(o)) < 1e-12


@pytest.mark.parametrize("position", [_direction(2.6, 35, 30), _direction(2.45, 35, 330), _direction(2.3, 40, 30)])
def test_a_hold_that_the_folded_arm_reaches_only_with_joint_1_in_the_steep_cone_is_moved_beside_the_target(position):
    """The hold point on the line lies outside the steep cone, but folded at the elbow the arm
    puts joint 1's axis into it; the arm is held stretched beside the target instead, out of
    the cone and hold_distance from the target. The paper's hold point stays on the line."""
    _, planner, o = _first_segment(position)
    rt = np.asarray(position)
    on_line = rt - planner.hold_distance * rt / np.linalg.norm(rt)
    assert planner._usable(on_line) and planner._folded_steeply(o, on_line)
    hold = planner.hold
    assert np.linalg.norm(hold) == pytest.approx(planner.r_max) and not planner._steep(hold)
    assert np.linalg.norm(hold - rt) >= planner.hold_distance
    _, paper, o = _first_segment((2.5, 0.0, 0.0))
    assert not paper._folded_steeply(o, paper.hold)


#: targets behind and below the servicer whose approach from the arm's side turns around the
#: target and, with the face normal turning during the transfer, passed through the servicer
BEHIND_BELOW = [_direction(2.5, 150, 180), _direction(2.5, 130, 180)]


@pytest.mark.parametrize("position", BEHIND_BELOW)
@pytest.mark.parametrize("name", ["clik", "fis-clik"])
def test_the_flown_reference_keeps_out_of_the_servicer_with_the_face_normal_turning_during_the_transfer(name, position):
    """The approach mask models the transfer as flown, towards the standoff point on the face
    normal at each instant (not only at docking): before, it admitted an approach whose
    reference crossed the servicer, and link 2 went into the servicer's own box."""
    from space_capture.envs import load_scenario

    s = load_scenario("training").with_(duration=20.0, target_position=position, target_omega0=(0.1, 0.1, 0.1))
    env = gym.make("SpaceCapture-v0", scenario=s, terminate_on_capture=True)
    ctrl = make_controller(name, trajectory="predictive")
    assert isinstance(ctrl, CLIK) and isinstance(ctrl.trajectory, Predictive)
    r = rollout(env, ctrl, scenario=s)
    assert r.x_d is not None
    # within 2 cm: the mask samples 16 points of the path and the normal on the prediction's grid
    assert np.linalg.norm(r.x_d, axis=1).min() >= ctrl.trajectory.keep_out - 0.02
    assert not (r.collided or r.joint_limit_violated or r.diverged) and r.min_clearance_m > 0.0


#: targets near and behind the servicer, 20-40 degrees from straight above: the transfer
#: from the arm's side passed over the servicer's top with the arm folded
BEHIND_ABOVE = [_direction(1.6, 30, 180), _direction(1.6, 40, 180)]


@pytest.mark.parametrize("position", BEHIND_ABOVE)
@pytest.mark.parametrize("name", ["clik", "fis-clik"])
def test_no_transfer_is_planned_through_the_steep_cone_where_the_arm_reaches_only_folded(name, position):
    """Such a transfer pitched the base into its gimbal lock (the simulation diverged) or
    swung the arm into the target or the servicer; the mask now refuses path points in the
    steep cone nearer the centre than the elbow's radius, and the arm holds safely."""
    from space_capture.envs import load_scenario

    s = load_scenario("training").with_(duration=20.0, target_position=position, target_omega0=(0.1, 0.1, 0.1))
    env = gym.make("SpaceCapture-v0", scenario=s, terminate_on_capture=True)
    r = rollout(env, make_controller(name, trajectory="predictive"), scenario=s)
    assert not (r.collided or r.joint_limit_violated or r.diverged) and r.min_clearance_m > 0.0
    assert np.abs(r.q[:, 1]).max() < np.pi / 2 - GIMBAL_MARGIN
