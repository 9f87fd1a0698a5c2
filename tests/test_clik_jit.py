"""The compiled control law (controllers.clik_jit) equals the numpy path it replaces.

Each test runs the kernels twice where numba is installed: compiled, and as the plain
Python of their source (``py_func``); without numba only the plain Python, so the kernels'
arithmetic is checked on every install. Tolerances are 1e-12 of each quantity's scale over
the batch: its largest magnitude for the CP-OP geometry, lambda and qdd_P; for lambda_dot,
a difference quotient, the scale of its operands (the larger of |lambda_dot| and
|lambda| / 2h); qdd_S is the difference of terms as large as lambda_dot, so it is held to
the same scale.
"""

import gymnasium as gym
import numpy as np
import pytest

from space_capture.controllers import CLIK, FISCLIK, clik_jit, make_controller, step_jit
from space_capture.controllers import genes as G
from space_capture.envs import load_scenario, random_suite

MODES = ["python", pytest.param("compiled", marks=pytest.mark.skipif(not clik_jit.ENABLED, reason="needs numba"))]
KEYS = ("cp_op_distances", "cp_op_rates", "lambda", "lambda_dot", "qdd_primary")


@pytest.fixture(params=MODES)
def kernels(request, monkeypatch):
    """The kernels on: compiled, or their plain Python; called one by one (the one-call
    step, controllers.step_jit, calls the compiled ones: tests/test_step_jit.py)."""
    monkeypatch.setattr(clik_jit, "ENABLED", True)
    monkeypatch.setattr(step_jit, "ENABLED", False)
    if request.param == "python":
        for name in ("_proximity", "_law"):
            f = getattr(clik_jit, name)
            monkeypatch.setattr(clik_jit, name, getattr(f, "py_func", f))
    return request.param


def _observations(n_scenarios=3, steps=12, seed=3, base="fixed"):
    """Observations of CLIK episodes on random scenarios, the arm's state then perturbed
    (other configurations, faster motions), as (m, 35) (more columns on the free-floating base)."""
    rng = np.random.default_rng(seed)
    out = []
    for sc in random_suite(n_scenarios, seed=seed):
        env = gym.make("SpaceCapture-v0", scenario=sc, base=base)
        obs, _ = env.reset(seed=1)
        ctrl = CLIK(base=base)
        ctrl.reset(sc)
        for _ in range(steps):
            out.append(obs)
            obs, _, term, trunc, _ = env.step(ctrl(obs))
            if term or trunc:
                break
    obs = np.array(out)
    obs[:, :5] += rng.normal(scale=0.3, size=(len(obs), 5))
    obs[:, 5:10] += rng.normal(scale=0.2, size=(len(obs), 5))
    return obs


def _both(make, obs, scenario=None):
    """Torques, diagnostics and row errors of the kernels' path and of the numpy path."""
    out = []
    for jit in (clik_jit.ENABLED, False):
        saved, clik_jit.ENABLED = clik_jit.ENABLED, jit
        try:
            ctrl = make()
            ctrl.reset([scenario] * len(obs) if scenario is not None else None)
            tau = ctrl(obs)
            diag = {k: np.asarray(ctrl.diagnostics[k], dtype=float) for k in (*KEYS, "qdd_secondary")}
            out.append((tau, diag, list(ctrl.row_errors)))
        finally:
            clik_jit.ENABLED = saved
    return out


def _assert_agree(a, b, fd_step=1e-4):
    (tau_a, diag_a, err_a), (tau_b, diag_b, err_b) = a, b
    assert err_a == err_b
    ok = np.array([e is None for e in err_b])
    assert ok.any()
    # lambda_dot is a difference quotient of two gradients as large as lambda over 2 h: its
    # operands' scale is max(|lambda_dot|, |lambda| / 2h)
    rate_scale = max(np.max(np.abs(diag_b["lambda_dot"][ok])), np.max(np.abs(diag_b["lambda"][ok])) / (2 * fd_step))
    for key in KEYS:
        scale = rate_scale if key == "lambda_dot" else np.max(np.abs(diag_b[key][ok]))
        np.testing.assert_allclose(diag_a[key][ok], diag_b[key][ok], rtol=0, atol=1e-12 * scale, err_msg=key)
    np.testing.assert_allclose(
        diag_a["qdd_secondary"][ok], diag_b["qdd_secondary"][ok], rtol=0, atol=1e-12 * rate_scale
    )
    np.testing.assert_allclose(tau_a[ok], tau_b[ok], rtol=1e-10, atol=1e-10)
    assert np.isnan(tau_a[~ok]).all() and np.isnan(tau_b[~ok]).all()


@pytest.mark.parametrize(
    "make",
    [
        CLIK,
        lambda: CLIK(damping=0.05),
        lambda: CLIK(kp=[3.0, 4.0, 5.0], kd=[1.0, 2.0, 0.5], kn=[1, 2, 3, 4, 5]),
        FISCLIK,
        lambda: FISCLIK.from_lambda("paper_protocol"),
    ],
    ids=["clik", "clik-damped", "clik-gains-per-axis", "fis-clik", "fis-clik-paper-protocol"],
)
def test_kernels_equal_the_numpy_path_on_perturbed_states(kernels, make):
    obs = _observations()
    _assert_agree(*_both(make, obs))


def test_kernels_equal_the_numpy_path_with_the_predictive_trajectory_and_its_barrier(kernels):
    obs = _observations(steps=6)
    sc = load_scenario("training")
    make = lambda: CLIK(trajectory="predictive")  # noqa: E731
    assert not make().objectives._barrier_off
    # some coordinates past the barrier's onset: near the ends of their ranges
    obs[::3, 3] = 0.95 * np.sign(obs[::3, 3] + 1e-9) * np.pi / 2
    _assert_agree(*_both(make, obs, sc))


def test_kernels_equal_the_numpy_path_on_the_free_floating_base(kernels):
    obs = _observations(n_scenarios=2, steps=5, base="free-floating")
    for make in (lambda: CLIK(base="free-floating"), lambda: FISCLIK(base="free-floating")):
        _assert_agree(*_both(make, obs))


def test_kernels_equal_the_numpy_path_with_a_lambda_per_row(kernels):
    rng = np.random.default_rng(5)
    obs = _observations(n_scenarios=2, steps=4)
    lams = G.LOWER + rng.random((len(obs), G.N_GENES)) * (G.UPPER - G.LOWER)
    lams[:, G.INTEGER] = np.round(lams[:, G.INTEGER])
    _assert_agree(*_both(lambda: FISCLIK(lams), obs))


def test_kernels_report_the_same_singular_rows_as_the_numpy_path(kernels):
    obs = _observations(n_scenarios=1, steps=3)
    threshold = 10.0  # above every smallest singular value of J [m]: every row is singular
    a, b = _both(lambda: CLIK(singular_threshold=threshold), obs)
    assert all(e is not None and e.startswith("SingularJacobianError") for e in a[2])
    assert a[2] == b[2]  # the same smallest singular values in the messages
    assert np.isnan(a[0]).all()


def test_a_single_observation_through_the_kernels_equals_the_numpy_path(kernels):
    obs = _observations(n_scenarios=1, steps=5)
    for o in obs:
        taus = []
        for jit in (True, False):
            saved, clik_jit.ENABLED = clik_jit.ENABLED, jit
            try:
                taus.append(make_controller("fis-clik")(o))
            finally:
                clik_jit.ENABLED = saved
        np.testing.assert_allclose(taus[0], taus[1], rtol=1e-10, atol=1e-10)


@pytest.mark.skipif(not clik_jit.ENABLED, reason="needs numba")
def test_compiled_episodes_follow_the_numpy_episodes_and_end_alike():
    from space_capture.rollout import rollout

    for name in ("clik", "fis-clik"):
        results = []
        for jit in (True, False):
            saved, clik_jit.ENABLED = clik_jit.ENABLED, jit
            try:
                env = gym.make("SpaceCapture-v0", scenario="training")
                results.append(rollout(env, make_controller(name)))
            finally:
                clik_jit.ENABLED = saved
        a, b = results
        np.testing.assert_allclose(a.tau, b.tau, rtol=1e-8, atol=1e-8)
        assert abs(a.J - b.J) <= 1e-9 * b.J
        assert (a.success, a.collided, a.captured) == (b.success, b.collided, b.captured)


def test_nearest_op_ties_go_to_the_lower_index_on_both_paths(kernels):
    from types import SimpleNamespace

    from space_capture.controllers.kinematics import Link2Frames

    rng = np.random.default_rng(2)
    obj = CLIK().objectives
    half = float(np.max(obj.op_local[:, 0]))  # the target's half size [m]
    # the target at the origin, unrotated; link 2 along x with its middle CP on the normal of
    # the +x face, 0.3 m out: the face's four edge centres tie exactly (y, z offsets are
    # exactly 0 and +-half), and two of them are each CP's second nearest OP
    n = 2
    origin = np.zeros((n, 3))
    origin[:, 0] = half + 0.3 - obj.cp_local[1]
    axis = np.tile([1.0, 0.0, 0.0], (n, 1))
    link2 = Link2Frames(origin, axis, rng.normal(size=(n, 3, 5)), rng.normal(size=(n, 3, 5)))
    o = SimpleNamespace(
        target_position=np.zeros((n, 3)),
        target_quat=np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)),
        target_omega=rng.normal(size=(n, 3)),
        qdot=rng.normal(size=(n, 5)),
    )
    fast = clik_jit.proximity(obj, o, link2)
    from space_capture.controllers.clik import quat_to_matrix_rows

    op_pos, op_vel = obj.target_ops(o.target_position, quat_to_matrix_rows(o.target_quat), o.target_omega)
    ref = obj.proximity(o.qdot, op_pos, op_vel, link2.points(obj.cp_local))
    cp = link2.points(obj.cp_local)[0][0]
    d = np.sort(np.linalg.norm(cp[:, None, :] - op_pos[0][None], axis=2), axis=1)
    assert (d[:, 1] == d[:, 2]).all()  # every CP has a tie for its second nearest OP
    np.testing.assert_array_equal(fast.op_index, ref.op_index)
    for key in ("distance", "rate", "op", "op_vel", "cp", "cp_jac"):
        np.testing.assert_allclose(getattr(fast, key), getattr(ref, key), rtol=0, atol=1e-14, err_msg=key)


def test_kernels_read_the_objectives_attributes_at_each_call(kernels):
    obs = _observations(n_scenarios=1, steps=4)
    sc = load_scenario("training")

    def make():
        ctrl = CLIK(trajectory="predictive")
        ctrl.objectives.barrier_weight, ctrl.objectives.barrier_max = 2.0, 1.0
        return ctrl

    obs[:, 3] = 0.97 * np.pi / 2  # past the pitch barrier's onset
    _assert_agree(*_both(make, obs, sc))


def test_a_read_only_observation_takes_the_same_path(kernels):
    obs = _observations(n_scenarios=1, steps=2)
    obs.setflags(write=False)
    _assert_agree(*_both(CLIK, obs))
