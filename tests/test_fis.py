"""The vectorised Mamdani FIS equals scikit-fuzzy and is always defined."""

import re

import numpy as np
import pytest
from skfuzzy import control as ctrl

from space_capture.controllers import genes as G
from space_capture.controllers.fis import UNIVERSE, MamdaniFIS, MFSet, systems_from_lambda, to_skfuzzy
from space_capture.controllers.fis_clik import hand_designed_lambda
from space_capture.errors import FISError


def random_lambda(rng):
    lam = G.LOWER + rng.random(G.N_GENES) * (G.UPPER - G.LOWER)
    lam[G.INTEGER] = np.round(lam[G.INTEGER])
    return lam


@pytest.mark.parametrize("seed", range(4))
def test_vectorised_fis_equals_scikit_fuzzy_at_random_inputs(seed):
    rng = np.random.default_rng(seed)
    lam = hand_designed_lambda() if seed == 0 else random_lambda(rng)
    ours = systems_from_lambda(lam)
    ref = to_skfuzzy(lam)
    names = [("angle", "rate", "p"), ("distance", "velocity", "w")]
    for fis, system, (a, b, out) in zip(ours, ref, names, strict=True):
        sim = ctrl.ControlSystemSimulation(system)
        x = rng.uniform(*UNIVERSE, size=(60, 2))
        expected = []
        for u, v in x:
            sim.input[a], sim.input[b] = u, v
            sim.compute()
            expected.append(sim.output[out])
        np.testing.assert_allclose(fis(x[:, 0], x[:, 1]), expected, atol=1e-3)


def test_outputs_stay_in_the_universe_for_any_input_and_any_lambda(rng):
    for _ in range(50):
        f1, f2 = systems_from_lambda(random_lambda(rng))
        x = np.concatenate([rng.uniform(-5, 5, 200), [-0.5, 1.5, -1e9, 1e9]])
        y = rng.permutation(x)
        for f in (f1, f2):
            out = f(x, y)
            assert np.all(np.isfinite(out))
            assert np.all((out > UNIVERSE[0]) & (out < UNIVERSE[1]))


def test_at_least_one_rule_fires_everywhere(rng):
    for _ in range(50):
        m = MFSet(rng.uniform(*G.CENTRE_BOUNDS), rng.uniform(*G.SPREAD_BOUNDS))
        x = np.concatenate([np.linspace(*UNIVERSE, 2001), [m.centre]])
        assert np.all(m(x).max(axis=-1) > 0)


def test_inputs_outside_the_universe_are_clipped():
    f1, _ = systems_from_lambda(hand_designed_lambda())
    assert f1(7.0, -3.0) == f1(1.5, -0.5)


def test_nan_input_raises():
    f1, _ = systems_from_lambda(hand_designed_lambda())
    with pytest.raises(FISError, match="NaN"):
        f1(np.array([0.2, np.nan]), np.array([0.1, 0.2]))


def test_single_rule_table_gives_that_consequents_centroid():
    m = MFSet(0.5, 0.4)
    only_l = MamdaniFIS(m, m, m, np.full((3, 3), 2))
    # every rule concludes L with full strength somewhere: the output is L's centroid
    y = only_l(1.5, 1.5)
    a, b = 0.5, 1.5  # L = tri(0.5, 1.5, 1.5): centroid of a right triangle
    assert y == pytest.approx((a + 2 * b) / 3, abs=1e-12)


def test_bad_mf_parameters_and_rules_raise():
    with pytest.raises(FISError, match="spread"):
        MFSet(0.5, 0.0)
    with pytest.raises(FISError, match="rules"):
        MamdaniFIS(MFSet(0.5, 0.3), MFSet(0.5, 0.3), MFSet(0.5, 0.3), np.full((3, 3), 3))


def test_a_bank_taken_to_some_rows_gives_those_rows_outputs(rng):
    from space_capture.controllers.fis import FISBank

    lams = G.LOWER + rng.random((5, G.N_GENES)) * (G.UPPER - G.LOWER)
    lams[:, G.INTEGER] = np.round(lams[:, G.INTEGER])
    bank = FISBank.stack(systems_from_lambda(lam)[0] for lam in lams)
    x1, x2 = rng.random((5, 5)), rng.random((5, 5))
    rows = [4, 1, 1]
    np.testing.assert_array_equal(bank.take(rows)(x1[rows], x2[rows]), bank(x1, x2)[rows])
    assert len(bank.take(rows)) == 3 and len(bank) == 5


def test_banks_built_from_lambda_rows_equal_the_stacked_systems_of_each_row(rng):
    from space_capture.controllers.fis import FISBank, banks_from_lambdas

    lams = np.stack([random_lambda(rng) for _ in range(6)])
    for k, bank in enumerate(banks_from_lambdas(lams)):
        ref = FISBank.stack(systems_from_lambda(lam)[k] for lam in lams)
        assert bank.name == ref.name
        assert bank.params.dtype == ref.params.dtype and np.array_equal(bank.params, ref.params)
        assert bank.rules.dtype == ref.rules.dtype and np.array_equal(bank.rules, ref.rules)
        x1, x2 = rng.uniform(-1, 2, (6, 5)), rng.uniform(-1, 2, (6, 5))
        assert np.array_equal(bank(x1, x2), ref(x1, x2))


def test_a_lambda_row_that_makes_no_system_raises_as_the_row_alone_would(rng):
    from space_capture.controllers.fis import banks_from_lambdas

    lams = np.stack([random_lambda(rng) for _ in range(3)])
    lams[1, G.FIS2_MF[1]] = 0.0  # a spread of 0: no M triangle (outside the gene bounds too)
    with pytest.raises(Exception) as alone:
        systems_from_lambda(lams[1])
    with pytest.raises(type(alone.value), match=re.escape(str(alone.value))):
        banks_from_lambdas(lams)


def test_banks_refuse_a_lambda_outside_the_gene_bounds_as_systems_from_lambda_does(rng):
    from space_capture.controllers.fis import banks_from_lambdas
    from space_capture.errors import LambdaError

    lams = np.stack([random_lambda(rng) for _ in range(2)])
    lams[1, G.FIS1_MF[0]] = 0.0  # a valid MF centre, but outside the gene's bounds
    with pytest.raises(LambdaError) as alone:
        systems_from_lambda(lams[1])
    with pytest.raises(LambdaError, match=re.escape(str(alone.value))):
        banks_from_lambdas(lams)
    banks = banks_from_lambdas(lams[:1])
    assert all(b.params.flags.c_contiguous and b.rules.flags.c_contiguous for b in banks)
