"""The free-floating base: the MJCF with three slides, momentum conserved, the env's option."""

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from conftest import unwrapped

from space_capture.assets import MODEL_XML, SCENE_XML
from space_capture.controllers import make_controller
from space_capture.envs import SpaceCaptureEnv, load_model, load_scenario
from space_capture.envs import floating as F
from space_capture.envs.observation import OBS_DIM, OBS_DIM_FLOATING, SLICES, markdown_table
from space_capture.errors import ModelError, ScenarioError


def test_free_floating_model_keeps_every_name_and_hinge_and_adds_three_unactuated_slides_first():
    fixed = mujoco.MjModel.from_xml_path(str(SCENE_XML))
    ff = F.compile_model(SCENE_XML, "free-floating")
    assert ff.nq == fixed.nq + 3 and ff.nv == fixed.nv + 3 and ff.nu == fixed.nu
    assert [ff.joint(i).name for i in range(3)] == list(F.BASE_JOINTS)
    assert all(ff.jnt_type[i] == mujoco.mjtJoint.mjJNT_SLIDE for i in range(3))
    np.testing.assert_array_equal(ff.jnt_axis[:3], np.eye(3))
    for i in range(fixed.njnt):
        j = ff.joint(fixed.joint(i).name).id
        for attr in ("jnt_type", "jnt_axis", "jnt_pos", "jnt_range", "jnt_limited"):
            np.testing.assert_array_equal(getattr(ff, attr)[j], getattr(fixed, attr)[i], err_msg=attr)
    for i in range(fixed.nu):  # every motor drives the joint of the same name
        a = ff.actuator(fixed.actuator(i).name).id
        assert ff.joint(ff.actuator_trnid[a, 0]).name == fixed.joint(fixed.actuator_trnid[i, 0]).name
    slides = set(range(3))
    assert not slides & set(ff.actuator_trnid[:, 0].tolist())
    for name in ("body_mass", "body_inertia", "body_pos", "body_ipos", "site_pos"):
        np.testing.assert_array_equal(getattr(ff, name), getattr(fixed, name), err_msg=name)
    for i in range(fixed.ngeom):  # the same geoms, plus the start marks in the world
        g = ff.geom(fixed.geom(i).name).id
        np.testing.assert_array_equal(ff.geom_size[g], fixed.geom_size[i])
        assert ff.geom_bodyid[g] == fixed.geom_bodyid[i] and ff.geom_group[g] == fixed.geom_group[i]
    marks = [ff.geom(i).name for i in range(ff.ngeom) if ff.geom(i).name.startswith("base_start")]
    assert len(marks) == ff.ngeom - fixed.ngeom == 3
    assert all(ff.geom_bodyid[ff.geom(n).id] == 0 and ff.geom_contype[ff.geom(n).id] == 0 for n in marks)
    np.testing.assert_array_equal(ff.key_qpos[0], np.concatenate([np.zeros(3), fixed.key_qpos[0]]))


def test_unknown_base_is_a_one_line_model_error_naming_the_value():
    with pytest.raises(ModelError, match=r"base='floating'.*\['fixed', 'free-floating'\]"):
        F.compile_model(MODEL_XML, "floating")
    with pytest.raises(ModelError, match="base='orbit'"):
        SpaceCaptureEnv("training", base="orbit")


def test_base_indices_refuse_a_fixed_model():
    with pytest.raises(ModelError, match="no free-floating base"):
        F.BaseIndices.from_model(load_model(scene=False))


def _episode(physics_dt, scenario="training", controller="clik"):
    """Whole episode with the controller acting: max |p|, max arm momentum, COM drift, base path."""
    env = SpaceCaptureEnv(scenario, base="free-floating", physics_dt=physics_dt)
    ctrl = make_controller(controller, base="free-floating")
    obs, _ = env.reset()
    ctrl.reset(env.scenario)
    m, d, b = env.model, env.data, env.base_idx
    assert b is not None
    arm = [m.body("link1").id, m.body("link2").id]
    com0 = d.subtree_com[b.body].copy()
    p_err = p_arm = com_drift = 0.0
    base = [obs[SLICES["base_pos"]].copy()]
    for _ in range(env.horizon):  # the bare env never truncates itself
        obs, _, term, _, _ = env.step(ctrl(obs))
        p_err = max(p_err, float(np.linalg.norm(F.linear_momentum(m, d, b))))
        p_arm = max(p_arm, float(np.linalg.norm(F.arm_momentum(m, d, arm))))
        com_drift = max(com_drift, float(np.linalg.norm(d.subtree_com[b.body] - com0)))
        base.append(obs[SLICES["base_pos"]].copy())
        if term:
            break
    env.close()
    return p_err, p_arm, com_drift, np.array(base)


@pytest.fixture(scope="module")
def episodes():
    return {dt: _episode(dt) for dt in (0.01, 0.005)}


def test_momentum_is_conserved_to_1e_6_of_the_arms_with_clik_acting(episodes):
    p_err, p_arm, _, _ = episodes[0.01]
    assert p_arm > 1.0  # the arm really moves [kg m/s]
    assert p_err < 1e-6 * p_arm


def test_halving_the_physics_step_cuts_the_momentum_error_at_least_4x(episodes):
    assert episodes[0.005][0] * 4 <= episodes[0.01][0]


def test_the_systems_centre_of_mass_stays_fixed(episodes):
    _, _, drift, base = episodes[0.01]
    travel = np.max(np.linalg.norm(base - base[0], axis=1))
    assert drift < 1e-6 * travel


def test_the_base_moves_at_least_1_cm_in_the_training_scenario(episodes):
    base = episodes[0.01][3]
    np.testing.assert_array_equal(base[0], 0.0)
    assert np.max(np.linalg.norm(base, axis=1)) >= 0.01


def test_an_episode_starts_with_zero_linear_momentum_even_when_the_arm_moves():
    s = load_scenario("training").with_(qdot0=(0.1, -0.2, 0.05, 0.3, -0.4))
    env = SpaceCaptureEnv(s, base="free-floating")
    obs, _ = env.reset()
    assert env.base_idx is not None
    p = F.linear_momentum(env.model, env.data, env.base_idx)
    assert np.linalg.norm(obs[SLICES["base_vel"]]) > 1e-3  # the base moves against the arm
    assert np.linalg.norm(p) < 1e-10


def test_free_floating_observation_appends_base_position_and_velocity():
    env = SpaceCaptureEnv("training", base="free-floating")
    obs, _ = env.reset()
    assert obs.shape == env.observation_space.shape == (OBS_DIM_FLOATING,)
    for _ in range(5):
        obs, *_ = env.step(np.array([0.0, 0.0, 0.0, 80.0, -60.0]))
    assert env.base_idx is not None
    np.testing.assert_array_equal(obs[SLICES["base_pos"]], env.data.qpos[env.base_idx.qpos])
    np.testing.assert_array_equal(obs[SLICES["base_vel"]], env.data.qvel[env.base_idx.dof])
    assert np.linalg.norm(obs[SLICES["base_vel"]]) > 0  # the arm's torque pushed the base
    fixed = SpaceCaptureEnv("training")
    assert fixed.reset()[0].shape == (OBS_DIM,)


def test_env_docstring_documents_the_free_floating_rows():
    assert markdown_table("free-floating") in (SpaceCaptureEnv.__doc__ or "").replace("\n    ", "\n")


def test_gym_make_takes_base_and_the_scenarios_base_is_the_default(tmp_path):
    env = gym.make("SpaceCapture-v0", base="free-floating")
    assert unwrapped(env).base == "free-floating"
    assert env.reset()[0].shape == (OBS_DIM_FLOATING,)
    path = tmp_path / "ff.toml"
    path.write_text(load_scenario("training").with_(base="free-floating").to_toml())
    assert SpaceCaptureEnv(str(path)).base == "free-floating"
    assert SpaceCaptureEnv(str(path), base="fixed").base == "fixed"  # the argument wins
    assert SpaceCaptureEnv("training").base == "fixed"


def test_reset_to_a_scenario_of_another_base_is_refused_unless_the_env_fixed_the_base():
    s = load_scenario("training").with_(base="free-floating")
    with pytest.raises(ScenarioError, match=r"servicer\.base"):
        SpaceCaptureEnv("training").reset(options={"scenario": s})
    assert SpaceCaptureEnv("training", base="fixed").reset(options={"scenario": s})[0].shape == (OBS_DIM,)


def test_the_free_floating_env_pickles_with_its_base_and_state():
    import pickle

    env = SpaceCaptureEnv("training", base="free-floating")
    env.reset()
    for _ in range(3):
        env.step(np.array([0.0, 0.0, 0.0, 50.0, -50.0]))
    copy = pickle.loads(pickle.dumps(env))
    assert copy.base == "free-floating"
    np.testing.assert_array_equal(copy.data.qpos, env.data.qpos)
    np.testing.assert_array_equal(copy._get_obs(), env._get_obs())


def test_gymnasiums_env_checker_accepts_the_free_floating_env():
    from gymnasium.utils.env_checker import check_env

    check_env(SpaceCaptureEnv("training", base="free-floating", normalize_actions=True), skip_render_check=True)


@pytest.mark.parametrize("base", ["fixed", "free-floating"])
def test_compile_model_copies_one_cached_compile_and_a_change_to_a_copy_stays_in_it(base):
    first, second = F.compile_model(SCENE_XML, base), F.compile_model(SCENE_XML, base)
    assert first is not second
    reference = (
        F.free_floating_spec(SCENE_XML).compile() if base != "fixed" else mujoco.MjModel.from_xml_path(str(SCENE_XML))
    )
    for name in ("body_mass", "body_inertia", "jnt_range", "actuator_ctrlrange", "qpos0"):
        np.testing.assert_array_equal(getattr(first, name), getattr(reference, name))
    first.body_mass[:] = 0.0
    first.opt.timestep = 0.5
    assert np.all(second.body_mass == reference.body_mass) and second.opt.timestep == reference.opt.timestep
    assert np.all(F.compile_model(SCENE_XML, base).body_mass == reference.body_mass)


def test_compile_model_recompiles_when_the_mjcf_changes(tmp_path):
    xml = tmp_path / "scene.xml"
    xml.write_text(
        '<mujoco><worldbody><body name="b"><inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/>'
        "<freejoint/></body></worldbody></mujoco>"
    )
    assert F.compile_model(xml).body_mass[1] == 1.0
    xml.write_text(xml.read_text().replace('mass="1"', 'mass="2.5"'))
    assert F.compile_model(xml).body_mass[1] == 2.5


@pytest.mark.parametrize("base", ["fixed", "free-floating"])
def test_compile_model_turns_a_missing_or_broken_mjcf_into_a_one_line_model_error(tmp_path, base):
    bad = tmp_path / "bad.xml"
    bad.write_text("<mujoco><worldbody><body name='x'>")
    for path, why in ((tmp_path / "nope.xml", "no such file"), (tmp_path, "no such file"), (bad, "cannot load it")):
        with pytest.raises(ModelError, match=why) as err:
            F.compile_model(path, base)
        assert "\n" not in str(err.value) and str(path) in str(err.value)
