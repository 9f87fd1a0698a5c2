"""CLIK (eqs. 24-30): null-space projections, exact Jdot+, convergence, failure modes."""

import gymnasium as gym
import numpy as np
import pytest
from conftest import unwrapped

from space_capture.controllers import CLIK, FISCLIK, SingularJacobianError
from space_capture.envs import load_scenario
from space_capture.envs.observation import Observation
from space_capture.errors import ControllerError
from space_capture.rollout import rollout


def _random_obs(rng, env):
    obs, _ = env.reset()
    for _ in range(rng.integers(1, 6)):
        obs, *_ = env.step(rng.normal(scale=20.0, size=5))
    return obs


def test_null_space_projection_and_secondary_acceleration_leave_the_task_alone(rng):
    env = unwrapped(gym.make("SpaceCapture-v0", scenario="testing"))
    ctrl = CLIK()
    for _ in range(10):
        o = Observation.parse(_random_obs(rng, env))
        _, qdd_s = ctrl.accelerations(o)
        ctrl.own.set_state(o.q, o.qdot)
        J, Jdot = ctrl.own.ee_jacobian(), ctrl.own.ee_jacobian_dot()
        pinv, _ = ctrl.pseudo_inverse(J, Jdot)
        np.testing.assert_allclose(J @ (np.eye(5) - pinv @ J), 0.0, atol=1e-12)
        assert np.abs(J @ qdd_s).max() <= 1e-9 * max(1.0, np.abs(qdd_s).max())
        assert np.abs(qdd_s).max() > 1e-6  # the secondary task is active


def test_pseudo_inverse_rate_matches_finite_difference(rng):
    ctrl = CLIK()
    q, qd = np.array([1.5, -1.0, 0.1, -0.4, -0.6]), rng.normal(scale=0.4, size=5)
    h = 1e-6

    def pinv_at(qq):
        ctrl.own.set_state(qq, qd)
        return ctrl.pseudo_inverse(ctrl.own.ee_jacobian(), ctrl.own.ee_jacobian_dot())

    fd = (pinv_at(q + h * qd)[0] - pinv_at(q - h * qd)[0]) / (2 * h)
    np.testing.assert_allclose(pinv_at(q)[1], fd, atol=1e-6)


def test_lambda_dot_matches_the_change_of_lambda_along_the_motion():
    import mujoco

    from space_capture.rotations import quat_to_matrix

    env = unwrapped(gym.make("SpaceCapture-v0", scenario="testing", physics_dt=0.001))
    obs, _ = env.reset()
    for _ in range(5):
        obs, *_ = env.step(np.zeros(5))
    ctrl = CLIK()
    o = Observation.parse(obs)
    ctrl.accelerations(o)
    diag = ctrl.diagnostics
    h = 1e-3
    env.data.ctrl[:] = 0.0
    mujoco.mj_step(env.model, env.data)  # zero torque: qdd is O(1), so q(t+h) = q + h qdot + O(h^2)
    mujoco.mj_forward(env.model, env.data)
    o1 = Observation.parse(env._get_obs())
    ops, _ = ctrl.objectives.target_ops(o1.target_position, quat_to_matrix(o1.target_quat), o1.target_omega)
    lam1 = -ctrl.objectives.gradient(o1.q, diag["p"], ops[diag["op_index"]], diag["w"])
    np.testing.assert_allclose((lam1 - diag["lambda"]) / h, diag["lambda_dot"], rtol=0.02, atol=1e-5)
    assert np.abs(diag["lambda_dot"]).max() > 1e-4


def test_clik_converges_on_a_static_target():
    s = load_scenario("training").with_(name="static", target_omega0=(0.0, 0.0, 0.0), target_euler0=(0.0, -0.4, 0.0))
    env = gym.make("SpaceCapture-v0", scenario=s)
    r = rollout(env, CLIK())
    assert r.error[0] > 1.0
    assert r.final_error_m < 2e-3 and r.success


@pytest.mark.parametrize("name", ["clik", "clik-tuned", "fis-clik"])
@pytest.mark.parametrize("scenario", ["training", "testing"])
def test_every_controller_captures_on_the_paper_scenarios(name, scenario):
    from space_capture.controllers import make_controller

    r = rollout(gym.make("SpaceCapture-v0", scenario=scenario), make_controller(name))
    assert r.success, r.summary()
    assert not (r.collided or r.joint_limit_violated or r.diverged)


@pytest.mark.parametrize("scenario", ["training", "testing"])
def test_hand_designed_fis_clik_spends_less_effort_than_clik(scenario):
    from space_capture.controllers import hand_designed_lambda

    env = gym.make("SpaceCapture-v0", scenario=scenario)
    assert rollout(env, FISCLIK(hand_designed_lambda())).J < rollout(env, CLIK()).J


def test_shipped_trained_lambda_beats_clik_on_its_training_scenario():
    env = gym.make("SpaceCapture-v0", scenario="training")
    assert rollout(env, FISCLIK()).J < rollout(env, CLIK()).J


def test_singular_jacobian_raises_unless_damped():
    ctrl = CLIK()
    J = np.array([[1.0, 0, 0, 0, 0], [2.0, 0, 0, 0, 0], [0, 0, 1.0, 0, 0]])
    with pytest.raises(SingularJacobianError, match="singular"):
        ctrl.pseudo_inverse(J, np.zeros((3, 5)))
    damped = CLIK(damping=0.05)
    pinv, pdot = damped.pseudo_inverse(J, np.zeros((3, 5)))
    assert np.all(np.isfinite(pinv)) and np.all(np.isfinite(pdot))


def test_stretched_arm_is_reported_not_nan(rng):
    # Arm straight along the servicer's radius: J loses rank (module docstring).
    s = load_scenario("training").with_(q0=(0.0, 0.5, 0.0, 0.0, 0.0))
    env = gym.make("SpaceCapture-v0", scenario=s)
    obs, _ = env.reset()
    with pytest.raises(SingularJacobianError):
        CLIK()(obs)
    tau = CLIK(damping=0.05)(obs)
    assert np.all(np.isfinite(tau))
    r = rollout(env, CLIK(), catch_errors=True)
    assert r.diverged and r.failure is not None and "singular" in r.failure


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"kp": -1.0}, "kp"),
        ({"kd": [1.0, np.nan, 1.0]}, "kd"),
        ({"kn": [1.0, 2.0]}, "kn"),
        ({"p": 0.0}, "p"),
        ({"w": -0.1}, "w"),
        ({"damping": -1.0}, "damping"),
        ({"fd_step": 1.0}, "fd_step"),
        ({"kp": "x"}, "kp"),
        ({"kd": [1.0, "fast", 1.0]}, "kd"),
        ({"damping": "x"}, "damping"),
        ({"damping": 1e7}, "damping"),  # past MAX_DAMPING: (J J^T)'s inverse would overflow
        ({"singular_threshold": None}, "singular_threshold"),
        ({"fd_step": None}, "fd_step"),
        ({"kp": "4"}, "kp"),  # a number's string, which float() took
        ({"kp": True}, "kp"),
        ({"w": ["a"] * 6}, "w"),  # a bare ValueError before
        ({"w": [[0.1, 0.1], [0.1]]}, "w"),
        ({"w": -np.ones((3, 2))}, "w"),  # an array's repr spans lines: the message must not
    ],
)
def test_bad_gains_are_rejected_at_construction(kwargs, name):
    with pytest.raises(ControllerError, match=name) as err:
        CLIK(**kwargs)
    assert "\n" not in str(err.value)


def test_controller_rejects_a_bad_observation():
    with pytest.raises(ControllerError, match="shape"):
        CLIK()(np.zeros(7))
    for bad in ("x", [[1.0, 2.0], [3.0]]):
        with pytest.raises(ControllerError, match=r"observation=.*must be numbers") as err:
            CLIK()(bad)
        assert "\n" not in str(err.value)
    with pytest.raises(ControllerError, match="shape"):
        CLIK()(None)
    with pytest.raises(ControllerError, match=r"observation=.*must be numbers"):  # no imaginary part dropped
        CLIK()(np.zeros(35, dtype=complex))


def test_overflowing_torques_are_a_one_line_error_one_row_or_many():
    env = gym.make("SpaceCapture-v0", scenario="training")
    obs, _ = env.reset(seed=0)
    ctrl = CLIK(kp=1e308)  # a gain that overflows the law's arithmetic
    with pytest.raises(ControllerError, match="non-finite torques") as err:
        ctrl(obs)
    assert "\n" not in str(err.value)
    tau = ctrl(np.stack([obs, obs]))
    assert np.isnan(tau).all()
    assert all(e.startswith("ControllerError: clik: non-finite torques") and "\n" not in e for e in ctrl.row_errors)


@pytest.mark.parametrize("scenario", [3, "training", [load_scenario("training"), "testing"]])
def test_reset_refuses_what_is_not_a_scenario(scenario):
    with pytest.raises(ControllerError, match=r"^reset: scenario=.* must be None, a Scenario or a list of them"):
        CLIK().reset(scenario)


@pytest.mark.parametrize("key", ["lambda_path", "weights_path"])
def test_make_controller_refuses_a_file_argument_that_is_no_path(key):
    from space_capture.controllers import make_controller

    with pytest.raises(ControllerError, match=rf"^{key}=3 must be a file path or a shipped name$"):
        make_controller("clik", **{key: 3})  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("name", "kwargs", "fragment"),
    [
        ("clik", {"foo": 1}, "controller 'clik': unknown option(s) ['foo']; its options: ['base', "),
        ("clik", {"rate_scale": 0.4}, "controller 'clik': unknown option(s) ['rate_scale']"),
        ("fis-clik", {"foo": 1}, "controller 'fis-clik': unknown option(s) ['foo']"),
        ("zero", {"kp": 1.0}, "controller 'zero' takes no options, got ['kp']"),
        ("zero", {"base": "bogus"}, "controller base='bogus': unknown base"),
        ("zero", {"jacobian": "bogus"}, "jacobian='bogus': choose one of ['generalized', 'fixed']"),
        ("fis-clik", {"lambda_path": "paper_protocol", "lam": None}, "give lambda_path or lam, not both"),
    ],
)
def test_make_controller_names_an_option_its_controller_does_not_take(name, kwargs, fragment):
    from space_capture.controllers import make_controller
    from space_capture.errors import SpaceCaptureError

    with pytest.raises(SpaceCaptureError) as err:
        make_controller(name, **kwargs)
    assert fragment in str(err.value) and "\n" not in str(err.value)
    fis = make_controller("fis-clik", rate_scale=0.4)
    assert isinstance(fis, FISCLIK) and fis.rate_scale == 0.4  # FIS+CLIK's own options pass


@pytest.mark.parametrize("how", ["pickle", "deepcopy"])
def test_a_used_controller_copied_controls_as_the_original(how):
    import copy
    import pickle

    env = gym.make("SpaceCapture-v0", scenario="training")
    ctrl = FISCLIK()
    first = rollout(env, ctrl)
    twin = pickle.loads(pickle.dumps(ctrl)) if how == "pickle" else copy.deepcopy(ctrl)
    assert rollout(env, twin).J == first.J == rollout(env, ctrl).J


def _narrowing_matches(make, n: int = 3, keep=(2, 0)) -> None:
    """A controller narrowed to rows ``keep`` mid-episode gives those rows the torques a twin
    of the whole batch gives them, and the whole controller keeps its n rows."""
    from space_capture.envs.generator import random_suite
    from space_capture.envs.vector_env import SpaceCaptureVectorEnv

    scen = list(random_suite(n, 9, feasible=False))
    venv = SpaceCaptureVectorEnv(n, nthread=0)
    whole, twin = make(n), make(n)  # the twin runs on: a narrowed copy shares its rows' trajectories
    for c in (whole, twin):
        c.reset(scen)
    obs, _ = venv.reset(options={"scenario": scen})
    part, rows = whole, list(range(n))
    for step in range(6):
        tau = twin(obs)
        if step == 2:
            part, rows = whole.narrowed(list(keep)), list(keep)
        np.testing.assert_array_equal(part(obs[rows]), tau[rows])
        obs, *_ = venv.step(tau)
    assert part is not whole and whole(obs).shape == (n, 5)  # the whole one still takes all n rows


def test_narrowed_clik_keeps_its_rows_weights_and_trajectories():
    def make(n):  # per-row weights, as the GA's clik-weights problem sets them
        rng = np.random.default_rng(4)
        ctrl = CLIK(trajectory="predictive")
        ctrl.p, ctrl.w = rng.uniform(0.5, 2.0, (n, 5)), rng.uniform(0.01, 0.1, (n, 3, 2))
        return ctrl

    _narrowing_matches(make)


def test_narrowed_fis_clik_keeps_its_rows_lambda():
    from space_capture.controllers import genes as G

    def make(n):
        rng = np.random.default_rng(6)
        lams = G.LOWER + rng.random((n, G.N_GENES)) * (G.UPPER - G.LOWER)
        lams[:, G.INTEGER] = np.round(lams[:, G.INTEGER])
        return FISCLIK(lams, trajectory="predictive")

    _narrowing_matches(make)
