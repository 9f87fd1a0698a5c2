"""The one-call control step (controllers.step_jit) equals the kernels called one by one.

With numba, the step is compared bit for bit with the path it replaces (the same kernels
through their Python wrappers) on whole batched episodes; on every install its plain
Python is compared with the numpy path to 1e-12 of each quantity's scale (as
tests/test_clik_jit.py compares the kernels).
"""

import gymnasium as gym
import numpy as np
import pytest

from space_capture.controllers import CLIK, FISCLIK, step_jit
from space_capture.controllers import genes as G
from space_capture.controllers.kinematics import RowModels
from space_capture.envs import load_scenario, random_suite
from space_capture.rollout import rollout_batch

needs_numba = pytest.mark.skipif(not step_jit.ENABLED, reason="needs numba")


def _lambdas(n, seed):
    rng = np.random.default_rng(seed)
    lam = G.LOWER + rng.random((n, G.N_GENES)) * (G.UPPER - G.LOWER)
    lam[:, G.INTEGER] = np.round(lam[:, G.INTEGER])
    return lam


def _episodes(make, scenarios, fused: bool, monkeypatch):
    """A batched episode per scenario, with the one-call step on or off: every step's torques,
    row errors and diagnostics, and the batch's result."""
    monkeypatch.setattr(step_jit, "ENABLED", fused and step_jit.ENABLED)
    venv = gym.make_vec("SpaceCapture-v0", num_envs=len(scenarios), vectorization_mode="vector_entry_point").unwrapped
    ctrl, calls = make(), []
    call = type(ctrl).__call__

    def recorded(self, obs):
        tau = call(self, obs)
        diag = self.diagnostics() if callable(self.diagnostics) else self.diagnostics
        arrays = {k: np.asarray(v) for k, v in diag.items() if not isinstance(v, list)}
        calls.append((tau.copy(), list(self.row_errors), arrays))
        return tau

    monkeypatch.setattr(type(ctrl), "__call__", recorded)
    result = rollout_batch(venv, ctrl, scenarios)
    monkeypatch.undo()
    venv.close()
    return calls, result


def _assert_identical(a, b):
    (calls_a, res_a), (calls_b, res_b) = a, b
    assert len(calls_a) == len(calls_b)
    for (tau_a, err_a, diag_a), (tau_b, err_b, diag_b) in zip(calls_a, calls_b, strict=True):
        assert err_a == err_b
        np.testing.assert_array_equal(tau_a, tau_b)
        assert diag_a.keys() == diag_b.keys()
        for key in diag_a:
            np.testing.assert_array_equal(diag_a[key], diag_b[key], err_msg=key)
    np.testing.assert_array_equal(res_a.J, res_b.J)
    assert res_a.failure == res_b.failure
    np.testing.assert_array_equal(res_a.steps, res_b.steps)


def _weights_per_row(ctrl, n):
    ctrl.p = np.linspace(0.5, 2.0, 5)[None] * np.linspace(0.5, 1.5, n)[:, None]
    ctrl.w = np.linspace(0.2, 3.0, 6).reshape(3, 2)[None].repeat(n, axis=0)
    return ctrl


SCENARIOS = [load_scenario("training"), load_scenario("testing"), *random_suite(4, seed=11)]


@needs_numba
@pytest.mark.parametrize(
    "make",
    [
        lambda: FISCLIK.from_lambda("paper_protocol"),
        lambda: FISCLIK(_lambdas(len(SCENARIOS), seed=2)),  # a Lambda per row, some episodes failing
        CLIK,
        lambda: _weights_per_row(CLIK(), len(SCENARIOS)),  # as the clik-weights problem sets them
        lambda: CLIK(damping=0.05),
    ],
    ids=["fis-clik", "fis-clik-lambda-per-row", "clik", "clik-weights-per-row", "clik-damped"],
)
def test_batched_episodes_are_bit_for_bit_those_of_the_kernels_called_one_by_one(make, monkeypatch):
    fused, reference = (_episodes(make, SCENARIOS, on, monkeypatch) for on in (True, False))
    _assert_identical(fused, reference)


@needs_numba
def test_a_single_observation_takes_the_one_call_step_bit_for_bit(monkeypatch):
    env = gym.make("SpaceCapture-v0", scenario="training")
    obs, _ = env.reset(seed=0)
    taus = []
    for on in (True, False):
        monkeypatch.setattr(step_jit, "ENABLED", on)
        taus.append(FISCLIK.from_lambda("paper_protocol")(obs))
    np.testing.assert_array_equal(taus[0], taus[1])


@needs_numba
@pytest.mark.parametrize(
    "make",
    [
        lambda: CLIK(trajectory="predictive"),  # the planner's reference and alignment: per row in Python
        lambda: _weights_per_row(FISCLIK(), 3),  # per-row base gains of FIS+CLIK
        lambda: CLIK(base="free-floating"),
    ],
    ids=["predictive", "fis-clik-per-row-base-gains", "free-floating"],
)
def test_the_cases_it_does_not_cover_take_the_kernels_one_by_one(make, monkeypatch):
    calls: list = []

    def taken(*args):
        calls.append(args)
        pytest.fail("one-call step taken")

    monkeypatch.setattr(step_jit, "step", taken)
    ctrl = make()
    base = "free-floating" if ctrl.own.base != "fixed" else "fixed"
    venv = gym.make_vec("SpaceCapture-v0", num_envs=3, vectorization_mode="vector_entry_point", base=base)
    obs, _ = venv.reset(seed=0)
    ctrl.reset([load_scenario("training")] * 3)
    assert np.isfinite(ctrl(obs)).all() and not calls
    venv.close()


@needs_numba
def test_a_subclass_with_its_own_weights_keeps_them(monkeypatch):
    class Halved(CLIK):
        def weights(self, obs, prox):
            return 0.5 * np.asarray(self.p), 0.5 * np.asarray(self.w)

    env = gym.make("SpaceCapture-v0", scenario="training")
    obs, _ = env.reset(seed=0)
    halved = Halved()
    halved(obs)
    np.testing.assert_array_equal(halved.diagnostics["p"], 0.5 * np.asarray(CLIK().p))


@pytest.mark.parametrize("make", [CLIK, lambda: FISCLIK.from_lambda("paper_protocol")], ids=["clik", "fis-clik"])
def test_the_steps_arithmetic_equals_the_numpy_path_on_every_install(make, monkeypatch):
    """The step's own source and the kernels' as plain Python (without numba they are
    plain Python anyway) against the numpy law and MuJoCo's kinematics, on the
    observations of a few steps of random episodes."""
    from space_capture.controllers import chain_jit, clik_jit, fis_jit
    from space_capture.controllers.clik import parse_rows

    rows = []
    for sc in random_suite(3, seed=4):
        env = gym.make("SpaceCapture-v0", scenario=sc)
        o, _ = env.reset(seed=1)
        ref = CLIK()
        for _ in range(8):
            rows.append(o)
            o, *_ = env.step(ref(o))
    obs = np.array(rows)
    for mod in (clik_jit, fis_jit, chain_jit):
        monkeypatch.setattr(mod, "ENABLED", False)  # the numpy reference, through MuJoCo
    ctrl = make()
    o = parse_rows(obs)[0]
    qdd_p, qdd_s, lam, lam_dot, smin, prox, p, w, _ = ctrl._law_rows(o, [ctrl.trajectory] * len(obs))
    chain = RowModels(ctrl.own, compiled=True).constants()
    for mod, names in ((step_jit, ("_step",)), (chain_jit, ("_states", "_frames")), (clik_jit, ("_proximity", "_law")),
                       (fis_jit, ("_weights",))):  # fmt: skip
        for name in names:
            fn = getattr(mod, name)
            monkeypatch.setattr(mod, name, getattr(fn, "py_func", fn))
    weights = ctrl._fused_weights(len(obs))
    assert chain is not None and weights is not None
    _, _, prox_s, p_s, w_s, out = step_jit.step(ctrl, o, chain, weights)
    for got, want in ((out[:, 0], qdd_p), (out[:, 2], lam), (p_s, p), (w_s, w), (prox_s[5], prox.distance)):
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * np.max(np.abs(want)))
    scale = max(np.max(np.abs(lam_dot)), np.max(np.abs(lam)) / (2 * ctrl.fd_step))
    np.testing.assert_allclose(out[:, 3], lam_dot, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(out[:, 1], qdd_s, rtol=0, atol=1e-12 * scale)
    assert ctrl._singular(out[:, 4, 0]) is None and ctrl._singular(smin) is None


@needs_numba
def test_a_weights_function_set_on_the_instance_is_honoured(monkeypatch):
    env = gym.make("SpaceCapture-v0", scenario="training")
    obs, _ = env.reset(seed=0)
    for make in (CLIK, lambda: FISCLIK.from_lambda("paper_protocol")):
        ctrl = make()

        def halved(o, prox, c=ctrl):
            return 0.5 * np.asarray(c.p), 0.5 * np.asarray(c.w)

        ctrl.weights = halved  # type: ignore[method-assign]
        ctrl(obs)
        np.testing.assert_array_equal(ctrl.diagnostics["p"], 0.5 * np.asarray(make().p))


@needs_numba
def test_float32_fields_and_listed_weights_give_what_the_kernels_one_by_one_give(monkeypatch):
    from space_capture.controllers.clik import parse_rows

    env = gym.make("SpaceCapture-v0", scenario="training")
    obs, _ = env.reset(seed=0)
    o32 = parse_rows(obs[None].astype(np.float32))[0].map(lambda a: a.astype(np.float32))
    for make in (CLIK, lambda: FISCLIK.from_lambda("paper_protocol")):
        got = []
        for on in (True, False):
            monkeypatch.setattr(step_jit, "ENABLED", on)
            ctrl = make()
            ctrl.w = np.asarray(ctrl.w).tolist()  # a nested list, as a user may set it
            got.append((ctrl.accelerations(o32), ctrl(obs)))
        for a, b in zip(*got, strict=True):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


@needs_numba
@pytest.mark.parametrize("ncp", [2, 4])
def test_another_number_of_cps_than_the_weights_take_is_an_error_not_a_write_past_the_buffer(ncp, monkeypatch):
    from space_capture.errors import ControllerError

    env = gym.make("SpaceCapture-v0", scenario="training")
    obs, _ = env.reset(seed=0)
    ctrl = FISCLIK.from_lambda("paper_protocol")
    ctrl.objectives.cp_local = np.linspace(0.1, 0.5, ncp)
    with pytest.raises(ControllerError, match=f"{2 * ncp} CP-OP pairs .* base weights w of 6"):
        ctrl(np.stack([obs, obs]))
