"""Batched controllers: one (n, 35) call equals n single calls, row by row, to 1e-9."""

from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from space_capture.controllers import CLIK, FISCLIK, SingularJacobianError, make_controller
from space_capture.controllers import genes as G
from space_capture.controllers.fis import FISBank, systems_from_lambda
from space_capture.envs import envelope_suite, load_scenario, random_suite
from space_capture.errors import ControllerError, FISError, LambdaError
from space_capture.train.problems import get_problem


def _random_lambda(rng):
    lam = G.LOWER + rng.random(G.N_GENES) * (G.UPPER - G.LOWER)
    lam[G.INTEGER] = np.round(lam[G.INTEGER])
    return lam


def _side_by_side(make, scenarios, batch, steps, **env_kwargs):
    """Step one env per scenario with n single controllers and the batched one on the same
    observations; return the largest torque difference and the number of steps compared."""
    envs = [gym.make("SpaceCapture-v0", scenario=s, **env_kwargs) for s in scenarios]
    singles = [make(i) for i in range(len(scenarios))]
    obs = np.array([env.reset()[0] for env in envs])
    for ctrl, s in zip(singles, scenarios, strict=True):
        ctrl.reset(s)
    batch.reset(list(scenarios))
    worst, done = 0.0, 0
    for _ in range(steps):
        tau = np.array([ctrl(o) for ctrl, o in zip(singles, obs, strict=True)])
        tau_b = batch(obs)
        assert batch.row_errors == [None] * len(envs)
        worst = max(worst, float(np.max(np.abs(tau_b - tau) / (1.0 + np.abs(tau)))))
        for ctrl in singles[:1]:  # the single diagnostics are the batch's first row
            for key in ("cp_op_distances", "x_d", "lambda"):
                np.testing.assert_allclose(batch.diagnostics[key][0], ctrl.diagnostics[key], atol=1e-9)
            assert batch.diagnostics["phase"][0] == ctrl.diagnostics["phase"]
        out = [env.step(t) for env, t in zip(envs, tau, strict=True)]
        done += 1
        if any(o[2] or o[3] for o in out):
            break
        obs = np.array([o[0] for o in out])
    return worst, done


def test_fis_clik_with_a_lambda_per_row_equals_single_controllers_on_paper_and_random_scenarios():
    rng = np.random.default_rng(3)
    scenarios = [load_scenario("training"), load_scenario("testing"), *random_suite(3, seed=11)]
    lams = np.array([_random_lambda(rng) for _ in scenarios])
    batch = FISCLIK(lams)
    worst, steps = _side_by_side(lambda i: FISCLIK(lams[i]), scenarios, batch, 50)
    assert steps == 50 and worst < 1e-9


def test_clik_with_weights_per_row_equals_single_controllers():
    rng = np.random.default_rng(4)
    scenarios = [load_scenario("testing"), *random_suite(2, seed=12)]
    genes = np.array([[rng.uniform(g.low, g.high) for g in G.CLIK_WEIGHT_GENES] for _ in scenarios])
    problem = get_problem("clik-weights")
    batch = CLIK()
    problem.apply(batch, genes)
    assert batch.p.shape == (3, 5) and np.shape(batch.w) == (3, 3, 2)  # (CLIK.w is typed 3x2)

    def single(i):
        ctrl = CLIK()
        problem.apply(ctrl, genes[i])
        return ctrl

    worst, steps = _side_by_side(single, scenarios, batch, 50)
    assert steps == 50 and worst < 1e-9


@pytest.mark.parametrize("name", ["clik", "fis-clik"])
def test_predictive_trajectory_rows_plan_alone_and_equal_single_controllers(name):
    scenarios = envelope_suite(3, seed=5)
    batch = make_controller(name, trajectory="predictive")
    assert isinstance(batch, CLIK)
    worst, steps = _side_by_side(lambda i: make_controller(name, trajectory="predictive"), scenarios, batch, 120)
    assert steps > 60 and worst < 1e-9
    phases = {p for p in batch.diagnostics["phase"]}
    assert len(batch.diagnostics["phase"]) == 3 and phases <= {
        "hold",
        "transfer",
        "align",
        "dock",
        "track",
        "retreat",
        "withdraw",
    }


@pytest.mark.parametrize("jacobian", ["generalized", "fixed"])
def test_free_floating_rows_equal_single_controllers(jacobian):
    scenarios = [load_scenario("training"), *random_suite(2, seed=13)]
    kwargs = {"base": "free-floating", "jacobian": jacobian}
    worst, steps = _side_by_side(lambda i: FISCLIK(**kwargs), scenarios, FISCLIK(**kwargs), 30, base="free-floating")
    assert steps == 30 and worst < 1e-9


def test_one_scenario_serves_any_number_of_rows():
    env = gym.make("SpaceCapture-v0", scenario="training")
    obs, _ = env.reset()
    ctrl = FISCLIK()
    ctrl.reset(load_scenario("training"))
    tau = ctrl(np.stack([obs, obs, obs]))
    single = FISCLIK()
    single.reset(load_scenario("training"))
    assert tau.shape == (3, 5)
    np.testing.assert_allclose(tau, np.broadcast_to(single(obs), (3, 5)), rtol=1e-12, atol=1e-12)
    assert ctrl.diagnostics["cp_op_distances"].shape == (3, 3, 2) and ctrl.diagnostics["x_d"].shape == (3, 3)


def test_a_singular_row_gives_nan_torques_and_a_row_error_not_an_exception():
    stretched = load_scenario("training").with_(q0=(0.0, 0.5, 0.0, 0.0, 0.0))
    good = gym.make("SpaceCapture-v0", scenario="training").reset()[0]
    bad = gym.make("SpaceCapture-v0", scenario=stretched).reset()[0]
    nan_obs = good.copy()
    nan_obs[12] = np.nan
    ctrl = CLIK()
    tau = ctrl(np.stack([good, bad, nan_obs, good]))
    assert np.isnan(tau[1]).all() and np.isnan(tau[2]).all()
    assert ctrl.row_errors[0] is None and ctrl.row_errors[3] is None
    assert ctrl.row_errors[1].startswith("SingularJacobianError: ") and "singular" in ctrl.row_errors[1]
    assert ctrl.row_errors[2].startswith("ControllerError: ") and "non-finite" in ctrl.row_errors[2]
    np.testing.assert_allclose(tau[0], CLIK()(good), rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(tau[0], tau[3])
    with pytest.raises(SingularJacobianError, match="singular"):  # one observation still raises
        CLIK()(bad)
    with pytest.raises(ControllerError, match="non-finite"):
        CLIK()(nan_obs)


@pytest.mark.parametrize("trajectory", ["direct", "predictive"])
def test_an_observation_no_env_gives_is_a_row_error_not_a_crash_inside(trajectory):
    """A zero quaternion, or values past the observation bound: before, the predictive
    trajectory raised an AssertionError or an OverflowError from deep inside."""
    from space_capture.controllers import make_controller

    good = gym.make("SpaceCapture-v0", scenario="training").reset()[0]
    ctrl: Any = make_controller("clik", trajectory=trajectory)
    for bad, fragment in ((np.zeros(35), "target_quat is no attitude"), (np.full(35, 1e300), "past")):
        ctrl.reset(load_scenario("training"))
        with pytest.raises(ControllerError, match=fragment):
            ctrl(bad)
        ctrl.reset([load_scenario("training")] * 2)
        tau = ctrl(np.stack([good, bad]))
        assert np.isfinite(tau[0]).all() and np.isnan(tau[1]).all() and fragment in ctrl.row_errors[1]


def test_bad_shapes_and_mismatched_rows_are_refused():
    obs = gym.make("SpaceCapture-v0", scenario="training").reset()[0]
    with pytest.raises(ControllerError, match="shape"):
        CLIK()(np.zeros((2, 7)))
    rng = np.random.default_rng(0)
    ctrl = FISCLIK(np.array([_random_lambda(rng) for _ in range(3)]))
    with pytest.raises(ControllerError, match="3 Lambda rows for 2"):
        ctrl(np.stack([obs, obs]))
    clik = CLIK()
    clik.p = np.ones((4, 5))
    with pytest.raises(ControllerError, match="p has shape"):
        clik(np.stack([obs, obs]))
    planned = make_controller("clik", trajectory="predictive")
    assert isinstance(planned, CLIK)  # whose reset takes one scenario per row
    planned.reset([load_scenario("training")] * 2)
    with pytest.raises(ControllerError, match="reset"):
        planned(np.stack([obs, obs, obs]))


def test_lambda_and_gene_rows_are_validated_row_by_row():
    lam = np.stack([G.LOWER, G.LOWER])
    lam[1, 0] = 99.0
    with pytest.raises(LambdaError, match=r"lam\[1\]"):
        FISCLIK(lam)
    genes = np.ones((2, 11)) * 0.05
    genes[1, 0] = -1.0
    with pytest.raises(LambdaError):
        get_problem("clik-weights").apply(CLIK(), genes)


def test_a_bank_of_systems_equals_each_system_alone():
    rng = np.random.default_rng(7)
    systems = [systems_from_lambda(_random_lambda(rng))[1] for _ in range(4)]
    bank = FISBank.stack(systems)
    x1, x2 = rng.uniform(-1, 2, (4, 6)), rng.uniform(-1, 2, (4, 6))
    out = bank(x1, x2)
    for i, f in enumerate(systems):
        np.testing.assert_array_equal(out[i], f(x1[i], x2[i]))
    with pytest.raises(FISError, match="need"):
        bank(x1[:3], x2[:3])


@pytest.mark.parametrize("per_row", [True, False])
def test_banks_inferred_together_equal_each_bank_alone_bit_for_bit(per_row, monkeypatch):
    from space_capture.controllers import fis_jit
    from space_capture.controllers.fis import infer_together

    monkeypatch.setattr(fis_jit, "ENABLED", False)  # the one-pass numpy path
    rng = np.random.default_rng(9)
    lams = [_random_lambda(rng) for _ in range(4 if per_row else 1)]
    fis1, fis2 = (FISBank.stack(systems_from_lambda(lam)[k] for lam in lams) for k in range(2))
    a1, a2 = rng.uniform(-1, 2, (4, 5)), rng.uniform(-1, 2, (4, 5))
    b1, b2 = rng.uniform(-1, 2, (4, 6)), rng.uniform(-1, 2, (4, 6))
    y1, y2 = infer_together([(fis1, a1, a2), (fis2, b1, b2)])
    np.testing.assert_array_equal(y1, fis1.infer_numpy(a1, a2))
    np.testing.assert_array_equal(y2, fis2.infer_numpy(b1, b2))
    with pytest.raises(FISError, match="NaN input"):
        infer_together([(fis1, a1, a2), (fis2, np.full((4, 6), np.nan), b2)])
    if per_row:  # banks of n systems need n input rows
        with pytest.raises(FISError, match="need"):
            infer_together([(fis1, a1[:3], a2[:3]), (fis2, b1[:3], b2[:3])])


def test_numba_kernel_equals_the_numpy_path_to_1e_12():
    pytest.importorskip("numba")
    from space_capture.controllers import fis_jit

    rng = np.random.default_rng(8)
    for k in range(2):
        systems = [systems_from_lambda(_random_lambda(rng))[k] for _ in range(5)]
        for bank in (FISBank.stack(systems), FISBank.stack(systems[:1])):
            x1, x2 = rng.uniform(-1, 2, (5, 6)), rng.uniform(-1, 2, (5, 6))
            x1[0, :2], x2[1, :2] = -0.5, 1.5  # the universe's edges
            np.testing.assert_allclose(
                fis_jit.infer(x1, x2, bank.params, bank.rules), bank.infer_numpy(x1, x2), rtol=0, atol=1e-12
            )


def test_space_capture_numba_0_leaves_numba_unimported_and_the_kernels_off():
    import os
    import subprocess
    import sys

    code = (
        "import sys; from space_capture.controllers import clik_jit, fis_jit, FISCLIK; FISCLIK(); "
        "print('numba' in sys.modules, fis_jit.ENABLED, clik_jit.ENABLED)"
    )
    env = dict(os.environ, SPACE_CAPTURE_NUMBA="0")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False", "False"]


def test_row_dcms_equal_the_single_quaternion_conversion(rng):
    from space_capture.controllers.clik import quat_to_matrix_rows
    from space_capture.rotations import quat_to_matrix

    quats = rng.normal(size=(8, 4))
    R = quat_to_matrix_rows(quats)
    for q, Ri in zip(quats, R, strict=True):
        np.testing.assert_allclose(Ri, quat_to_matrix(q), atol=1e-15)


@pytest.mark.parametrize("make", [CLIK, FISCLIK])
def test_a_controller_that_stepped_pickles_with_its_diagnostics_single_or_batched(make):
    import pickle

    env = gym.make("SpaceCapture-v0", scenario="training")
    obs, _ = env.reset(seed=0)
    for observation in (obs, np.stack([obs, obs])):  # the diagnostics of a batch are gathered when read
        ctrl = make()
        ctrl.reset(load_scenario("training"))
        ctrl(observation)
        copy = pickle.loads(pickle.dumps(ctrl))
        assert copy.diagnostics.keys() == ctrl.diagnostics.keys()
        for k, v in ctrl.diagnostics.items():
            if isinstance(v, list):
                assert copy.diagnostics[k] == v
            else:
                np.testing.assert_array_equal(copy.diagnostics[k], v)


def test_diagnostics_hold_the_trajectory_info_of_their_step_not_of_their_read():
    from space_capture.controllers.trajectory import Trajectory

    class Counting(Trajectory):
        """A trajectory whose ``info`` is one dict it updates in place."""

        name = "counting"

        def __init__(self):
            self._info: dict[str, Any] = {"phase": "direct", "window": None, "calls": 0}

        def __call__(self, o):
            self._info["calls"] += 1
            return o.capture_pos, o.capture_vel, o.capture_acc

        @property
        def info(self):
            return self._info

    env = gym.make("SpaceCapture-v0", scenario="training")
    obs, _ = env.reset(seed=0)
    for observation in (obs, np.stack([obs, obs])):
        ctrl = CLIK(trajectory=Counting())
        ctrl.reset(load_scenario("training"))
        ctrl(observation)
        at_step = ctrl.trajectory.info["calls"]  # the rows' copies share the one dict
        ctrl.trajectory.info["calls"] += 10  # it changes in place before the diagnostics are read
        assert ctrl.diagnostics["calls"] == (at_step if observation.ndim == 1 else [at_step] * 2)
