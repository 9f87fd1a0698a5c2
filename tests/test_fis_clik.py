"""FIS+CLIK: fuzzy weights rise near limits and obstacles; Lambda files load."""

import gymnasium as gym
import numpy as np
import pytest
from conftest import one_line_error, unwrapped

from space_capture.controllers import FISCLIK, hand_designed_lambda
from space_capture.controllers import genes as G
from space_capture.controllers.objectives import Proximity
from space_capture.envs.observation import Observation
from space_capture.errors import ControllerError, LambdaError


def _prox(distance, rate):
    z = np.zeros((3, 2))
    return Proximity(
        np.zeros((3, 3)),
        np.zeros((3, 3, 5)),
        np.zeros((3, 2, 3)),
        np.zeros((3, 2, 3)),
        z.astype(int),
        np.full((3, 2), distance),
        np.full((3, 2), rate),
    )


def _obs(q, qdot):
    env = unwrapped(gym.make("SpaceCapture-v0"))
    obs, _ = env.reset()
    obs[0:5], obs[5:10] = q, qdot
    return Observation.parse(obs)


def test_joint_limit_weight_rises_from_mid_range_towards_a_limit():
    ctrl = FISCLIK(hand_designed_lambda())
    half = ctrl.objectives.q_span / 2
    mids = ctrl.objectives.q_mid
    ps = [ctrl.weights(_obs(mids + f * half * 0.999, np.zeros(5)), _prox(1.0, 0.0))[0][3] for f in (0.5, 0.75, 0.95)]
    assert ps[0] < ps[1] < ps[2]


def test_collision_weight_rises_as_an_obstacle_comes_close_and_approaches():
    ctrl = FISCLIK(hand_designed_lambda())
    o = _obs(np.array([1.5, -1.0, 0.0, -0.3, -0.1]), np.zeros(5))
    far = ctrl.weights(o, _prox(0.6, 0.0))[1][0, 0]
    near = ctrl.weights(o, _prox(0.1, 0.0))[1][0, 0]
    closing = ctrl.weights(o, _prox(0.1, -0.4))[1][0, 0]
    assert far < near < closing
    assert far > 0 and closing < 2 * ctrl.w[0, 0]


def test_from_lambda_loads_a_file_and_keeps_its_meta(tmp_path):
    path = G.save_lambda(tmp_path / "l.json", hand_designed_lambda(), meta={"J": 1.0})
    ctrl = FISCLIK.from_lambda(path)
    np.testing.assert_array_equal(ctrl.lam, hand_designed_lambda())
    assert ctrl.meta == {"J": 1.0}


def test_bad_normalisations_are_rejected():
    with pytest.raises(ControllerError, match="safe_distance"):
        FISCLIK(safe_distance=0.0)


@pytest.mark.parametrize(
    "kwargs", [{"rate_scale": "a"}, {"safe_distance": None}, {"rate_scale": [1, 2]}, {"velocity_scale": float("inf")}]
)
def test_normalisations_of_the_wrong_kind_are_controller_errors_naming_them(kwargs):
    ((key, value),) = kwargs.items()
    message = one_line_error(lambda: FISCLIK(**kwargs), ControllerError)
    assert message.startswith(f"{key}={value!r}")


@pytest.mark.parametrize(
    "lam, named",
    [
        (["a"] * 30, "gene 1 (fis1.angle.centre) = 'a'"),
        ({"a": 1}, "{'a': 1}"),
        ([["a"] * 30] * 2, "lam[0]: gene 1"),
        ([list(hand_designed_lambda()), [0.5] * 3], "lam[1]: must hold 30 genes, got shape (3,)"),
    ],
)
def test_lambdas_that_are_no_numbers_are_lambda_errors_naming_the_gene(lam, named):
    assert named in one_line_error(lambda: FISCLIK(lam), LambdaError)
    assert named in one_line_error(lambda: FISCLIK().set_lambda(lam), LambdaError)


def test_shipped_paper_protocol_lambda_is_the_papers_ga_run_and_reproduces_its_j():
    from space_capture.train.fitness import evaluate

    lam, meta = G.load_lambda("paper_protocol")
    s = meta["settings"]
    assert (s["population"], s["generations"], s["scenario"], s["seed"]) == (20, 100, "training", 0)
    assert (s["crossover_probability"], s["mutation_probability"], s["elitism"], s["tournament_size"]) == (
        0.8,
        0.1,
        2,
        4,
    )
    e = evaluate(lam, "fis-clik", "training")
    assert not e.penalised
    assert e.J == pytest.approx(meta["best_J"], rel=1e-9)


def test_shipped_hand_designed_file_is_the_hand_design():
    from space_capture.assets import LAMBDA_DIR

    lam, _meta = G.load_lambda(LAMBDA_DIR / "hand_designed.json")
    np.testing.assert_array_equal(lam, hand_designed_lambda())


def test_shipped_multi_scenario_lambda_records_its_training_set():
    from space_capture.assets import LAMBDA_DIR

    _lam, meta = G.load_lambda(LAMBDA_DIR / "multi_scenario.json")
    assert meta["scenario"] == "training" and len(meta["extra_scenarios"]) == 3
    assert meta["settings"]["generations"] == 100 and meta["settings"]["population"] == 20


def test_shipped_envelope_lambda_records_its_predictive_until_capture_training_on_16_envelope_tumbles():
    _lam, meta = G.load_lambda("envelope")
    settings = meta["settings"]
    assert settings["trajectory"] == "predictive" and settings["until_capture"] is True
    assert meta["scenario"] == "training" and len(meta["extra_scenarios"]) == 16
    assert all("envelope-100-" in p for p in meta["extra_scenarios"])
    assert settings["generations"] == 100 and settings["population"] == 20
    assert FISCLIK.from_lambda("envelope").lam.tolist() == _lam.tolist()


def test_the_default_fis_clik_uses_the_shipped_default_lambda():
    from space_capture.controllers import make_controller

    np.testing.assert_array_equal(FISCLIK().lam, G.load_lambda("multi_scenario")[0])
    paper = make_controller("fis-clik", lambda_path="paper_protocol")
    assert isinstance(paper, FISCLIK)
    np.testing.assert_array_equal(paper.lam, G.load_lambda("paper_protocol")[0])


def _rows_case(rng, n: int):
    """n observation rows and their CP-OP proximity: inputs at rest, moving, on the range's
    edges, and one row spoiled by a NaN distance (a CP on an OP)."""
    from types import SimpleNamespace

    ctrl = FISCLIK()
    mid, half = ctrl.objectives.q_mid, ctrl.objectives.q_span / 2
    q = mid + rng.uniform(-1.1, 1.1, (n, 5)) * half
    q[0] = mid  # sign(0): no rate input
    qdot = rng.normal(0.0, 0.6, (n, 5))
    o = SimpleNamespace(q=q, qdot=qdot)
    distance, rate = rng.uniform(0.0, 0.8, (n, 3, 2)), rng.normal(0.0, 0.5, (n, 3, 2))
    distance[-1, 1, 0] = np.nan
    return o, SimpleNamespace(distance=distance, rate=rate)


def _random_lambda(rng) -> np.ndarray:
    lam = G.LOWER + rng.random(G.N_GENES) * (G.UPPER - G.LOWER)
    lam[G.INTEGER] = np.round(lam[G.INTEGER])
    return lam


@pytest.mark.parametrize("per_row", [False, True])
def test_the_compiled_weights_equal_the_bank_by_bank_path_and_the_numpy_one(monkeypatch, per_row):
    """The fused kernel (fis_jit.weights; plain Python without numba) against eqs. 32-33 from
    the numpy inputs and the FIS kernel bank by bank (bit for bit), and against the numpy
    FIS (1e-12); a Lambda per row or one for all; a NaN row is NaN on every path."""
    from space_capture.controllers import fis_jit

    rng = np.random.default_rng(4)
    n = 7
    ctrl = FISCLIK(np.array([_random_lambda(rng) for _ in range(n)]) if per_row else _random_lambda(rng))
    o, prox = _rows_case(rng, n)
    monkeypatch.setattr(fis_jit, "ENABLED", True)
    p, w = ctrl.weights(o, prox)
    monkeypatch.setattr(fis_jit, "ENABLED", False)
    p_np, w_np = ctrl.weights(o, prox)
    # bank by bank: the numpy path's inputs, each bank through the FIS kernel
    obj = ctrl.objectives
    offset = o.q - obj.q_mid
    angle, rate = 2.0 * np.abs(offset) / obj.q_span, 0.5 + 0.5 * o.qdot * np.sign(offset) / ctrl.rate_scale
    dist = prox.distance.reshape(n, -1) / ctrl.safe_distance
    vel = 0.5 - 0.5 * prox.rate.reshape(n, -1) / ctrl.velocity_scale
    ok = slice(0, n - 1)  # the NaN row left out (its inputs are not FIS inputs)
    y1 = fis_jit.infer(
        angle[ok],
        rate[ok],
        ctrl.fis1.params[ok] if per_row else ctrl.fis1.params,
        ctrl.fis1.kernel_rules[ok] if per_row else ctrl.fis1.kernel_rules,
    )
    y2 = fis_jit.infer(
        dist[ok],
        vel[ok],
        ctrl.fis2.params[ok] if per_row else ctrl.fis2.params,
        ctrl.fis2.kernel_rules[ok] if per_row else ctrl.fis2.kernel_rules,
    )
    np.testing.assert_array_equal(p[ok], ctrl.p * (y1 + 0.5))
    np.testing.assert_array_equal(w[ok], ctrl.w * (y2.reshape(-1, 3, 2) + 0.5))
    assert p.shape == (n, 5) and w.shape == (n, 3, 2)
    assert np.isnan(p[-1]).all() and np.isnan(w[-1]).all() and np.isnan(p_np[-1]).all() and np.isnan(w_np[-1]).all()
    np.testing.assert_allclose(p[ok], p_np[ok], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(w[ok], w_np[ok], rtol=1e-12, atol=1e-15)
    assert len(np.unique(p[ok, 3])) > 1  # the rows differ: a real test of per-row inputs


@pytest.mark.parametrize("which", ["p", "w", "both"])
def test_per_row_base_gains_take_the_numpy_weights_path_and_agree(monkeypatch, which):
    """Base gains given per row (p (n, 5), w (n, 3, 2), as CLIK takes them) are outside the
    fused kernel: both switch positions give the same torques, none raises."""
    from space_capture.controllers import fis_jit
    from space_capture.envs import load_scenario

    env = unwrapped(gym.make("SpaceCapture-v0", scenario="training"))
    obs, _ = env.reset(seed=0)
    n, rng = 3, np.random.default_rng(0)
    batch = np.tile(obs, (n, 1))
    p, w = rng.uniform(0.5, 2.0, (n, 5)), rng.uniform(0.01, 0.1, (n, 3, 2))
    out = []
    for enabled in (True, False):
        monkeypatch.setattr(fis_jit, "ENABLED", enabled)
        c = FISCLIK()
        c.reset([load_scenario("training")] * n)
        if which in ("p", "both"):
            c.p = p
        if which in ("w", "both"):
            c.w = w
        out.append(c(batch))
        assert c.row_errors == [None] * n
    np.testing.assert_allclose(out[0], out[1], rtol=1e-9, atol=1e-9)
    assert len(np.unique(out[0][:, 3])) == n  # the rows' gains differ, so do their torques


def test_a_nan_row_beside_per_row_lambdas_is_that_rows_error():
    """A batch with one Lambda per row and one bad observation: the bad row's error, the
    others' torques as each row alone (before, the whole batch raised: the Lambda rows no
    longer matched the good rows)."""
    from space_capture.envs import load_scenario

    env = unwrapped(gym.make("SpaceCapture-v0", scenario="training"))
    obs, _ = env.reset(seed=0)
    rng = np.random.default_rng(5)
    lams = np.array([_random_lambda(rng) for _ in range(3)])
    batch = np.tile(obs, (3, 1))
    batch[1, 7] = np.nan
    c = FISCLIK(lams)
    c.reset([load_scenario("training")] * 3)
    tau = c(batch)
    assert c.row_errors[1] and "qdot" in c.row_errors[1] and c.row_errors[0] is None is c.row_errors[2]
    assert np.isnan(tau[1]).all()
    for i in (0, 2):
        alone = FISCLIK(lams[i])
        alone.reset(load_scenario("training"))
        np.testing.assert_allclose(tau[i], alone(obs), rtol=1e-12, atol=1e-9)
