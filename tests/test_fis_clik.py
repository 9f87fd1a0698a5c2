"""FIS+CLIK: fuzzy weights rise near limits and obstacles; Lambda files load."""

import gymnasium as gym
import numpy as np
import pytest
from conftest import unwrapped

from space_capture.controllers import FISCLIK, hand_designed_lambda
from space_capture.controllers import genes as G
from space_capture.controllers.objectives import Proximity
from space_capture.envs.observation import Observation
from space_capture.errors import ControllerError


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
