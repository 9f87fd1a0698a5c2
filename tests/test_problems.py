"""GA problems: gene tables and cheap gene swaps into live controllers."""

import numpy as np
import pytest

from space_capture.controllers import genes as G
from space_capture.controllers import hand_designed_lambda
from space_capture.errors import LambdaError
from space_capture.train.problems import get_problem


def test_fis_clik_problem_swaps_lambda_without_rebuilding_the_model():
    prob = get_problem("fis-clik")
    ctrl = prob.make_controller()
    model = ctrl.own.model
    lam = hand_designed_lambda()
    lam[G.FIS1_RULES] = 2
    prob.apply(ctrl, lam)
    assert ctrl.own.model is model and (ctrl.fis1.rules == 2).all()


def test_clik_weights_problem_sets_p_and_w():
    prob = get_problem("clik-weights")
    ctrl = prob.make_controller()
    genes = np.linspace(0.02, 0.2, 11)
    prob.apply(ctrl, genes)
    np.testing.assert_array_equal(ctrl.p, genes[:5])
    np.testing.assert_array_equal(ctrl.w.reshape(-1), genes[5:])
    assert len(prob.gene_space()) == 11 and prob.gene_space()[0] == {"low": 0.01, "high": 5.0}
    with pytest.raises(LambdaError, match=r"clik\.p1"):
        prob.apply(ctrl, np.full(11, 10.0))


def test_unknown_problem_is_rejected():
    with pytest.raises(LambdaError, match="problem='nope'"):
        get_problem("nope")


@pytest.mark.parametrize("name", [["fis-clik"], {"fis-clik": 1}, None, 3, "FIS-CLIK"])
def test_a_problem_that_is_not_a_known_name_is_a_one_line_lambda_error(name):
    with pytest.raises(LambdaError) as err:
        get_problem(name)
    msg = str(err.value)
    assert "\n" not in msg and msg.startswith(f"problem={name!r}: choose one of ['clik-weights', 'fis-clik']")


@pytest.mark.parametrize(
    "values",
    [[[0.1] * 11, [0.1] * 10], [[0.1] * 11, 0.1], [np.full(11, 0.1), np.full(3, 0.1)]],
)
def test_ragged_gene_rows_are_a_one_line_lambda_error_naming_the_genes(values):
    prob = get_problem("clik-weights")
    ctrl = prob.make_controller()
    with pytest.raises(LambdaError) as err:
        prob.apply(ctrl, values)
    msg = str(err.value)
    assert "\n" not in msg and msg.startswith("genes: must be one vector of 11 genes or one per row")
