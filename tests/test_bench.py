"""space-capture bench: the --json contract, tables, plots and a decodable MP4."""

import json

import pytest

from space_capture.bench import table
from space_capture.cli import main
from space_capture.envs import load_scenario
from space_capture.rollout import SUMMARY_KEYS
from space_capture.video import read_mp4


@pytest.fixture
def short(tmp_path):
    path = tmp_path / "short.toml"
    path.write_text(load_scenario("testing").with_(name="short", duration=1.0).to_toml())
    return str(path)


def test_json_to_stdout_holds_only_the_contract_objects(short, capsys):
    rc = main(["bench", "--scenario", short, "--controller", "clik", "--controller", "fis-clik", "--json", "-"])
    assert rc == 0
    payload = json.loads(capsys.readouterr().out)
    assert [p["controller"] for p in payload] == ["clik", "fis-clik"]
    for p in payload:
        assert set(p) == set(SUMMARY_KEYS) and p["scenario"] == "short"


def test_bench_video_writes_a_decodable_mp4_and_plots(tmp_path, short):
    rc = main(
        [
            "bench",
            "--scenario",
            short,
            "--controller",
            "fis-clik",
            "--video",
            str(tmp_path),
            "--plots",
            str(tmp_path),
            "--width",
            "160",
            "--height",
            "128",
            "--no-progress",
        ]
    )
    assert rc == 0
    frames = read_mp4(tmp_path / "short_fis-clik.mp4")
    assert frames.shape == (11, 128, 160, 3)
    for name in ("motion", "states", "torques"):
        assert (tmp_path / f"{name}_short_fis-clik.png").stat().st_size > 10_000
    assert (tmp_path / "error_short.png").exists()


def test_random_suite_reports_success_rate_and_j_distribution(capsys, tmp_path):
    md = tmp_path / "suite.md"
    rc = main(
        [
            "bench",
            "--suite",
            "random",
            "--n",
            "2",
            "--seed",
            "5",
            "--controller",
            "clik",
            "--no-progress",
            "--markdown",
            str(md),
        ]
    )
    out = capsys.readouterr().out
    assert rc == 0 and "J median" in out and "success" in out
    assert md.read_text().startswith("| controller | runs | success |")


def test_table_reports_change_against_clik():
    import numpy as np

    from space_capture.rollout import RolloutResult

    def fake(ctrl, J):
        z = np.zeros((1, 3))
        return RolloutResult(
            "training",
            ctrl,
            np.zeros(1),
            np.zeros((1, 5)),
            np.zeros((1, 5)),
            np.zeros((0, 5)),
            np.zeros(1),
            z,
            z,
            z,
            np.zeros((1, 4)),
            np.ones(1),
            None,
            J,
            0.0,
            0.0,
            1.0,
            False,
            False,
            False,
            True,
            0.1,
        )

    text = table([fake("clik", 100.0), fake("fis-clik", 90.0)])
    assert "-10.00 %" in text and "29106.5" in text


def test_two_scenarios_with_one_name_are_refused(tmp_path):
    import pytest

    from space_capture.bench import BenchConfig, run_bench
    from space_capture.envs import load_scenario
    from space_capture.errors import ScenarioError

    twin = tmp_path / "twin.toml"
    twin.write_text(load_scenario("testing").with_(name="training").to_toml())
    with pytest.raises(ScenarioError, match="already used"):
        run_bench(["training", str(twin)], ["clik"], BenchConfig(), progress=False)


def test_two_scenarios_whose_file_names_would_coincide_are_refused_before_any_output(tmp_path, capsys):
    paths = []
    for i, name in enumerate(("x/y", "x_y")):
        paths.append(tmp_path / f"s{i}.toml")
        paths[-1].write_text(load_scenario("testing").with_(name=name, duration=0.2).to_toml())
    plots = tmp_path / "plots"
    args = ["bench", "--scenario", str(paths[0]), "--scenario", str(paths[1]), "--controller", "zero"]
    assert main([*args, "--plots", str(plots), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "'x_y'" in err and "'x/y'" in err and "rename one" in err
    assert not plots.exists() or not any(plots.iterdir())
    assert main([*args, "--no-progress"]) == 0  # without figures or videos the names are only table rows


def test_bench_base_fixed_overrides_a_free_floating_scenario_as_render_does(tmp_path, capsys):
    path = tmp_path / "ff.toml"
    path.write_text(load_scenario("training").with_(name="ff", base="free-floating", duration=1.0).to_toml())
    out = tmp_path / "r.json"
    argv = ["bench", "--scenario", str(path), "--controller", "clik", "--json", str(out), "--no-progress"]
    assert main([*argv, "--base", "fixed"]) == 0
    (row,) = json.loads(out.read_text())
    assert not row["diverged"] and row.get("base", "fixed") == "fixed" and row["J"] > 0
    assert main(argv) == 0  # without --base: the scenario's
    (row,) = json.loads(out.read_text())
    assert row["base"] == "free-floating" and not row["diverged"]


def test_bench_base_free_floating_adds_base_keys_drift_figures_and_a_video(tmp_path, short, capsys):
    from space_capture.rollout import FLOATING_SUMMARY_KEYS

    rc = main(
        [
            "bench",
            "--scenario",
            short,
            "--controller",
            "clik",
            "--base",
            "free-floating",
            "--plots",
            str(tmp_path),
            "--video",
            str(tmp_path),
            "--width",
            "160",
            "--height",
            "128",
            "--json",
            str(tmp_path / "ff.json"),
            "--no-progress",
        ]
    )
    assert rc == 0
    (p,) = json.loads((tmp_path / "ff.json").read_text())
    assert set(p) == set(SUMMARY_KEYS) | set(FLOATING_SUMMARY_KEYS)
    assert p["base"] == "free-floating" and p["base_drift_m"] > 0.001
    assert (tmp_path / "base_short_clik_free-floating.png").stat().st_size > 10_000
    assert read_mp4(tmp_path / "short_clik_free-floating.mp4").shape == (11, 128, 160, 3)
    out = capsys.readouterr().out
    assert "base drift [m]" in out and "free-floating" in out


def test_bench_jacobian_fixed_names_the_ablation_apart(short, capsys):
    rc = main(
        [
            "bench",
            "--scenario",
            short,
            "--controller",
            "clik",
            "--base",
            "free-floating",
            "--jacobian",
            "fixed",
            "--json",
            "-",
            "--no-progress",
        ]
    )
    assert rc == 0
    (p,) = json.loads(capsys.readouterr().out)
    assert p["controller"] == "clik-fixed-jacobian"


def test_fixed_base_tables_have_no_base_columns_and_free_floating_rows_no_paper_j():
    from space_capture.bench import bases_table
    from space_capture.controllers import make_controller
    from space_capture.envs import SpaceCaptureEnv
    from space_capture.rollout import rollout

    s = load_scenario("training").with_(duration=1.0)
    fixed = rollout(SpaceCaptureEnv(s), make_controller("clik"))
    ff = rollout(SpaceCaptureEnv(s, base="free-floating"), make_controller("clik", base="free-floating"))
    assert "base" not in table([fixed]) and "29106.5" in table([fixed])
    assert "29106.5" not in table([ff]) and "base drift" in table([ff])
    text = bases_table({"fixed": [fixed], "free-floating": [ff]}, markdown=True)
    row = text.splitlines()[2].split(" | ")
    assert row[:2] == ["| training", "clik"] and row[2] == f"{fixed.J:.1f}" and row[6] == f"{ff.J:.1f}"
    assert float(row[9].rstrip(" |")) == pytest.approx(ff.base_drift_m, abs=1e-3)


@pytest.mark.parametrize(("text", "cell"), [("a|b", "a\\|b"), ("a\nb", "a b"), ("59/60 (98.3 %)", "59/60 (98.3 %)")])
def test_markdown_cells_escape_pipes_and_line_breaks(text, cell):
    from space_capture.bench import _cell, _format

    assert _cell(text) == cell
    row = _format(["name"], [[text]], markdown=True).splitlines()[-1]
    assert row == f"| {cell} |"


def test_a_long_scenario_name_makes_a_short_file_name_told_apart_by_a_digest():
    from space_capture.bench import MAX_NAME, _safe

    assert _safe("training") == "training" and _safe("a/b c") == "a_b_c"
    a, b = _safe("n" * 300), _safe("n" * 299 + "m")
    assert len(a) <= MAX_NAME + 11 and a.startswith("n" * MAX_NAME) and a != b
    assert _safe("n" * MAX_NAME) == "n" * MAX_NAME  # a name within the limit is kept as it is
