"""The space-capture command line: render writes a decodable MP4 of a tumbling target."""

import json

import numpy as np
import pytest

from space_capture.cli import main
from space_capture.envs import load_scenario
from space_capture.video import read_mp4


@pytest.fixture
def short_scenario(tmp_path):
    s = load_scenario("testing").with_(name="short", duration=1.0)
    path = tmp_path / "short.toml"
    path.write_text(s.to_toml())
    return path


def test_render_writes_an_mp4_whose_frames_show_the_tumbling_target(tmp_path, short_scenario):
    out = tmp_path / "capture.mp4"
    rc = main(["render", "--scenario", str(short_scenario), "--out", str(out),
               "--width", "160", "--height", "128", "--camera", "oblique"])
    assert rc == 0
    frames = read_mp4(out)
    assert frames.shape == (11, 128, 160, 3)  # reset frame + 10 control steps
    diff = np.abs(frames[-1].astype(int) - frames[0].astype(int)).mean()
    assert diff > 0.5
    other = tmp_path / "overview.mp4"  # the camera is honoured: another camera, another view
    assert main(["render", "--scenario", str(short_scenario), "--out", str(other),
                 "--width", "160", "--height", "128", "--camera", "overview"]) == 0
    assert np.abs(read_mp4(other)[0].astype(int) - frames[0].astype(int)).mean() > 5


def test_render_json_to_stdout_is_pure_json(tmp_path, short_scenario, capsys):
    out = tmp_path / "c.mp4"
    rc = main(["render", "--scenario", str(short_scenario), "--out", str(out), "--width", "64",
               "--height", "48", "--json", "-"])
    assert rc == 0
    payload = json.loads(capsys.readouterr().out)
    assert payload["frames"] == 11 and payload["video"] == str(out)


def test_cli_reports_bad_scenario_as_an_error_without_traceback(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\nduration = 1.0\n')
    rc = main(["render", "--scenario", str(bad), "--out", str(tmp_path / "x.mp4")])
    err = capsys.readouterr().err
    assert rc == 2 and "control_dt" in err and "Traceback" not in err


def test_scenarios_command_writes_loadable_random_scenarios(tmp_path, capsys):
    rc = main(["scenarios", "--n", "2", "--seed", "7", "--out", str(tmp_path), "--json", "-"])
    written = json.loads(capsys.readouterr().out)["written"]
    assert rc == 0 and len(written) == 2
    from space_capture.envs import random_suite
    assert load_scenario(written[1]).with_(source="x") == random_suite(2, seed=7)[1].with_(source="x")


def test_bench_envelope_reports_the_oracle_and_capture_keys(tmp_path, capsys):
    out = tmp_path / "env.json"
    md = tmp_path / "env.md"
    rc = main(["bench", "--suite", "envelope", "--n", "2", "--seed", "4", "--trajectory", "predictive",
               "--until-capture", "--controller", "clik", "--markdown", str(md), "--json", str(out),
               "--no-progress"])
    assert rc == 0
    rows = json.loads(out.read_text())
    assert len(rows) == 2 and all(r["trajectory"] == "predictive" for r in rows)
    assert all(r["window"] in ("clear", "marginal", "none") for r in rows)
    assert all(isinstance(r["captured"], bool) for r in rows)
    assert all((r["capture_time_s"] is None) != r["captured"] for r in rows)
    assert "captured (clear)" in md.read_text()
    assert "predictive" in capsys.readouterr().out


def test_bench_rejects_an_unknown_suite(capsys):
    assert main(["bench", "--suite", "spiral"]) == 2
    assert "'random' or 'envelope'" in capsys.readouterr().err


@pytest.mark.parametrize("argv, message", [
    (["render", "--width", "0"], "--width 0"),
    (["render", "--out", "."], "is a directory"),
    (["render", "--out", "x.avi"], "must end in .mp4"),
    (["render", "--snapshot-at", "nan"], "--snapshot-at nan"),
    (["bench", "--markdown", "/proc/none/x.md"], "cannot create its folder"),
])
def test_bad_outputs_are_refused_before_any_episode(argv, message, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1  # one line, no traceback


def test_bench_survives_a_degenerate_row_and_writes_its_json(tmp_path):
    straight = load_scenario("training").with_(name="straight", q0=(1.5707963267948966, -1.0471975511965976, 0.0, 0.0, 0.0))
    path = tmp_path / "straight.toml"
    path.write_text(straight.to_toml())
    out = tmp_path / "r.json"
    assert main(["bench", "--scenario", str(path), "--json", str(out), "--no-progress"]) == 0
    rows = json.loads(out.read_text())
    assert [r["controller"] for r in rows] == ["clik", "fis-clik"]


@pytest.mark.parametrize("extra, message", [
    (["--scenario", "/nonexistent.toml"], "does not exist"),
    (["--scenario", "training", "--scenario", "typo.toml"], "typo.toml"),
    (["--seed", "-1"], "seed=-1"),
])
def test_train_refuses_bad_scenarios_and_settings_before_any_evaluation(tmp_path, extra, message, capsys):
    out = tmp_path / "run"
    assert main(["train", "--out", str(out), "--generations", "1", "--population", "4",
                 "--workers", "1", "--no-video", "--no-progress", *extra]) == 2
    assert message in capsys.readouterr().err
    assert not (out / "best.json").exists()


def test_more_bad_paths_get_one_line(tmp_path, capsys):
    afile = tmp_path / "a.txt"
    afile.write_text("x")
    assert main(["scenarios", "--out", str(afile)]) == 2
    assert main(["fis-plot", "--out", str(tmp_path / "x.xyz")]) == 2
    assert main(["fis-plot", str(tmp_path), "--out", str(tmp_path / "f.png")]) == 2  # a folder as Lambda
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 3 and all(line.startswith("space-capture") for line in err)


def test_resume_refuses_flags_that_contradict_the_checkpoint(tmp_path, capsys):
    out = tmp_path / "run"
    base = ["train", "--out", str(out), "--generations", "1", "--population", "4", "--workers", "1",
            "--no-video", "--no-progress"]
    assert main(base) == 0
    rc = main(["train", "--resume", str(out), "--seed", "9", "--scenario", "testing", "--no-video",
               "--no-progress", "--workers", "1"])
    err = capsys.readouterr().err
    assert rc == 2 and "--seed 9 (checkpoint: 0)" in err and "--scenario" in err


def test_a_second_trainer_on_the_same_folder_is_refused(tmp_path, capsys):
    import fcntl

    out = tmp_path / "run"
    out.mkdir()
    with open(out / ".lock", "a+") as held:  # as a running trainer holds it
        fcntl.flock(held, fcntl.LOCK_EX | fcntl.LOCK_NB)
        rc = main(["train", "--out", str(out), "--generations", "1", "--population", "4",
                   "--workers", "1", "--no-video", "--no-progress"])
    assert rc == 2 and "another trainer" in capsys.readouterr().err


def test_lambda_names_work_on_the_command_line_and_unknown_ones_list_the_shipped(tmp_path, capsys):
    out = tmp_path / "fis.png"
    assert main(["fis-plot", "paper_protocol", "--out", str(out)]) == 0 and out.stat().st_size > 10_000
    capsys.readouterr()
    rc = main(["bench", "--scenario", "training", "--controller", "fis-clik", "--lambda", "nosuch",
               "--no-progress"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "'nosuch'" in err[0] and "paper_protocol" in err[0]


def test_render_and_bench_videos_keep_the_high_quality_by_default():
    from space_capture.bench import BenchConfig
    from space_capture.cli import build_parser

    parser = build_parser()
    assert parser.parse_args(["render"]).quality == "high"
    assert parser.parse_args(["bench"]).quality == "high" and BenchConfig().render_quality == "high"
    assert parser.parse_args(["render", "--quality", "fast"]).quality == "fast"
