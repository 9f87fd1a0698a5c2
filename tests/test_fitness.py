"""Eq. 34 fitness: deterministic, penalised on collision, limit violation and failure."""

import numpy as np
from conftest import STRUCK_AT_ONCE

from space_capture.controllers import hand_designed_lambda
from space_capture.envs import load_scenario
from space_capture.train.fitness import PENALTY, evaluate
from space_capture.train.problems import get_problem


def _scenario_file(tmp_path, name, **changes):
    path = tmp_path / f"{name}.toml"
    path.write_text(load_scenario("training").with_(name=name, **changes).to_toml())
    return str(path)


def test_fitness_is_deterministic_and_unpenalised_for_a_good_lambda():
    a = evaluate(hand_designed_lambda(), "fis-clik", "training")
    b = evaluate(hand_designed_lambda(), "fis-clik", "training")
    assert a == b
    assert not a.penalised and a.J == a.effort and 1e3 < a.J < 1e6


def test_forced_collision_is_penalised(tmp_path):
    path = _scenario_file(tmp_path, "struck", **STRUCK_AT_ONCE)
    e = evaluate(hand_designed_lambda(), "fis-clik", path)
    assert e.penalised and e.J >= PENALTY


def test_forced_joint_limit_violation_is_penalised(tmp_path):
    weights = np.concatenate([np.ones(5), np.full(6, 0.05)])  # CLIK's own p and w: 11 genes
    # 0.02 rad inside the eq. 35 limit of joint 1, moving out of it at 2 rad/s
    q0, qdot0 = (1.5707963267948966, -1.0471975511965976, 0.0, 1.55, -0.1), (0.0, 0.0, 0.0, 2.0, 0.0)
    e = evaluate(weights, "clik-weights", _scenario_file(tmp_path, "leaving", q0=q0, qdot0=qdot0))
    assert e.penalised and e.J >= PENALTY and e.failure is None


def test_what_is_not_an_episode_outcome_stops_the_run():
    import pytest

    from space_capture.errors import LambdaError, ScenarioError

    with pytest.raises(LambdaError, match="gene 1"):
        evaluate(np.full(30, np.nan), "fis-clik", "training")
    with pytest.raises(ScenarioError, match="nonexistent"):
        evaluate(hand_designed_lambda(), "fis-clik", "/nonexistent.toml")
    past = load_scenario("training").with_(q0=(1.5707963267948966, -1.0471975511965976, 0.0, 1.6, -0.1))
    with pytest.raises(ScenarioError, match=r"key 'q0'.*arm_joint1"):  # a start past a limit is no episode
        evaluate(hand_designed_lambda(), "fis-clik", past)
    with pytest.raises(ScenarioError, match=r"^scenario=\(\): name at least one scenario$"):
        evaluate(hand_designed_lambda(), "fis-clik", ())


def test_several_scenarios_sum_their_effort_and_share_one_penalty(tmp_path):
    lam = hand_designed_lambda()
    a, b = evaluate(lam, "fis-clik", "training"), evaluate(lam, "fis-clik", "testing")
    both = evaluate(lam, "fis-clik", ("training", "testing"))
    assert both.J == a.J + b.J and not both.penalised
    bad = _scenario_file(tmp_path, "struck", **STRUCK_AT_ONCE)
    mixed = evaluate(lam, "fis-clik", ("training", bad))
    assert mixed.penalised and PENALTY <= mixed.J < 2 * PENALTY


def test_fitness_with_the_predictive_trajectory_scores_that_controller():
    direct = evaluate(hand_designed_lambda(), "fis-clik", "testing")
    planned = evaluate(hand_designed_lambda(), "fis-clik", "testing", trajectory="predictive")
    assert not planned.penalised and np.isfinite(planned.J)
    assert planned.J != direct.J  # another reference, another effort


def test_a_free_floating_scenario_is_scored_on_the_free_floating_base():
    from space_capture.controllers import make_controller
    from space_capture.envs import SpaceCaptureEnv
    from space_capture.rollout import rollout

    s = load_scenario("training").with_(base="free-floating", duration=2.0)
    lam = hand_designed_lambda()
    e = evaluate(lam, "fis-clik", s)
    ref = rollout(SpaceCaptureEnv(s), make_controller("fis-clik", base="free-floating", lam=lam))
    fixed = evaluate(lam, "fis-clik", s.with_(base="fixed"))
    assert not e.penalised and e.effort == ref.J and e.effort != fixed.effort


def test_a_rows_fitness_does_not_depend_on_its_batch():
    """The lockstep batch gives each gene vector the J it gets alone, so every backend and
    every split of a generation agree bit for bit."""
    from space_capture.train.fitness import evaluate_batch

    rng = np.random.default_rng(3)
    prob = get_problem("clik-weights")
    genes = [rng.uniform(prob.lower, prob.upper) for _ in range(5)]
    together = evaluate_batch(genes, "clik-weights", "training")
    alone = [evaluate_batch([g], "clik-weights", "training")[0] for g in genes]
    assert together == alone
    split = [
        *evaluate_batch(genes[:2], "clik-weights", "training"),
        *evaluate_batch(genes[2:], "clik-weights", "training"),
    ]
    assert split == together


def test_lockstep_fitness_equals_the_episode_by_episode_reference():
    from space_capture.controllers import genes as G
    from space_capture.train.fitness import evaluate_batch, evaluate_episodes

    rng = np.random.default_rng(5)
    lams = [G.LOWER + rng.random(G.N_GENES) * (G.UPPER - G.LOWER) for _ in range(4)]
    for lam in lams:
        lam[G.INTEGER] = np.round(lam[G.INTEGER])
    lams.append(hand_designed_lambda())
    scen = ("training", "testing")
    assert evaluate_batch(lams, "fis-clik", scen) == evaluate_episodes(lams, "fis-clik", scen)


def test_until_capture_scores_the_effort_up_to_the_capture_on_both_paths():
    """With ``until_capture`` an episode ends at capture: J is the effort until then, the same
    on the lockstep and the episode-by-episode paths, and less than the whole episode's."""
    import gymnasium as gym

    from space_capture.controllers import make_controller
    from space_capture.rollout import rollout
    from space_capture.train.fitness import evaluate_batch, evaluate_episodes

    lam = hand_designed_lambda()
    args = ("fis-clik", "training", PENALTY, "predictive")
    until = evaluate_batch([lam], *args, until_capture=True)
    assert until == evaluate_episodes([lam], *args, until_capture=True)
    whole = evaluate_batch([lam], *args)[0]
    env = gym.make("SpaceCapture-v0", scenario="training", terminate_on_capture=True)
    ref = rollout(env, make_controller("fis-clik", lam=lam, trajectory="predictive"))
    assert ref.captured and ref.t[-1] < 4.9  # the episode ended at the capture, before 5 s
    assert not until[0].penalised and until[0].J == ref.J < whole.J


def test_every_scenario_of_a_group_runs_in_one_lockstep_batch():
    """Gene vectors x scenarios that share a control step and a base run as one batch, in
    one ``rollout_batch`` call; a scenario of another base or control step gets its own."""
    from unittest import mock

    from space_capture import rollout as rollout_module
    from space_capture.controllers import genes as G
    from space_capture.train.fitness import evaluate_batch

    rng = np.random.default_rng(11)
    lam = G.LOWER + rng.random(G.N_GENES) * (G.UPPER - G.LOWER)
    lam[G.INTEGER] = np.round(lam[G.INTEGER])
    lams = [hand_designed_lambda(), lam]
    short = load_scenario("testing").with_(duration=1.0)
    scen = (
        "training",
        short,
        short.with_(name="floating", base="free-floating"),
        short.with_(name="coarse", control_dt=0.05),
        short.with_(name="short2", duration=1.5),
        short.with_(name="struck", **STRUCK_AT_ONCE),
    )
    calls = []
    real = rollout_module.rollout_batch

    def spy(venv, ctrl, scenarios, **kw):
        calls.append([s.name for s in scenarios])
        return real(venv, ctrl, scenarios, **kw)

    with mock.patch.object(rollout_module, "rollout_batch", spy):
        got = evaluate_batch(lams, "fis-clik", scen)
    assert sorted(map(len, calls)) == [2, 2, 8]  # (training, testing, short2, struck) x 2; 2 each apart
    assert calls[0] == [name for name in ("training", "testing", "short2", "struck") for _ in lams]
    alone = [[evaluate_batch([lam], "fis-clik", s)[0] for s in scen] for lam in lams]
    for g, parts in zip(got, alone, strict=True):
        assert g.effort == float(sum(p.effort for p in parts))
        assert g.penalised and g.J == g.effort + PENALTY  # struck
        assert g.failure == next(p.failure for p in parts if p.penalised)
