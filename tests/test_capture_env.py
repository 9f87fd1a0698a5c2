"""SpaceCapture-v0: Gymnasium hygiene, conservation laws, target motion and failure flags."""

import pickle
import subprocess
import sys
import warnings
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from conftest import full_mass_matrix, one_line_error, unwrapped
from gymnasium.utils.env_checker import check_env

from space_capture.envs import OBS_DIM, SpaceCaptureEnv, core, load_model, load_scenario
from space_capture.envs.observation import SLICES, markdown_table
from space_capture.errors import ActionError, EnvError, ScenarioError
from space_capture.rollout import rollout
from space_capture.rotations import quat_to_matrix

DRIFT = load_scenario("training").with_(
    name="drift",
    qdot0=(0.05, -0.03, 0.04, 0.2, -0.3),
    target_omega0=(0.1, -0.3, 0.25),
    target_inertia=(14.0, 18.0, 22.0),
)


def test_check_env_passes_with_only_the_action_normalisation_advisory():
    # The action is tau_s in N m by contract (eq. 10), so check_env's advice to normalise
    # the action box to [-1, 1] is declined; RL users wrap with gymnasium's RescaleAction.
    env = unwrapped(gym.make("SpaceCapture-v0", scenario="testing", render_mode="rgb_array", width=64, height=48))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env)
    others = [str(w.message) for w in caught if "symmetric and normalized" not in str(w.message)]
    assert others == []


def test_make_by_module_prefix_works_in_a_fresh_interpreter():
    code = (
        "import gymnasium as gym; e = gym.make('space_capture:SpaceCapture-v0'); o, _ = e.reset(seed=0); print(o.shape)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == f"({OBS_DIM},)"


def test_reset_is_deterministic_and_episode_lasts_duration():
    env = gym.make("SpaceCapture-v0", scenario="training")  # its TimeLimit truncates

    def run():
        obs, _ = env.reset(seed=7)
        trace = [obs]
        for k in range(60):
            obs, _, term, trunc, info = env.step(np.full(5, 3.0) * np.sin(k))
            trace.append(obs)
            if term or trunc:
                return np.array(trace), k + 1, info

    a, n, info = run()
    b, _, _ = run()
    np.testing.assert_array_equal(a, b)
    assert n == 50 and info["time"] == pytest.approx(5.0)


def test_env_pickles_with_its_state(env):
    env.reset()
    for _ in range(5):
        env.step(np.array([1.0, -2.0, 0.5, 3.0, -1.0]))
    clone = pickle.loads(pickle.dumps(env))
    a = env.step(np.ones(5))
    b = clone.step(np.ones(5))
    np.testing.assert_array_equal(a[0], b[0])
    assert a[4]["J"] == b[4]["J"]


def test_dt_and_physics_step_follow_scenario_and_arguments():
    env = SpaceCaptureEnv(scenario="training", physics_dt=0.005)
    assert env.dt == pytest.approx(0.1) and env.frame_skip == 20
    with pytest.raises(EnvError, match=r"^physics_dt=0\.03: .* no whole number of physics steps per control step$"):
        SpaceCaptureEnv(scenario="training", physics_dt=0.03)  # the env's own argument is at fault
    odd = load_scenario("training").with_(control_dt=0.105, duration=5.25)
    with pytest.raises(ScenarioError, match=r"key 'control_dt' = 0\.105: must be a whole multiple"):
        SpaceCaptureEnv(scenario=odd)  # the default physics_dt: the scenario's dt is at fault


def test_physics_dt_defaults_to_the_mjcf_timestep():
    from space_capture.envs.capture_env import DEFAULT_PHYSICS_DT

    assert SpaceCaptureEnv().model.opt.timestep == DEFAULT_PHYSICS_DT
    assert load_model().opt.timestep == DEFAULT_PHYSICS_DT


def test_observation_fields_match_mujoco(env):
    obs, _ = env.reset()
    m, d, idx = env.model, env.data, env.idx
    np.testing.assert_allclose(obs[SLICES["q"]], load_scenario("training").q0)
    np.testing.assert_allclose(obs[SLICES["ee_pos"]], d.site_xpos[idx.ee_site])
    np.testing.assert_allclose(obs[SLICES["capture_pos"]], [2.5, 0.0, 0.5], atol=1e-12)
    v = np.zeros(6)
    mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_SITE, idx.ee_site, v, 0)
    np.testing.assert_allclose(obs[SLICES["ee_vel"]], v[3:], atol=1e-12)


def test_docstring_observation_table_matches_the_layout():
    assert markdown_table() in (SpaceCaptureEnv.__doc__ or "").replace("\n    ", "\n")


def _energy_and_momenta(env):
    m, d = env.model, env.data
    M = np.zeros((m.nv, m.nv))
    full_mass_matrix(m, d, M)
    mujoco.mj_subtreeVel(m, d)
    s = m.body("servicer").id
    L_arm = d.subtree_angmom[s] + m.body_subtreemass[s] * np.cross(d.subtree_com[s], d.subtree_linvel[s])
    t = m.body("target").id
    return 0.5 * d.qvel @ M @ d.qvel, L_arm.copy(), d.subtree_angmom[t].copy()


def test_energy_and_angular_momentum_are_conserved_without_torque():
    # RK4 at h = 0.01 s with rates <= 0.5 rad/s has a per-step error ~ (0.5 h)^5, about
    # 3e-12, so over 500 steps drift stays far below the 1e-7 relative tolerance used here.
    env = SpaceCaptureEnv(scenario=DRIFT)
    env.reset()
    E0, La0, Lt0 = _energy_and_momenta(env)
    for _ in range(50):
        _, _, term, _, info = env.step(np.zeros(5))
        assert not term
    E1, La1, Lt1 = _energy_and_momenta(env)
    assert abs(E1 - E0) <= 1e-7 * E0
    np.testing.assert_allclose(La1, La0, rtol=0, atol=1e-7 * float(np.linalg.norm(La0)))
    np.testing.assert_allclose(Lt1, Lt0, rtol=0, atol=1e-7 * float(np.linalg.norm(Lt0)))
    assert info["J"] == 0.0


def test_target_attitude_matches_independent_euler_equation_integration():
    from space_capture.envs.generator import target_track

    env = SpaceCaptureEnv(scenario=DRIFT)
    obs, _ = env.reset()
    times = np.arange(1, 51) * env.dt
    omega, quat = target_track(DRIFT, times, rtol=1e-12, atol=1e-12, method="DOP853")
    for k in range(50):
        obs, *_ = env.step(np.zeros(5))
        np.testing.assert_allclose(quat_to_matrix(obs[SLICES["target_quat"]]), quat_to_matrix(quat[k]), atol=1e-7)
        np.testing.assert_allclose(obs[SLICES["target_omega"]], omega[k], atol=1e-7)
    assert np.linalg.norm(omega[-1] - DRIFT.target_omega0) > 0.05  # anisotropic: the rates change


def test_capture_point_velocity_is_eq22_with_corrected_sign():
    env = SpaceCaptureEnv(scenario="testing")
    env.reset()
    for _ in range(7):
        obs, *_ = env.step(np.zeros(5))
    R = quat_to_matrix(obs[SLICES["target_quat"]])
    w = obs[SLICES["target_omega"]]
    p = np.array([0.0, 0.0, 0.5])
    v_mj = np.zeros(6)
    mujoco.mj_objectVelocity(env.model, env.data, mujoco.mjtObj.mjOBJ_SITE, env.idx.capture_site, v_mj, 0)
    np.testing.assert_allclose(obs[SLICES["capture_vel"]], v_mj[3:], atol=1e-12)
    np.testing.assert_allclose(obs[SLICES["capture_vel"]], R @ np.cross(w, p), atol=1e-12)
    printed = R @ np.cross(p, w)  # eq. 22 as printed: opposite sign
    np.testing.assert_allclose(obs[SLICES["capture_vel"]], -printed, atol=1e-12)
    a_mj = np.zeros(6)
    mujoco.mj_rnePostConstraint(env.model, env.data)
    mujoco.mj_objectAcceleration(env.model, env.data, mujoco.mjtObj.mjOBJ_SITE, env.idx.capture_site, a_mj, 0)
    np.testing.assert_allclose(obs[SLICES["capture_acc"]], a_mj[3:], atol=1e-10)


def test_disturbance_enters_as_a_generalised_force():
    quiet = SpaceCaptureEnv(scenario="testing")
    calm = SpaceCaptureEnv(scenario=load_scenario("testing").with_(disturbance=load_scenario("training").disturbance))
    final = {}
    for e in (quiet, calm):
        e.reset()
        for _ in range(10):
            obs, *_ = e.step(np.zeros(5))
        final[e] = obs[SLICES["qdot"]]
    assert np.abs(final[quiet][:3] - final[calm][:3]).max() > 1e-6
    np.testing.assert_array_equal(quiet.data.qfrc_applied[quiet.idx.dof][3:], 0.0)


@pytest.mark.parametrize(
    "action, fragment",
    [
        (np.zeros(4), "shape"),
        (np.zeros((5, 1)), "shape"),
        (np.array([0, np.nan, 0, 0, 0.0]), "servicer_pitch"),
        ("abc", "5 numbers"),
    ],
)
def test_bad_action_raises_a_named_error(env, action, fragment):
    env.reset()
    with pytest.raises(ActionError, match=fragment):
        env.step(action)


def test_runaway_state_ends_episode_with_diverged_flag_and_finite_obs():
    env = SpaceCaptureEnv(scenario="training", divergence_speed=1.0)
    env.reset()
    obs, r, term, _trunc, info = env.step(np.array([0, 0, 0, 0, 1000.0]))
    assert term and info["diverged"] and np.all(np.isfinite(obs)) and np.isfinite(r)
    env.reset()
    env.data.qvel[env.idx.dof[0]] = np.nan
    obs, _r, term, _trunc, info = env.step(np.zeros(5))
    assert term and info["diverged"] and np.all(np.isfinite(obs))


def test_joint_limit_violation_is_flagged_unless_enforced():
    push = np.array([0, 0, 0, -150.0, 0])
    free, hard = SpaceCaptureEnv("training"), SpaceCaptureEnv("training", enforce_joint_limits=True)
    flags = {}
    for e in (free, hard):
        e.reset()
        flags[e] = [e.step(push)[4]["joint_limit_violated"] for _ in range(20)]
    assert any(flags[free])
    assert free.q()[3] < -np.pi / 2
    assert hard.q()[3] > -np.pi / 2 - 0.05


def test_arm_through_the_target_is_a_collision():
    env = SpaceCaptureEnv(scenario="training")
    env.reset()
    env.data.qpos[env.idx.qpos] = 0.0  # the arm stretched along x, through the target at 2.5 m
    mujoco.mj_forward(env.model, env.data)
    _, _, _, _, info = env.step(np.zeros(5))
    assert info["min_clearance"] < 0 and info["collided"]
    assert info["reward_penalty"] == -env.violation_penalty


def test_reward_is_the_sum_of_its_info_terms(env):
    env.reset()
    _, r, _, _, info = env.step(np.array([2.0, 1.0, -1.0, 4.0, 0.5]))
    assert r == pytest.approx(info["reward_tracking"] + info["reward_effort"] + info["reward_penalty"])
    assert info["effort"] == pytest.approx((4 + 1 + 1 + 16 + 0.25) * 0.1)


def test_reset_options_switch_the_scenario(env):
    obs, info = env.reset(options={"scenario": "testing"})
    assert info["scenario"] == "testing" and env.scenario.name == "testing"
    np.testing.assert_allclose(obs[SLICES["target_omega"]], [0.1, -0.3, 0.25])


def test_docstring_names_every_constructor_argument():
    import inspect

    doc = SpaceCaptureEnv.__doc__ or ""
    for name in inspect.signature(SpaceCaptureEnv.__init__).parameters:
        if name != "self":
            assert f"``{name}``" in doc, name


def test_torque_limit_sets_the_motor_range_and_normalised_actions_map_onto_it():
    env = unwrapped(gym.make("SpaceCapture-v0", torque_limit=[300, 300, 300, 200, 100]))
    assert isinstance(env.action_space, gym.spaces.Box)
    np.testing.assert_array_equal(env.action_space.high, [300, 300, 300, 200, 100])
    norm = unwrapped(gym.make("SpaceCapture-v0", torque_limit=[300, 300, 300, 200, 100], normalize_actions=True))
    assert isinstance(norm.action_space, gym.spaces.Box)
    assert norm.action_space.low.tolist() == [-1] * 5 and norm.action_space.high.tolist() == [1] * 5
    np.testing.assert_allclose(norm.torque_from_action(np.array([1, -1, 0, 0.5, 1])), [300, -300, 0, 100, 100])
    tau = np.array([12.0, -40.0, 3.0, 150.0, -99.0])
    np.testing.assert_allclose(norm.torque_from_action(norm.action_from_torque(tau)), tau)
    with pytest.raises(EnvError, match="torque_limit"):
        gym.make("SpaceCapture-v0", torque_limit=-5)


def test_a_controller_gives_the_same_episode_with_normalised_actions():
    from space_capture.controllers import make_controller

    plain = rollout(gym.make("SpaceCapture-v0", scenario="testing"), make_controller("clik"))
    norm = rollout(gym.make("SpaceCapture-v0", scenario="testing", normalize_actions=True), make_controller("clik"))
    assert norm.J == pytest.approx(plain.J, rel=1e-9)
    np.testing.assert_allclose(norm.q, plain.q, atol=1e-9)


def test_v5_keywords_are_accepted_and_contradictions_rejected():
    from space_capture.assets import SCENE_XML

    env = unwrapped(
        gym.make(
            "SpaceCapture-v0",
            xml_file=str(SCENE_XML),
            frame_skip=10,
            max_geom=500,
            default_camera_config={"distance": 6.0},
            visual_options={},
        )
    )
    assert env.frame_skip == 10
    with pytest.raises(EnvError, match="frame_skip=5 contradicts"):
        gym.make("SpaceCapture-v0", frame_skip=5)
    with pytest.raises(EnvError, match="camera_name='bogus'"):
        gym.make("SpaceCapture-v0", camera_name="bogus")
    with pytest.raises(EnvError, match="collision_margin=nan"):
        gym.make("SpaceCapture-v0", collision_margin=float("nan"))
    with pytest.raises(EnvError, match="divergence_speed=0"):
        gym.make("SpaceCapture-v0", divergence_speed=0)


@pytest.mark.parametrize(
    "key, value",
    [
        ("normalize_actions", "yes"),
        ("terminate_on_violation", 2),
        ("terminate_on_capture", None),
        ("enforce_joint_limits", "no"),
        ("width", "640"),
        ("width", 0),
        ("height", 1.5),
        ("max_geom", -1),
        ("render_mode", "human2"),
        ("render_mode", 3),
        ("camera_name", 3),
        ("camera_id", "0"),
        ("camera_id", -5),
        ("default_camera_config", "far"),
        ("visual_options", 3),
        ("frame_skip", "10"),
        ("model_path", 3),
        ("xml_file", 3.0),
        ("torque_limit", "x"),
        ("torque_limit", True),
        ("torque_limit", [1, 2]),
        ("torque_limit", [[50, 300, 75, 150, 75]]),
        ("torque_limit", [[1, 2], [3]]),
        ("torque_limit", [50, 300, 75, 150, "75"]),
        ("physics_dt", "0.01"),
        ("physics_dt", None),
        ("integrator", ["RK4"]),
        ("tracking_weight", "1"),
        ("tracking_weight", True),
        ("effort_weight", None),
        ("violation_penalty", "1e6"),
        ("scenario", 3),
        ("scenario", {"name": "training"}),
    ],
)
def test_a_keyword_of_the_wrong_kind_is_a_one_line_error_naming_it_and_its_value(key, value):
    from space_capture.errors import SpaceCaptureError

    with pytest.raises(SpaceCaptureError) as err:
        gym.make("SpaceCapture-v0", **{key: value})
    msg = str(err.value)
    assert "\n" not in msg and f"{key}={value!r}" in msg


@pytest.mark.parametrize(
    ("kwargs", "named"),
    [
        ({"camera_id": 2}, "camera_id=2"),  # past the model's cameras: MuJoCo ended the process at render()
        ({"camera_id": -1, "default_camera_config": {"bogus": 1}}, "'bogus'"),
        ({"camera_id": -1, "default_camera_config": {"distance": "far"}}, "'distance' = 'far'"),
        ({"camera_id": -1, "default_camera_config": {"distance": np.array(3.0)}}, "'distance' = "),
        ({"camera_id": -1, "default_camera_config": {"distance": float("nan")}}, "'distance' = nan must be finite"),
        ({"camera_id": -1, "default_camera_config": {"lookat": np.array([0, np.inf, 0])}}, "'lookat' = "),
        ({"visual_options": {999: True}}, "visual_options: 999"),
        ({"visual_options": {"x": True}}, "visual_options: 'x'"),
        ({"width": 40000, "height": 16}, "width=40000"),
    ],
)
def test_render_options_the_model_cannot_take_are_refused_at_construction_naming_them(kwargs, named):
    message = one_line_error(lambda: gym.make("SpaceCapture-v0", render_mode="rgb_array", **kwargs), EnvError)
    assert named in message


@pytest.mark.parametrize(
    "weights", [{"tracking_weight": 1e308}, {"effort_weight": 1e300}, {"violation_penalty": 1e308}]
)
def test_reward_weights_whose_failure_penalty_would_overflow_are_refused_naming_them(weights):
    ((key, value),) = weights.items()
    message = one_line_error(lambda: gym.make("SpaceCapture-v0", **weights), EnvError)
    assert f"{key}={value!r}" in message and "overflow" in message


@pytest.mark.parametrize(
    "kwargs",
    [
        {"tracking_weight": float("nan")},
        {"effort_weight": -1.0},
        {"violation_penalty": "1"},
        {"physics_dt": -0.01},
        {"integrator": "leapfrog"},
    ],
)
def test_physics_and_reward_keywords_of_a_bad_value_are_env_errors_naming_them(kwargs):
    ((key, value),) = kwargs.items()
    message = one_line_error(lambda: gym.make("SpaceCapture-v0", **kwargs), EnvError)
    assert f"{key}={value!r}" in message


@pytest.mark.parametrize("make", ["gym.make", "bare", "vector"])
def test_step_before_reset_is_gymnasiums_reset_needed_on_every_path(make):
    env: Any
    action: np.ndarray
    if make == "vector":
        env = gym.make_vec("SpaceCapture-v0", num_envs=2, vectorization_mode="vector_entry_point")
        action = np.zeros((2, 5))
    else:
        env = gym.make("SpaceCapture-v0") if make == "gym.make" else SpaceCaptureEnv()
        action = np.zeros(5)
    with pytest.raises(gym.error.ResetNeeded) as info:
        env.step(action)
    # the package's own env raises its EnvError, which Gymnasium's handlers catch too
    assert make == "gym.make" or isinstance(info.value, EnvError)
    env.close()


@pytest.mark.parametrize("make", ["single", "vector"])
def test_a_normalised_action_of_any_size_saturates_without_overflow(make):
    if make == "single":
        env: Any = gym.make("SpaceCapture-v0", normalize_actions=True)
        action = np.full(5, 1e308)
    else:
        env = gym.make_vec(
            "SpaceCapture-v0", num_envs=2, vectorization_mode="vector_entry_point", normalize_actions=True
        )
        action = np.full((2, 5), -1e308)
    env.reset(seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # numpy's overflow warning fails the test
        _, reward, _, _, info = env.step(action)
    assert np.all(np.isfinite(reward)) and np.all(info["saturated"])


def test_render_options_of_the_right_kind_are_taken():
    env = gym.make(
        "SpaceCapture-v0",
        render_mode="rgb_array",
        camera_id=-1,
        default_camera_config={"distance": 6.0, "lookat": np.array([1.0, 0.0, 0.0]), "elevation": -20.0},
        visual_options={mujoco.mjtVisFlag.mjVIS_TRANSPARENT: True},
        width=64,
        height=48,
    )
    env.reset(seed=0)
    frame = env.render()
    assert isinstance(frame, np.ndarray) and frame.shape == (48, 64, 3)


@pytest.mark.parametrize("make", ["single", "random", "vector"])
def test_reset_options_that_are_no_dict_are_a_one_line_error_naming_them(make):
    env: Any
    if make == "vector":
        env = gym.make_vec("SpaceCapture-v0", num_envs=2, vectorization_mode="vector_entry_point")
    else:
        env = gym.make("SpaceCapture-v0" if make == "single" else "SpaceCaptureRandom-v0")
    options: Any
    for options in (3, "testing", ["scenario"]):
        with pytest.raises(EnvError, match=r"options=.* must be a dict") as err:
            env.reset(options=options)
        assert "\n" not in str(err.value)
    env.reset(options={"scenario": "testing"})


def test_camera_id_alone_replaces_the_default_camera_name_and_numpy_scalars_are_accepted():
    env = unwrapped(gym.make("SpaceCapture-v0", camera_id=0, width=np.int64(320), torque_limit=np.float32(50)))
    assert env.camera_id == 0 and env.camera_name is None and env.width == 320
    np.testing.assert_array_equal(env.torque_bounds[1], np.full(5, 50.0))
    with pytest.raises(EnvError, match="give one"):
        gym.make("SpaceCapture-v0", camera_name="oblique", camera_id=0)


def test_a_model_path_that_is_no_mjcf_is_a_one_line_error_naming_it(tmp_path):
    from space_capture.errors import ModelError

    for missing in (tmp_path / "nope.xml", tmp_path):
        with pytest.raises(EnvError, match="model_path=") as err:
            gym.make("SpaceCapture-v0", model_path=str(missing))
        assert "\n" not in str(err.value) and str(missing) in str(err.value)
    bad = tmp_path / "bad.xml"
    bad.write_text("<mujoco><worldbody><body name='x'>")
    for kwargs in ({"model_path": str(bad)}, {"xml_file": str(bad)}):
        with pytest.raises(ModelError, match="MuJoCo cannot load it") as bad_err:
            gym.make("SpaceCapture-v0", **kwargs)  # type: ignore[arg-type]
        assert "\n" not in str(bad_err.value) and str(bad) in str(bad_err.value)


@pytest.mark.parametrize(
    "key, value",
    [
        ("collision_margin", -0.01),
        ("collision_margin", True),
        ("collision_margin", float("inf")),
        ("divergence_speed", float("inf")),
        ("divergence_speed", -1.0),
        ("divergence_speed", float("nan")),
    ],
)
def test_margins_and_speeds_that_would_blind_a_check_are_refused(key, value):
    with pytest.raises(EnvError, match=f"{key}={value!r}"):
        gym.make("SpaceCapture-v0", **{key: value})


def test_human_rendering_without_a_display_is_a_clear_error(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(EnvError, match="needs a display"):
        gym.make("SpaceCapture-v0", render_mode="human")


def test_rgbd_tuple_renders_colour_and_depth():
    env = gym.make("SpaceCapture-v0", render_mode="rgbd_tuple", width=64, height=48)
    env.reset()
    frame = env.render()
    assert isinstance(frame, tuple)
    rgb, depth = frame
    assert rgb.shape == (48, 64, 3) and depth.shape == (48, 64)
    env.close()


def test_fast_rendering_drops_shadows_and_reflections_and_high_keeps_the_mjcf():
    from space_capture.envs import load_model

    mjcf = load_model()
    frames = {}
    for quality in ("fast", "high"):
        env = gym.make(
            "SpaceCapture-v0",
            render_mode="rgb_array",
            width=96,
            height=72,
            camera_name="oblique",
            render_quality=quality,
        )
        env.reset(seed=0)
        frame = env.render()
        assert isinstance(frame, np.ndarray)
        frames[quality] = frame.astype(int)
        m = unwrapped(env).model
        if quality == "high":
            np.testing.assert_array_equal(m.mat_reflectance, mjcf.mat_reflectance)
            np.testing.assert_array_equal(m.light_castshadow, mjcf.light_castshadow)
            assert m.light_castshadow.any() and m.mat_reflectance.any()
        else:
            assert not m.light_castshadow.any() and not m.mat_reflectance.any()
        env.close()
    assert np.abs(frames["fast"] - frames["high"]).max() > 30  # the shadows are gone
    assert unwrapped(gym.make("SpaceCapture-v0")).render_quality == "fast"  # the default
    with pytest.raises(EnvError, match="render_quality='best'"):
        gym.make("SpaceCapture-v0", render_quality="best")


def test_reset_noise_follows_the_seed():
    env = unwrapped(gym.make("SpaceCapture-v0", reset_noise_scale=0.01))
    a, b, c = env.reset(seed=1)[0], env.reset(seed=2)[0], env.reset(seed=1)[0]
    np.testing.assert_array_equal(a, c)
    assert 0 < np.abs(a[:10] - b[:10]).max() <= 0.02
    exact = unwrapped(gym.make("SpaceCapture-v0"))
    np.testing.assert_array_equal(exact.reset(seed=1)[0], exact.reset(seed=2)[0])


def test_record_video_wrapper_writes_an_mp4(tmp_path):
    env = gym.wrappers.RecordVideo(
        gym.make("SpaceCapture-v0", render_mode="rgb_array", width=160, height=128),
        str(tmp_path / "videos"),
        episode_trigger=lambda e: True,
    )
    env.reset(seed=0)
    for _ in range(5):
        env.step(np.zeros(5))
    env.close()
    assert [p.suffix for p in (tmp_path / "videos").iterdir()] == [".mp4"]


def test_a_divergence_costs_more_than_any_continuation_could():
    env = unwrapped(gym.make("SpaceCapture-v0", scenario="training"))
    env.reset()
    env.step(np.zeros(5))
    env.data.qvel[:] = 1e6  # beyond divergence_speed: the next step diverges
    _, reward, terminated, _, info = env.step(np.zeros(5))
    assert terminated and info["diverged"]
    steps_left = env.scenario.n_steps - 2
    assert reward < -env.worst_step_cost() * steps_left
    # and the bound holds: a violating, saturating step costs less than worst_step_cost
    env.reset()
    _, r, _, _, info = env.step(np.full(5, 1000.0))
    assert -r < env.worst_step_cost()


def test_stepping_after_termination_raises_instead_of_teleporting():
    env = unwrapped(gym.make("SpaceCapture-v0", scenario="training"))
    env.reset()
    env.data.qvel[:] = 1e6
    _, _, terminated, _, _ = env.step(np.zeros(5))
    assert terminated
    with pytest.raises(EnvError, match="call reset"):
        env.step(np.zeros(5))
    env.reset()
    assert env.step(np.zeros(5))[4]["time"] == pytest.approx(0.1)


@pytest.mark.parametrize("seed", [2.5, "x", [1, 2], -1, True, np.float64(1.0)])
def test_reset_refuses_a_seed_that_is_not_a_whole_number_at_least_zero(seed):
    env = gym.make("SpaceCapture-v0")
    with pytest.raises(EnvError, match=r"^seed=.* must be None or a whole number >= 0$"):
        env.reset(seed=seed)


def test_reset_takes_a_numpy_integer_seed_as_the_same_int():
    env = gym.make("SpaceCapture-v0", reset_noise_scale=0.01)
    a, _ = env.reset(seed=np.int64(3))  # type: ignore[arg-type]
    b, _ = env.reset(seed=3)
    assert np.array_equal(a, b)


@pytest.mark.parametrize("options", [{"foo": 1}, {"scenario": "testing", "noise": "x"}, {1: 2}])
def test_reset_refuses_an_unknown_option_naming_it(options):
    env = gym.make("SpaceCapture-v0")
    with pytest.raises(EnvError, match=r"^options: unknown key\(s\) .* reset takes \['scenario'\]$"):
        env.reset(options=options)


def test_step_before_the_first_reset_is_an_error():
    env = SpaceCaptureEnv()
    with pytest.raises(EnvError, match=r"step\(\) before reset\(\)"):
        env.step(np.zeros(5))
    env.reset()
    env.step(np.zeros(5))  # and fine after it


def test_a_closed_env_refuses_reset_and_step():
    env = gym.make("SpaceCapture-v0")
    env.reset()
    env.close()
    for call in (env.reset, lambda: env.step(np.zeros(5))):
        with pytest.raises(EnvError, match="closed"):
            call()


def test_render_without_a_render_mode_warns_and_returns_none():
    env = SpaceCaptureEnv()
    env.reset()
    with pytest.warns(UserWarning, match="render_mode"):
        assert env.render() is None


@pytest.mark.parametrize("limit", [1e200, [1.0, 1.0, 1.0, 1.0, 2e9]])
def test_a_torque_limit_whose_square_would_overflow_the_reward_is_refused(limit):
    with pytest.raises(EnvError, match=r"^torque_limit=.* in \(0, 1e\+09\] \[N m\]$"):
        SpaceCaptureEnv(torque_limit=limit)


def test_the_largest_torque_limit_keeps_reward_and_j_finite():
    env = SpaceCaptureEnv(torque_limit=1e9, normalize_actions=True)
    env.reset()
    _, reward, _, _, info = env.step(np.ones(5))
    assert np.isfinite(reward) and np.isfinite(info["J"]) and np.isfinite(env.worst_step_cost())


@pytest.mark.parametrize("dt", [1e-9, 1e-300])
def test_a_physics_dt_that_would_record_too_many_steps_per_control_step_is_refused(dt):
    with pytest.raises(EnvError, match=r"^physics_dt=.* physics steps per control step, at most 100000$"):
        SpaceCaptureEnv(physics_dt=dt)


def test_a_pickled_env_draws_the_same_reset_noise_and_a_never_reset_one_still_needs_a_reset():
    env = SpaceCaptureEnv(reset_noise_scale=0.01)
    env.reset(seed=5)
    copy_ = pickle.loads(pickle.dumps(env))
    np.testing.assert_array_equal(env.reset()[0], copy_.reset()[0])
    fresh = pickle.loads(pickle.dumps(SpaceCaptureEnv()))
    with pytest.raises(EnvError, match=r"step\(\) before reset\(\)"):
        fresh.step(np.zeros(5))


@pytest.mark.parametrize(
    ("position", "margin"), [((1.98, 0.04, 1.66), 0.0), ((1.78, 0.0, 1.9), 0.0), ((2.5, 0.0, 0.0), 1.5)]
)
def test_reset_refuses_a_scenario_whose_arm_starts_within_the_collision_margin_of_the_target(position, margin):
    from space_capture.envs import load_scenario

    s = load_scenario("training").with_(target_position=position)
    env = gym.make("SpaceCapture-v0", scenario=s, collision_margin=margin)
    with pytest.raises(ScenarioError, match=r"key 'target.position' = \[.*collision_margin=") as err:
        env.reset()
    assert "\n" not in str(err.value)
    with pytest.raises(ScenarioError, match=r"target\.position"):  # the vector env resets through it too
        gym.make_vec(
            "SpaceCapture-v0", num_envs=2, vectorization_mode="vector_entry_point", scenario=s, collision_margin=margin
        ).reset(seed=0)


#: link 2 folded back over the servicer's box: 0.31 m inside it (within the eq. 35 ranges)
FOLDED_INTO_THE_SERVICER = (0.0, 0.0, 0.0, 1.5, 2.8)


def test_reset_refuses_a_q0_with_link2_inside_the_servicers_own_body_naming_q0():
    s = load_scenario("training").with_(q0=FOLDED_INTO_THE_SERVICER)
    message = one_line_error(lambda: gym.make("SpaceCapture-v0", scenario=s).reset(), ScenarioError)
    assert "key 'q0' = [0.0, 0.0, 0.0, 1.5, 2.8]" in message and "servicer's own body" in message


@pytest.mark.parametrize(
    ("q0", "joint"),
    [
        ((1.5707963267948966, np.pi / 2, 0.0, -0.3, -0.1), "servicer_pitch"),  # the Euler angles' lock
        ((1.5707963267948966, -2.0, 0.0, -0.3, -0.1), "servicer_pitch"),
        ((1.5707963267948966, -1.0, 0.0, 1.6, -0.1), "arm_joint1"),  # eq. 35
        ((1.5707963267948966, -1.0, 0.0, -0.3, -np.pi), "arm_joint2"),  # on the bound: violated at once
        ((1.5707963267948966, np.pi / 2 - 1e-12, 0.0, -0.3, -0.1), "servicer_pitch"),  # singular at once
    ],
)
@pytest.mark.parametrize("base", ["fixed", "free-floating"])
def test_reset_refuses_a_q0_outside_the_joint_ranges_naming_q0_and_the_joint(q0, joint, base):
    s = load_scenario("training").with_(q0=q0)
    message = one_line_error(lambda: gym.make("SpaceCapture-v0", scenario=s, base=base).reset(), ScenarioError)
    assert "key 'q0'" in message and f"({joint})" in message and "rad inside its range" in message
    with pytest.raises(ScenarioError, match=joint):  # the vector env resets through the same check
        gym.make_vec("SpaceCapture-v0", num_envs=2, vectorization_mode="vector_entry_point", scenario=s).reset(seed=0)


def test_a_yaw_or_roll_past_a_half_turn_is_accepted_since_they_wrap():
    s = load_scenario("training").with_(q0=(4.0, -1.0, -3.5, -0.3, -0.1))
    obs, _ = gym.make("SpaceCapture-v0", scenario=s).reset()
    assert np.all(np.isfinite(obs))


def test_reset_noise_that_would_turn_the_servicer_into_a_near_target_is_drawn_again():
    """The target 1.35 m ahead, face to face, 0.17 m clear: noise of 0.3 rad on the
    servicer's attitude turned its box into the target's in 2 of 200 draws."""
    s = load_scenario("training").with_(target_position=(1.35, 0.0, 0.0), target_euler0=(0.0, 0.0, 0.0))
    env = SpaceCaptureEnv(scenario=s, reset_noise_scale=0.3)
    checks = core.start_checks(env.model, env.idx)
    gaps = []
    for seed in range(200):
        env.reset(seed=seed)
        gaps.append(core.target_gap(env.model, env.data, checks))
    assert min(gaps) >= 0.0 and len(set(gaps)) > 100


def test_reset_noise_that_would_leave_a_joint_range_is_drawn_again():
    """A start 0.05 rad inside joint 1's bound with noise of 0.3 rad: every accepted draw
    stays inside the range (the first step would otherwise be a limit violation)."""
    s = load_scenario("training").with_(q0=(1.5707963267948966, -1.0, 0.0, np.pi / 2 - 0.05, -0.1))
    env = SpaceCaptureEnv(scenario=s, reset_noise_scale=0.3)
    lo, hi = env.model.jnt_range[env.model.joint("arm_joint1").id]
    drawn = []
    for k in range(30):
        env.reset(seed=k)
        drawn.append(env.q()[3])
    assert lo < min(drawn) and max(drawn) < hi
    assert len(set(drawn)) > 20  # the noise was applied


@pytest.mark.parametrize(
    ("position", "margin"), [((0.02, 0.83, 0.75), 0.0), ((-1.2, 0.0, 0.0), 0.0), ((-1.2, 0.0, 0.0), 0.3)]
)
def test_reset_refuses_a_target_overlapping_or_within_the_margin_of_the_servicers_body(position, margin):
    """The target box (0.5 m half size) at 1.12 m from the servicer's centre overlaps its box;
    1.2 m behind, face to face, it is 0.2 m clear: refused only with a margin of 0.3 m."""
    s = load_scenario("training").with_(target_position=position, target_euler0=(0.0, 0.0, 0.0))
    env = gym.make("SpaceCapture-v0", scenario=s, collision_margin=margin)
    if position == (-1.2, 0.0, 0.0) and margin == 0.0:
        _, info = env.reset()
        assert info["min_clearance"] > 0
        return
    message = one_line_error(lambda: env.reset(), ScenarioError)
    assert "key 'target.position'" in message and "from the servicer's own body" in message


def test_link2_passing_through_the_servicers_own_body_is_a_collision():
    """Beyond the paper: the arm cannot pass through its own spacecraft unflagged (link 2
    folding back at 2 rad/s from 0.23 m clear)."""
    s = load_scenario("training").with_(q0=(0.0, 0.0, 0.0, 1.4, 2.0), qdot0=(0.0, 0.0, 0.0, 0.0, 2.0))
    env = gym.make("SpaceCapture-v0", scenario=s)
    _, info = env.reset()
    assert info["min_clearance"] > 0.2
    collided = []
    for _ in range(3):
        _, _, _, _, info = env.step(np.zeros(5))
        collided.append(info["collided"])
    assert collided == [False, True, True] and info["min_clearance"] < -0.2 and info["reward_penalty"] < 0


def test_random_actions_never_take_link2_into_the_servicer_unflagged():
    """At every step end where link 2 is inside the servicer's box, ``collided`` is set (an RL
    agent's full-torque exploration folds the arm into its own spacecraft)."""
    env = unwrapped(gym.make("SpaceCapture-v0", normalize_actions=True))
    m, rng, inside = env.model, np.random.default_rng(3), 0
    link2, box = m.geom("link2_collision").id, m.geom("servicer_collision").id
    for seed in range(3):
        env.reset(seed=seed)
        for _ in range(30):
            _, _, term, _, info = env.step(rng.uniform(-1, 1, 5))
            if mujoco.mj_geomDistance(m, env.data, link2, box, 10.0, None) < 0 and not info["diverged"]:
                inside += 1
                assert info["collided"] and info["min_clearance"] < 0
            if term:
                break
    assert inside > 0  # the case the test is about did occur


def test_the_shipped_scenarios_start_clear_of_the_target():
    for name in ("training", "testing"):
        _, info = gym.make("SpaceCapture-v0", scenario=name).reset()
        assert info["min_clearance"] > 0.5


def test_reset_noise_that_would_start_the_arm_in_the_target_is_drawn_again_deterministically(monkeypatch):
    from space_capture.envs import capture_env, load_scenario

    s = load_scenario("training").with_(q0=(0.0, 0.0, 0.4, 0.0, 0.0), target_position=(2.6, 0.0, 0.0))
    env = SpaceCaptureEnv(scenario=s, reset_noise_scale=0.5)
    starts = [env.reset(seed=k)[1]["min_clearance"] for k in range(40)]
    assert min(starts) >= 0.0
    noisy = SpaceCaptureEnv(scenario=s, reset_noise_scale=0.5)
    assert [noisy.reset(seed=k)[1]["min_clearance"] for k in range(40)] == starts
    # one draw only: where it overlaps, the scenario's own start is taken instead
    monkeypatch.setattr(capture_env, "NOISE_DRAWS", 1)
    nominal = SpaceCaptureEnv(scenario=s).reset()[1]["min_clearance"]
    once = [SpaceCaptureEnv(scenario=s, reset_noise_scale=0.5).reset(seed=k)[1]["min_clearance"] for k in range(40)]
    assert min(once) >= 0.0 and nominal in once and once != starts


@pytest.mark.parametrize("noise", [0.0, 0.01, 0.05])
def test_a_start_inside_the_target_is_refused_whatever_the_reset_noise(noise):
    """Acceptance never depends on a draw: a scenario whose own start is inside the target is
    refused at the first reset, even where some noisy draws would be clear (an autoreset
    would otherwise fail later, mid-training)."""
    from space_capture.envs import load_scenario

    u = np.array([1.78, 0.0, 1.72]) / np.linalg.norm([1.78, 0.0, 1.72])
    s = load_scenario("training").with_(target_position=tuple(2.9 * u))  # 0.12 m inside, at the nominal start
    for seed in range(5):
        env = SpaceCaptureEnv(scenario=s, reset_noise_scale=noise)
        assert "target.position" in one_line_error(lambda env=env, seed=seed: env.reset(seed=seed), ScenarioError)
    venv = gym.make_vec(
        "SpaceCapture-v0", num_envs=2, vectorization_mode="vector_entry_point", scenario=s, reset_noise_scale=noise
    )
    with pytest.raises(ScenarioError, match=r"target\.position"):
        venv.reset(seed=0)


@pytest.mark.parametrize("env_id", ["SpaceCapture-v0", "SpaceCaptureRandom-v0"])
def test_a_gym_make_env_whose_first_reset_was_refused_resets_and_steps(env_id):
    """gym.make adds no PassiveEnvChecker by default: Gymnasium's marks its first reset
    checked before calling the env, so its first-step check failed after a refused first
    reset (the benchmark of target placements met it)."""
    bad = load_scenario("training").with_(target_position=(0.02, 0.83, 0.75))  # overlaps the servicer
    env = gym.make(env_id)
    with pytest.raises(ScenarioError):
        env.reset(options={"scenario": bad})
    env.reset(seed=0, options={"scenario": "training"})
    obs, *_ = env.step(np.zeros(5))
    assert np.all(np.isfinite(obs))
    spec = gym.make(env_id, disable_env_checker=False).spec
    assert spec is not None and spec.disable_env_checker is False  # asked for: it is there


def test_a_refused_reset_leaves_nothing_to_step_on_the_single_and_the_vector_env():
    from space_capture.envs import load_scenario

    bad = load_scenario("training").with_(target_position=(1.78, 0.0, 1.72))
    env = gym.make("SpaceCapture-v0", scenario="training")
    env.reset(seed=0)
    env.step(np.zeros(5))
    with pytest.raises(ScenarioError):
        env.reset(options={"scenario": bad})
    with pytest.raises(EnvError, match="reset"):
        env.step(np.zeros(5))
    assert unwrapped(env).scenario.target_position == (2.5, 0.0, 0.0)  # the refused one was not kept
    env.reset()
    env.step(np.zeros(5))
    venv = gym.make_vec("SpaceCapture-v0", num_envs=3, vectorization_mode="vector_entry_point")
    venv.reset(seed=0)
    venv.step(np.zeros((3, 5)))
    with pytest.raises(ScenarioError):
        venv.reset(options={"scenario": ["training", bad, "training"]})
    with pytest.raises(EnvError, match="reset"):
        venv.step(np.zeros((3, 5)))
    obs, _ = venv.reset(seed=0)  # a good reset makes it steppable again
    assert np.isfinite(venv.step(np.zeros((3, 5)))[0]).all() and np.isfinite(obs).all()


def test_max_geom_past_its_bound_is_refused_at_construction_not_at_the_first_render():
    from space_capture.envs.capture_env import MAX_GEOM

    with pytest.raises(EnvError, match=f"max_geom={10**8} must be at most {MAX_GEOM}"):
        SpaceCaptureEnv(max_geom=10**8, render_mode="rgb_array")
    assert SpaceCaptureEnv(max_geom=MAX_GEOM).unwrapped is not None


@pytest.mark.parametrize("scale", [np.float32(0.25), np.float64(0.25), 0.25, 0])
def test_reset_noise_scale_takes_numpys_numbers_too(scale):
    env = SpaceCaptureEnv(reset_noise_scale=scale)
    assert env.reset_noise_scale == float(scale)
    bad_values: tuple[Any, ...] = (np.float32(1.5), float("nan"), "0.1", True)
    for bad in bad_values:
        with pytest.raises(EnvError, match="reset_noise_scale="):
            SpaceCaptureEnv(reset_noise_scale=bad)
