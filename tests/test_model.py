"""The MJCF holds the paper's constants (Table 3, eq. 35) under its public names."""

import mujoco
import numpy as np
import pytest

from space_capture.assets import ASSETS_DIR, MODEL_XML
from space_capture.envs import PAPER_JOINTS, Indices, PhysicalParameters, load_model
from space_capture.errors import ModelError


def test_public_names_exist_in_the_model():
    m = load_model()
    for j in PAPER_JOINTS:
        assert m.joint(j).type == mujoco.mjtJoint.mjJNT_HINGE
    for b in ("servicer", "link1", "link2", "target"):
        m.body(b)
    for s in ("end_effector", "capture_point"):
        m.site(s)


def test_table3_constants_read_back_from_the_model():
    p = PhysicalParameters.from_model(load_model())
    assert p.rho == (0.5, 0.5, 0.5, 0.5)
    assert p.mass == (250.0, 25.0, 25.0, 180.0)
    np.testing.assert_array_equal(p.inertia, [[25] * 3, [2.5] * 3, [2.5] * 3, [18] * 3])
    np.testing.assert_array_equal(p.target_position, [2.5, 0, 0])


def test_arm_ranges_are_eq35_and_not_enforced_by_default():
    m = load_model()
    p = PhysicalParameters.from_model(m)
    np.testing.assert_allclose(p.q_range[3], [-np.pi / 2, np.pi / 2])
    np.testing.assert_allclose(p.q_range[4], [-np.pi, np.pi])
    assert not m.jnt_limited.any()


def test_model_is_zero_gravity_rk4_with_explicit_inertials():
    m = load_model()
    np.testing.assert_array_equal(m.opt.gravity, 0.0)
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    text = MODEL_XML.read_text()
    assert text.count("<inertial") == text.count("<body ")
    assert 'angle="radian"' in text


def test_collision_geoms_exclude_the_end_effector_tool():
    m = load_model()
    idx = Indices.from_model(m)
    names = {m.geom(g).name for g in idx.arm_geoms}
    assert names == {"link1_collision", "link2_collision"}
    assert [m.geom(g).name for g in idx.target_geoms] == ["target_collision"]


def test_home_keyframe_is_the_training_start():
    m = load_model()
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
    idx = Indices.from_model(m)
    np.testing.assert_allclose(d.qpos[idx.qpos], [np.pi / 2, -np.pi / 3, 0, -0.3, -0.1])


def test_missing_public_name_raises_model_error(tmp_path):
    bad = tmp_path / "bad.xml"
    bad.write_text(MODEL_XML.read_text().replace('name="capture_point"', 'name="hatch"'))
    with pytest.raises(ModelError, match="capture_point"):
        load_model(path=bad)


def test_assets_readme_maps_every_paper_symbol():
    text = (ASSETS_DIR / "README.md").read_text()
    for symbol in ("rho_0", "rho_1", "rho_2", "rho_3", "m_0", "I_0", "r_T", "theta_1", "theta_2"):
        assert symbol in text
