"""The Lambda gene table is the single source of the 30-gene layout; files are validated."""

import json
import re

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


def _one_line(err) -> str:
    msg = str(err.value)
    assert "\n" not in msg, msg
    return msg


@pytest.mark.parametrize("n_names, n_values", [(29, 29), (29, 30), (31, 30), (0, 30)])
def test_a_wrong_gene_names_count_is_reported_as_a_count_before_any_name_is_compared(tmp_path, n_names, n_values):
    path = tmp_path / "l.json"
    names = [*G.GENE_NAMES, "extra"][:n_names]
    path.write_text(json.dumps({"lambda": hand_designed_lambda().tolist()[:n_values], "gene_names": names}))
    with pytest.raises(LambdaError) as err:
        G.load_lambda(path)
    msg = _one_line(err)
    assert f"{n_names} gene_names (and {n_values} values in 'lambda'), expected 30" in msg and str(path) in msg


_WEIGHTS = [0.5, 1.0, 1.5, 2.0, 2.5, 0.01, 0.02, 0.03, 0.04, 0.05, 0.06]


def _gene_file(tmp_path, kind: str, text: str | None = None, **changes):
    """A valid Lambda or weights file (``kind``), with ``changes`` to its keys or as ``text``."""
    if kind == "lambda":
        payload = {"lambda": hand_designed_lambda().tolist(), "gene_names": list(G.GENE_NAMES), "meta": {}}
    else:
        payload = {"genes": _WEIGHTS, "gene_names": [g.name for g in G.CLIK_WEIGHT_GENES], "meta": {}}
    path = tmp_path / f"{kind}.json"
    path.write_text(text if text is not None else json.dumps({**payload, **changes}))
    return path, (G.load_lambda if kind == "lambda" else G.load_clik_weights)


@pytest.mark.parametrize("kind", ["lambda", "weights"])
@pytest.mark.parametrize(
    "changes, fragment",
    [
        ({"extra": 1}, "unknown key(s) ['extra']"),
        ({"Lambda": 1, "notes": "x"}, "unknown key(s) ['Lambda', 'notes']"),
        ({"gene_names": ["x"] * 30}, "gene_names"),
        ({"gene_names": ["x"] * 11}, "gene 1: 'x' != 'clik.p1'"),
        ({"gene_names": 7}, "key 'gene_names' = 7 must be a list of names"),
        ({"gene_names": [1, 2]}, "key 'gene_names' = [1, 2] must be a list of names"),
        ({"meta": [1]}, "key 'meta' = [1] must be an object"),
        ({"meta": "note"}, "key 'meta' = 'note' must be an object"),
    ],
)
def test_lambda_and_weights_files_refuse_unknown_keys_bad_gene_names_and_bad_meta_alike(
    tmp_path, kind, changes, fragment
):
    path, load = _gene_file(tmp_path, kind, **changes)
    if kind == "lambda" and "clik.p1" in fragment:
        fragment = "11 gene_names (and 30 values in 'lambda'), expected 30"
    with pytest.raises(LambdaError) as err:
        load(path)
    msg = _one_line(err)
    assert fragment in msg and str(path) in msg
    if "unknown" in fragment:
        assert "allowed: " in msg and "'gene_names', 'meta'" in msg


@pytest.mark.parametrize("kind", ["lambda", "weights"])
@pytest.mark.parametrize(
    "template, key",
    [
        ('{{"{v}": [0], "{v}": {genes}}}', "{v}"),
        ('{{"{v}": {genes}, "meta": {{}}, "meta": {{}}}}', "meta"),
        ('{{"{v}": {genes}, "meta": {{"seed": 1, "seed": 2}}}}', "seed"),
    ],
)
def test_a_key_written_twice_is_refused_naming_the_key_rather_than_the_last_one_winning(tmp_path, kind, template, key):
    values_key = "lambda" if kind == "lambda" else "genes"
    genes = json.dumps(hand_designed_lambda().tolist() if kind == "lambda" else _WEIGHTS)
    path, load = _gene_file(tmp_path, kind, text=template.format(v=values_key, genes=genes))
    with pytest.raises(LambdaError) as err:
        load(path)
    msg = _one_line(err)
    assert f"key {key.format(v=values_key)!r} appears twice" in msg and str(path) in msg


@pytest.mark.parametrize("problem", ["fis-clik", "clik-weights"])
def test_every_file_the_trainer_writes_loads_with_its_meta(tmp_path, problem):
    from types import SimpleNamespace

    from space_capture.train import GASettings, get_problem
    from space_capture.train.outputs import write_best

    prob = get_problem(problem)
    genes = hand_designed_lambda() if problem == "fis-clik" else np.array(_WEIGHTS)
    result = SimpleNamespace(best_genes=genes, best_J=1.5, generations=1, evaluations=4)
    settings = GASettings(problem=problem, population=4, generations=1, extra_scenarios=("testing",))
    path = write_best(tmp_path / "best.json", prob, result, settings)
    if problem == "fis-clik":
        lam, meta = G.load_lambda(path)
        np.testing.assert_array_equal(lam, genes)
    else:
        p, w, meta = G.load_clik_weights(path)
        np.testing.assert_array_equal(np.concatenate([p, w.ravel()]), genes)
    assert meta["extra_scenarios"] == ["testing"] and meta["best_J"] == 1.5


@pytest.mark.parametrize("bad", [np.zeros(29), np.zeros((3, 30)), {"lambda": [0.5] * 30}, 3.5])
def test_a_gene_vector_or_other_object_given_as_a_lambda_file_is_a_one_line_error(bad):
    from space_capture.controllers import FISCLIK

    for load in (G.load_lambda, FISCLIK.from_lambda, G.load_clik_weights):
        with pytest.raises(LambdaError) as err:
            load(bad)
        msg = _one_line(err)
        assert "must be a shipped name" in msg and len(msg) < 300


@pytest.mark.parametrize(
    "meta, fragment",
    [
        ([1], "meta=[1] must be a dict"),
        ({"x": object()}, "meta cannot be"),
        ({1: 2, "1": 3}, "meta keys must be strings"),  # JSON would write the key "1" twice
        ({"x": float("nan")}, "meta cannot be"),  # NaN is no JSON
    ],
)
def test_save_lambda_refuses_a_meta_it_cannot_write_and_leaves_no_file(tmp_path, meta, fragment):
    with pytest.raises(LambdaError) as err:
        G.save_lambda(tmp_path / "l.json", hand_designed_lambda(), meta=meta)
    assert fragment in _one_line(err) and not (tmp_path / "l.json").exists()


@pytest.mark.parametrize("name", ["a\x00.json", "b" * 5000 + ".json"])
def test_a_path_the_os_cannot_take_is_a_one_line_lambda_error(name):
    with pytest.raises(LambdaError, match="not a usable path") as err:
        G.load_lambda(name)
    assert "\n" not in str(err.value) and len(str(err.value)) < 400


def _random_rows(rng, n):
    lam = G.LOWER + rng.random((n, G.N_GENES)) * (G.UPPER - G.LOWER)
    lam[:, G.INTEGER] = np.round(lam[:, G.INTEGER])
    return lam


def test_gene_rows_checked_together_equal_each_row_checked_alone(rng):
    lam = _random_rows(rng, 7)
    lam[0] = G.LOWER  # the bounds themselves are inside
    lam[1] = G.UPPER
    out = G.validate_gene_rows(lam, G.GENES, lambda i: f"lam[{i}]")
    assert out.dtype == np.float64 and np.array_equal(out, np.stack([G.validate_lambda(r) for r in lam]))


@pytest.mark.parametrize(
    "defect",
    [
        lambda x: x.__setitem__((2, 0), np.nan),
        lambda x: x.__setitem__((2, 4), np.inf),
        lambda x: x.__setitem__((2, 1), G.UPPER[1] + 1e-9),
        lambda x: x.__setitem__((2, 29), G.LOWER[29] - 1.0),
        lambda x: x.__setitem__((2, 6), 0.5),  # a rule consequent that is no integer
    ],
)
def test_a_bad_row_among_gene_rows_raises_that_rows_own_message(rng, defect):
    lam = _random_rows(rng, 4)
    lam[3, 0] = np.nan  # a later bad row: the first one is reported
    defect(lam)
    with pytest.raises(LambdaError) as alone:
        G.validate_lambda(lam[2], "lam[2]")
    with pytest.raises(LambdaError) as together:
        G.validate_gene_rows(lam, G.GENES, lambda i: f"lam[{i}]")
    assert str(together.value) == str(alone.value)


def test_gene_rows_of_the_wrong_width_are_refused_naming_the_shape(rng):
    with pytest.raises(LambdaError, match=r"lam\[0\]: must hold 30 genes, got shape \(29,\)"):
        G.validate_gene_rows(_random_rows(rng, 3)[:, :29], G.GENES, lambda i: f"lam[{i}]")
    assert G.validate_gene_rows(np.empty((0, 30)), G.GENES, lambda i: f"lam[{i}]").shape == (0, 30)  # no bad row
    with pytest.raises(LambdaError, match=r"lam\[0\]: must hold 30 genes per row, got shape \(30,\)"):
        G.validate_gene_rows(np.zeros(30) + 0.5, G.GENES, lambda i: f"lam[{i}]")


def test_gene_rows_are_a_copy_and_lists_are_checked_as_validate_genes_checks_them(rng):
    lam = _random_rows(rng, 2)
    out = G.validate_gene_rows(lam, G.GENES, lambda i: f"lam[{i}]")
    lam[0, 0] = np.nan
    assert np.isfinite(out).all()
    listed = _random_rows(rng, 2).tolist()
    listed[1][3] = True
    with pytest.raises(LambdaError) as alone:
        G.validate_genes(listed[1], G.GENES, "lam[1]")
    with pytest.raises(LambdaError, match=re.escape(str(alone.value))):
        G.validate_gene_rows(listed, G.GENES, lambda i: f"lam[{i}]")
    with pytest.raises(LambdaError, match="must hold 30 genes per row"):
        G.validate_gene_rows([[0.5] * 30, [0.5] * 29], G.GENES, lambda i: f"lam[{i}]")


def test_an_empty_name_and_a_fifo_are_refused_as_lambda_files(tmp_path):
    import os

    from space_capture.controllers import make_controller

    for call in (lambda: G.load_lambda(""), lambda: make_controller("fis-clik", lambda_path="")):
        with pytest.raises(LambdaError, match="Lambda '': an empty name; give a shipped name"):
            call()
    with pytest.raises(LambdaError, match="CLIK weights '': an empty name"):
        make_controller("clik-tuned", weights_path="")
    fifo = tmp_path / "lambda.json"
    os.mkfifo(fifo)
    with pytest.raises(LambdaError, match="not a regular file"):
        G.load_lambda(fifo)  # refused, not read (a FIFO with no writer blocks forever)
