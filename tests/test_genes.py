"""The Lambda gene table is the single source of the 30-gene layout; files are validated."""

import json

import numpy as np
import pytest

from space_capture.controllers import genes as G
from space_capture.controllers.fis import systems_from_lambda
from space_capture.controllers.fis_clik import hand_designed_lambda
from space_capture.errors import LambdaError


def test_layout_has_30_genes_in_the_papers_blocks():
    assert G.N_GENES == 30
    np.testing.assert_array_equal(G.FIS1_MF, range(0, 6))
    np.testing.assert_array_equal(G.FIS1_RULES, range(6, 15))
    np.testing.assert_array_equal(G.FIS2_MF, range(15, 21))
    np.testing.assert_array_equal(G.FIS2_RULES, range(21, 30))
    assert G.INTEGER.sum() == 18
    assert len(set(G.GENE_NAMES)) == 30


@pytest.mark.parametrize("a", range(3))
@pytest.mark.parametrize("r", range(3))
def test_rule_for_angle_a_and_rate_r_is_gene_7_plus_3a_plus_r(a, r):
    lam = hand_designed_lambda()
    gene = 7 + 3 * a + r  # 1-based, Table 1
    lam[G.FIS1_RULES] = 0
    lam[gene - 1] = 2
    fis1, _ = systems_from_lambda(lam)
    assert fis1.rules[a, r] == 2 and fis1.rules.sum() == 2
    assert G.GENES[gene - 1].name == f"fis1.rule.angle_{G.LEVELS[a]}.rate_{G.LEVELS[r]}"


def test_gene_space_follows_the_table():
    space = G.gene_space()
    for gene, s in zip(G.GENES, space, strict=True):
        if gene.integer:
            assert s == [0, 1, 2]
        else:
            assert s == {"low": gene.low, "high": gene.high}


def test_lambda_round_trips_through_json(tmp_path):
    lam = hand_designed_lambda()
    path = G.save_lambda(tmp_path / "l.json", lam, meta={"source": "test"})
    payload = json.loads(path.read_text())
    assert payload["gene_names"] == list(G.GENE_NAMES)
    again, meta = G.load_lambda(path)
    np.testing.assert_array_equal(again, lam)
    assert meta == {"source": "test"}


@pytest.mark.parametrize(
    "mutate, fragment",
    [
        (lambda p: p.update({"lambda": p["lambda"][:29]}), "30 genes"),
        (lambda p: p["lambda"].__setitem__(3, 5.0), "gene 4 (fis1.rate.spread) = 5.0 is outside"),
        (lambda p: p["lambda"].__setitem__(8, 1.5), "gene 9 (fis1.rule.angle_S.rate_L) = 1.5 must be an integer"),
        (lambda p: p["lambda"].__setitem__(0, None), "gene 1"),
        (lambda p: p.pop("lambda"), "'lambda' is missing"),
        (lambda p: p["gene_names"].__setitem__(2, "bogus"), "gene 3"),
    ],
)
def test_bad_lambda_files_name_the_gene(tmp_path, mutate, fragment):
    path = G.save_lambda(tmp_path / "l.json", hand_designed_lambda())
    payload = json.loads(path.read_text())
    mutate(payload)
    path.write_text(json.dumps(payload))
    with pytest.raises(LambdaError, match=fragment.replace("(", r"\(").replace(")", r"\)")):
        G.load_lambda(path)


def test_corrupt_lambda_file_fails_clearly(tmp_path):
    path = tmp_path / "broken.json"
    path.write_text("{not json")
    with pytest.raises(LambdaError, match="not valid JSON"):
        G.load_lambda(path)


def test_clik_weights_file_loads_into_a_tuned_clik(tmp_path):
    from space_capture.controllers import CLIK

    genes = [0.5, 1.0, 1.5, 2.0, 2.5, 0.01, 0.02, 0.03, 0.04, 0.05, 0.06]
    path = tmp_path / "w.json"
    path.write_text(json.dumps({"genes": genes, "gene_names": [g.name for g in G.CLIK_WEIGHT_GENES]}))
    ctrl = CLIK.from_weights(path)
    np.testing.assert_array_equal(ctrl.p, genes[:5])
    np.testing.assert_array_equal(ctrl.w, np.reshape(genes[5:], (3, 2)))
    assert ctrl.name == "clik-tuned"
    path.write_text(json.dumps({"genes": genes[:10]}))
    with pytest.raises(LambdaError, match="11 genes"):
        CLIK.from_weights(path)


def test_lambda_files_with_odd_structure_raise_lambda_errors(tmp_path):
    import json

    import pytest

    from space_capture.controllers import load_lambda
    from space_capture.errors import LambdaError

    odd = tmp_path / "odd.json"
    odd.write_text(json.dumps({"lambda": [0.5] * 30, "gene_names": 7}))
    with pytest.raises(LambdaError, match="gene_names"):
        load_lambda(odd)
    deep = tmp_path / "deep.json"
    deep.write_text("[" * 100000 + "]" * 100000)
    with pytest.raises(LambdaError, match=r"nested too deeply|not valid JSON"):
        load_lambda(deep)


def test_written_files_get_the_usual_permissions(tmp_path):
    import os

    from space_capture.controllers import hand_designed_lambda, save_lambda

    path = save_lambda(tmp_path / "l.json", hand_designed_lambda())
    mask = os.umask(0)
    os.umask(mask)
    assert path.stat().st_mode & 0o777 == 0o666 & ~mask


def test_every_shipped_name_resolves_inside_the_package_and_loads():
    from pathlib import Path

    import space_capture.assets as assets

    root = Path(assets.__file__).resolve().parent
    for name in G.SHIPPED_LAMBDAS:
        path = G.resolve_lambda(name)
        assert path.is_file() and root in path.resolve().parents
        assert G.load_lambda(name)[0].shape == (30,)
    for name in G.SHIPPED_WEIGHTS:
        assert G.load_clik_weights(name)[0].shape == (5,)
    named = {*G.SHIPPED_LAMBDAS.values(), *G.SHIPPED_WEIGHTS.values()}
    assert named == {p.name for p in (root / "lambdas").glob("*.json")}  # no file without a name


def test_default_is_the_multi_scenario_lambda_trained_without_the_testing_scenario():
    lam, meta = G.load_lambda("default")
    np.testing.assert_array_equal(lam, G.load_lambda("multi_scenario")[0])
    trained_on = [meta["scenario"], *meta["extra_scenarios"]]
    assert "testing" not in trained_on and len(trained_on) == 4
    paper = G.load_lambda("paper_protocol")[1]
    assert paper["scenario"] == "training" and "extra_scenarios" not in paper


def test_unknown_names_are_one_line_errors_listing_the_shipped_ones():
    with pytest.raises(LambdaError) as err:
        G.load_lambda("paper")
    msg = str(err.value)
    assert "\n" not in msg and "'paper'" in msg
    assert all(name in msg for name in G.SHIPPED_LAMBDAS)
    with pytest.raises(LambdaError, match="clik_tuned"):
        G.load_clik_weights("tuned")
    for bad in (3, None, ["paper_protocol"]):
        with pytest.raises(LambdaError, match="must be a shipped name") as err:
            G.load_lambda(bad)  # type: ignore[arg-type]
        assert "\n" not in str(err.value) and repr(bad) in str(err.value)


def test_a_path_still_loads_and_a_missing_json_path_is_not_taken_for_a_name(tmp_path):
    path = G.save_lambda(tmp_path / "mine.json", hand_designed_lambda())
    np.testing.assert_array_equal(G.load_lambda(str(path))[0], hand_designed_lambda())
    with pytest.raises(LambdaError) as err:
        G.load_lambda(tmp_path / "missing.json")
    assert "shipped names" not in str(err.value)
