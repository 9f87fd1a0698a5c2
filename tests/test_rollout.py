"""rollout(): histories and metrics in one place (eq. 34, success test)."""

import gymnasium as gym
import numpy as np
import pytest

from space_capture.controllers import CLIK, FISCLIK, Controller, Zero
from space_capture.errors import SpaceCaptureError
from space_capture.rollout import SUMMARY_KEYS, rollout


class Constant(Controller):
    name = "constant"

    def __call__(self, observation):
        return np.array([1.0, -2.0, 0.5, 3.0, -1.5])


class Exploding(Controller):
    name = "exploding"

    def __call__(self, observation):
        raise RuntimeError("boom")


def test_effort_integral_is_the_sum_of_tau_squared_dt():
    env = gym.make("SpaceCapture-v0", scenario="training")
    r = rollout(env, Constant())
    assert r.tau.shape == (50, 5) and r.q.shape == (51, 5) and r.t[-1] == pytest.approx(5.0)
    assert r.J == pytest.approx(50 * 0.1 * (1 + 4 + 0.25 + 9 + 2.25))
    assert set(r.summary()) == set(SUMMARY_KEYS)


def test_zero_torque_does_not_succeed_and_clik_does():
    env = gym.make("SpaceCapture-v0", scenario="training")
    idle, good = rollout(env, Zero()), rollout(env, CLIK())
    assert not idle.success and idle.J == 0.0
    assert good.success and good.max_error_last_1s_m < 0.02
    assert good.cp_op_distances is not None and good.cp_op_distances.shape == (50, 3, 2)


def test_success_tolerance_is_a_parameter():
    env = gym.make("SpaceCapture-v0", scenario="training")
    r = rollout(env, CLIK(), success_tolerance=1e-4)
    assert not r.success and not r.failed


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"success_tolerance": "x"}, "success_tolerance"),
        ({"success_tolerance": 0}, "success_tolerance"),
        ({"settle_time": -1.0}, "settle_time"),
        ({"settle_time": "1"}, "settle_time"),
    ],
)
def test_bad_rollout_arguments_are_one_line_errors_naming_them(kwargs, name):
    env = gym.make("SpaceCapture-v0", scenario="training")
    with pytest.raises(SpaceCaptureError, match=name) as err:
        rollout(env, CLIK(), **kwargs)
    assert "\n" not in str(err.value)
    with pytest.raises(SpaceCaptureError, match="controller=None must be callable"):
        rollout(env, None)


@pytest.mark.parametrize("env", [None, "training", 3])
def test_an_env_of_the_wrong_kind_is_a_one_line_error_naming_it(env):
    from space_capture.rollout import rollout_batch

    with pytest.raises(SpaceCaptureError, match=f"env={env!r} must be one SpaceCapture env"):
        rollout(env, CLIK())
    with pytest.raises(SpaceCaptureError, match=f"venv={env!r} must be a SpaceCaptureVectorEnv"):
        rollout_batch(env, CLIK(), ["training"])


def test_a_plain_callable_is_a_policy_and_settle_time_0_judges_the_last_sample():
    env = gym.make("SpaceCapture-v0", scenario="training")
    idle = rollout(env, lambda obs: np.zeros(5))
    assert idle.J == 0.0 and not idle.success and len(idle.t) == 51
    r = rollout(env, CLIK(), settle_time=0.0)
    assert r.success and r.max_error_last_1s_m == pytest.approx(r.final_error_m)


def test_controller_exception_is_caught_as_a_failed_episode_when_asked():
    env = gym.make("SpaceCapture-v0", scenario="training")
    with pytest.raises(RuntimeError):
        rollout(env, Exploding())
    r = rollout(env, Exploding(), catch_errors=True)
    assert r.diverged and r.failed and r.failure is not None and "boom" in r.failure and not r.success


def test_stop_on_failure_ends_at_the_first_violation():
    from conftest import STRUCK_AT_ONCE

    from space_capture.envs import load_scenario

    s = load_scenario("training").with_(**STRUCK_AT_ONCE)
    r = rollout(gym.make("SpaceCapture-v0", scenario=s), Zero(), stop_on_failure=True)
    assert r.collided and len(r.t) == 2


def test_rollout_batch_equals_rollout_row_by_row_failures_included():
    """Lockstep episodes (the GA's) give each row exactly what a single rollout gives."""
    from space_capture.controllers import make_controller
    from space_capture.envs.generator import random_suite
    from space_capture.envs.vector_env import SpaceCaptureVectorEnv
    from space_capture.rollout import rollout_batch

    scen = ["training", "testing", *random_suite(4, 5, feasible=False)]
    venv = SpaceCaptureVectorEnv(len(scen), nthread=0)
    batch = rollout_batch(venv, [make_controller("clik") for _ in scen], scen)
    assert batch.failed.any() and not batch.failed.all()
    for i, s in enumerate(scen):
        r = rollout(
            gym.make("SpaceCapture-v0", scenario=s), make_controller("clik"), stop_on_failure=True, catch_errors=True
        )
        assert batch.J[i] == r.J and batch.failed[i] == r.failed and batch.failure[i] == r.failure
        assert batch.steps[i] == len(r.tau)


def test_rollout_batch_reports_a_raising_controller_in_its_row_only():
    from space_capture.controllers import make_controller
    from space_capture.envs.vector_env import SpaceCaptureVectorEnv
    from space_capture.rollout import rollout_batch

    class Broken:
        def reset(self, scenario=None):
            pass

        def __call__(self, obs):
            raise RuntimeError("boom")

    batch = rollout_batch(
        SpaceCaptureVectorEnv(2, nthread=0), [Broken(), make_controller("clik")], ["training", "training"]
    )
    assert batch.diverged[0] and batch.failure[0] == "RuntimeError: boom" and batch.steps[0] == 0
    assert not batch.failed[1] and batch.steps[1] == 50


def test_a_policy_that_returns_no_numbers_is_a_one_line_controller_error():
    from space_capture.errors import ControllerError

    with pytest.raises(ControllerError, match=r"^the controller returned 'abc', not 5 torques"):
        rollout(gym.make("SpaceCapture-v0"), lambda obs: "abc")
    caught = rollout(gym.make("SpaceCapture-v0"), lambda obs: "abc", catch_errors=True)
    assert caught.diverged and str(caught.failure).startswith("ControllerError: the controller returned 'abc'")


def test_rollout_of_a_vector_env_points_to_rollout_batch():
    from space_capture.controllers import make_controller
    from space_capture.errors import SpaceCaptureError

    venv = gym.make_vec("SpaceCapture-v0", num_envs=2, vectorization_mode="vector_entry_point")
    with pytest.raises(SpaceCaptureError, match="use rollout_batch"):
        rollout(venv, make_controller("clik"))


def _lambdas(n: int, seed: int) -> np.ndarray:
    from space_capture.controllers import genes as G

    rng = np.random.default_rng(seed)
    lams = G.LOWER + rng.random((n, G.N_GENES)) * (G.UPPER - G.LOWER)
    lams[:, G.INTEGER] = np.round(lams[:, G.INTEGER])
    return lams


def test_a_batched_controller_leaves_rows_as_they_end_and_each_row_keeps_its_own_result():
    """Episodes of different lengths and failures in one batch: the rows that end are dropped
    from the controller (rollout_batch narrows it), every row's J equals its episode alone,
    and the controller handed in keeps all its rows."""
    from conftest import STRUCK_AT_ONCE

    from space_capture.controllers import make_controller
    from space_capture.envs import load_scenario
    from space_capture.envs.generator import random_suite
    from space_capture.envs.vector_env import SpaceCaptureVectorEnv
    from space_capture.rollout import rollout_batch

    scen = [load_scenario("training").with_(duration=d) for d in (1.0, 3.0, 2.0)]
    scen += [*random_suite(3, 5, feasible=False), load_scenario("training").with_(name="struck", **STRUCK_AT_ONCE)]
    lams = _lambdas(len(scen), seed=2)
    ctrl = FISCLIK(lams, trajectory="predictive")
    narrowed = []
    real = FISCLIK.narrowed

    def spy(self, rows):
        narrowed.append(len(rows))
        return real(self, rows)

    from unittest import mock

    with mock.patch.object(FISCLIK, "narrowed", spy):
        batch = rollout_batch(SpaceCaptureVectorEnv(len(scen), nthread=0), ctrl, scen)
    assert narrowed and narrowed == sorted(narrowed, reverse=True) and narrowed[-1] < len(scen)
    assert len(ctrl.fis1) == len(scen) and ctrl.lam.shape == (len(scen), 30)
    assert len(set(batch.steps.tolist())) > 2 and batch.failed.any() and not batch.failed.all()
    for i, s in enumerate(scen):
        alone = rollout_batch(
            SpaceCaptureVectorEnv(1, nthread=0), make_controller("fis-clik", lam=lams[i], trajectory="predictive"), [s]
        )
        assert batch.J[i] == alone.J[0] and batch.steps[i] == alone.steps[0] and batch.failed[i] == alone.failed[0]


def test_a_batched_controller_with_one_lambda_for_all_rows_narrows_too():
    """One Lambda given as a batch of one (1, 30) serves every row, and stays one when rows
    end (a red-team case: narrowing indexed it by row)."""
    from space_capture.controllers.fis_clik import default_lambda
    from space_capture.envs import load_scenario
    from space_capture.envs.vector_env import SpaceCaptureVectorEnv
    from space_capture.rollout import rollout_batch

    tr = load_scenario("training")
    scen = [tr.with_(duration=d) for d in (1.0, 2.0, 0.5)]
    shared = rollout_batch(SpaceCaptureVectorEnv(3, nthread=0), FISCLIK(lam=default_lambda()[None]), scen)
    assert shared.steps.tolist() == [10, 20, 5]
    for i, s in enumerate(scen):
        alone = rollout_batch(SpaceCaptureVectorEnv(1, nthread=0), FISCLIK(lam=default_lambda()), [s])
        assert shared.J[i] == alone.J[0]
