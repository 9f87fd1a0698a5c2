"""The space-capture command line: render writes a decodable MP4 of a tumbling target."""

import json
import os
import shlex
import subprocess
import sys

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


#: the shortest training run: one generation of four, in process, no video or progress bar
QUICK_TRAIN = ["--generations", "1", "--population", "4", "--workers", "1", "--no-video", "--no-progress"]


def test_render_writes_an_mp4_whose_frames_show_the_tumbling_target(tmp_path, short_scenario):
    out = tmp_path / "capture.mp4"
    rc = main(
        [
            "render",
            "--scenario",
            str(short_scenario),
            "--out",
            str(out),
            "--width",
            "160",
            "--height",
            "128",
            "--camera",
            "oblique",
        ]
    )
    assert rc == 0
    frames = read_mp4(out)
    assert frames.shape == (11, 128, 160, 3)  # reset frame + 10 control steps
    diff = np.abs(frames[-1].astype(int) - frames[0].astype(int)).mean()
    assert diff > 0.5
    other = tmp_path / "overview.mp4"  # the camera is honoured: another camera, another view
    assert (
        main(
            [
                "render",
                "--scenario",
                str(short_scenario),
                "--out",
                str(other),
                "--width",
                "160",
                "--height",
                "128",
                "--camera",
                "overview",
            ]
        )
        == 0
    )
    assert np.abs(read_mp4(other)[0].astype(int) - frames[0].astype(int)).mean() > 5


def test_render_json_to_stdout_is_pure_json(tmp_path, short_scenario, capsys):
    out = tmp_path / "c.mp4"
    rc = main(
        [
            "render",
            "--scenario",
            str(short_scenario),
            "--out",
            str(out),
            "--width",
            "64",
            "--height",
            "48",
            "--json",
            "-",
        ]
    )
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
    rc = main(
        [
            "bench",
            "--suite",
            "envelope",
            "--n",
            "2",
            "--seed",
            "4",
            "--trajectory",
            "predictive",
            "--until-capture",
            "--controller",
            "clik",
            "--markdown",
            str(md),
            "--json",
            str(out),
            "--no-progress",
        ]
    )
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


@pytest.mark.parametrize(
    "argv, message",
    [
        (["render", "--width", "0"], "--width 0"),
        (["render", "--out", "."], "is a directory"),
        (["render", "--out", "x.avi"], "must end in .mp4"),
        (["render", "--snapshot-at", "nan"], "--snapshot-at nan"),
        (["bench", "--markdown", "/proc/none/x.md"], "cannot create its folder"),
    ],
)
def test_bad_outputs_are_refused_before_any_episode(argv, message, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1  # one line, no traceback


def test_bench_survives_a_degenerate_row_and_writes_its_json(tmp_path):
    q0 = (1.5707963267948966, -1.0471975511965976, 0.0, 0.0, 0.0)
    straight = load_scenario("training").with_(name="straight", q0=q0)
    path = tmp_path / "straight.toml"
    path.write_text(straight.to_toml())
    out = tmp_path / "r.json"
    assert main(["bench", "--scenario", str(path), "--json", str(out), "--no-progress"]) == 0
    rows = json.loads(out.read_text())
    assert [r["controller"] for r in rows] == ["clik", "fis-clik"]


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--scenario", "/nonexistent.toml"], "does not exist"),
        (["--scenario", "training", "--scenario", "typo.toml"], "typo.toml"),
        (["--seed", "-1"], "seed=-1"),
    ],
)
def test_train_refuses_bad_scenarios_and_settings_before_any_evaluation(tmp_path, extra, message, capsys):
    out = tmp_path / "run"
    assert (
        main(
            [
                "train",
                "--out",
                str(out),
                *QUICK_TRAIN,
                *extra,
            ]
        )
        == 2
    )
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
    base = [
        "train",
        "--out",
        str(out),
        *QUICK_TRAIN,
    ]
    assert main(base) == 0
    rc = main(
        [
            "train",
            "--resume",
            str(out),
            "--seed",
            "9",
            "--scenario",
            "testing",
            "--no-video",
            "--no-progress",
            "--workers",
            "1",
        ]
    )
    err = capsys.readouterr().err
    assert rc == 2 and "--seed 9 (checkpoint: 0)" in err and "--scenario" in err


def test_a_second_trainer_on_the_same_folder_is_refused(tmp_path, capsys):
    import fcntl

    out = tmp_path / "run"
    out.mkdir()
    with open(out / ".lock", "a+") as held:  # as a running trainer holds it
        fcntl.flock(held, fcntl.LOCK_EX | fcntl.LOCK_NB)
        rc = main(
            [
                "train",
                "--out",
                str(out),
                *QUICK_TRAIN,
            ]
        )
    assert rc == 2 and "another trainer" in capsys.readouterr().err


def _unwritable(monkeypatch):
    """Folders named ``ro`` read as read-only to the probe (root ignores permissions, so a
    chmod cannot show it), and no episode or training may start."""
    import errno
    import tempfile
    from pathlib import Path

    real = tempfile.TemporaryFile

    def fail(*a, dir=None, **k):
        if "ro" in Path(dir).parts:
            raise OSError(errno.EROFS, os.strerror(errno.EROFS))
        return real(*a, dir=dir, **k)

    def no_work(*a, **k):
        raise AssertionError("work started before the output was checked")

    monkeypatch.setattr("space_capture.fileio.tempfile.TemporaryFile", fail)
    monkeypatch.setattr("space_capture.bench.rollout", no_work)  # first: importing bench binds rollout
    monkeypatch.setattr("space_capture.rollout.rollout", no_work)
    monkeypatch.setattr("space_capture.bench.run_bench", no_work)
    monkeypatch.setattr("space_capture.train.Trainer.run", no_work)


@pytest.mark.parametrize(
    "argv",
    [
        ["train", "--out", "{d}/ro", "--generations", "1", "--population", "4", "--workers", "1"],
        ["bench", "--json", "{d}/ro/r.json"],
        ["bench", "--markdown", "{d}/ro/r.md"],
        ["bench", "--plots", "{d}/ro/plots"],
        ["bench", "--video", "{d}/ro"],
        ["render", "--out", "{d}/ro/v.mp4"],
        ["render", "--out", "{d}/ok/v.mp4", "--snapshot", "{d}/ro/s.png"],
        ["render", "--out", "{d}/ok/v.mp4", "--json", "{d}/ro/s.json"],
        ["scenarios", "--out", "{d}/ro"],
    ],
)
def test_a_read_only_or_full_output_is_refused_before_any_work(tmp_path, monkeypatch, capsys, argv):
    _unwritable(monkeypatch)
    assert main([a.format(d=tmp_path) for a in argv]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Read-only file system" in err and str(tmp_path / "ro") in err


@pytest.mark.skipif(os.geteuid() == 0, reason="root ignores file permissions")
def test_a_chmod_read_only_out_is_refused(tmp_path, capsys):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        assert main(["bench", "--json", str(ro / "r.json")]) == 2
        assert main(["scenarios", "--out", str(ro)]) == 2
    finally:
        ro.chmod(0o755)
    assert capsys.readouterr().err.count("Permission denied") == 2


def test_a_full_disk_at_write_time_keeps_the_other_outputs(tmp_path, short_scenario, monkeypatch, capsys):
    """The Markdown table hits a full disk: the JSON is still written, and one line says so."""
    import errno

    from space_capture import fileio

    real_replace = fileio.os.replace

    def replace(src, dst):
        if str(dst).endswith(".md"):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real_replace(src, dst)

    monkeypatch.setattr(fileio.os, "replace", replace)
    out, md = tmp_path / "r.json", tmp_path / "r.md"
    rc = main(
        [
            "bench",
            "--scenario",
            str(short_scenario),
            "--controller",
            "zero",
            "--json",
            str(out),
            "--markdown",
            str(md),
            "--no-progress",
        ]
    )
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and f"{md}: cannot write the Markdown table" in err
    assert json.loads(out.read_text())[0]["controller"] == "zero"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.json", "short.toml"]  # no half file


def test_a_figure_that_cannot_be_written_loses_no_result(tmp_path, short_scenario, monkeypatch, capsys):
    from space_capture.errors import OutputError

    def full(result, path):
        raise OutputError(f"{path}: cannot write the figure (No space left on device)")

    monkeypatch.setattr("space_capture.plots.plot_motion", full)
    out = tmp_path / "r.json"
    rc = main(
        [
            "bench",
            "--scenario",
            str(short_scenario),
            "--controller",
            "zero",
            "--controller",
            "clik",
            "--json",
            str(out),
            "--plots",
            str(tmp_path / "plots"),
            "--no-progress",
        ]
    )
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "motion_short_zero.png" in err and "1 more" in err
    assert [r["controller"] for r in json.loads(out.read_text())] == ["zero", "clik"]
    assert (tmp_path / "plots" / "states_short_clik.png").is_file()  # the other figures were written


def test_a_checkpoint_that_cannot_be_written_stops_training_with_one_line(
    tmp_path, short_scenario, monkeypatch, capsys
):
    from space_capture.errors import OutputError

    def full(path, state):
        raise OutputError(f"{path}: cannot write the output (No space left on device)")

    monkeypatch.setattr("space_capture.train.checkpoint.save_checkpoint", full)  # the background writer's
    rc = main(
        [
            "train",
            "--out",
            str(tmp_path / "run"),
            "--scenario",
            str(short_scenario),
            *QUICK_TRAIN,
        ]
    )
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "checkpoint.json: cannot write" in err


@pytest.mark.parametrize(
    "argv, message",
    [
        (["bench", "--controller", "clik", "--controller", "bogus"], "controller='bogus'"),
        (
            ["bench", "--controller", "clik", "--controller", "fis-clik", "--lambda", "/nonexistent.json"],
            "/nonexistent.json",
        ),
        (["train", "--out", "{d}/run", "--workers", "0"], "--workers 0 must be in [1, 512]"),
        (["train", "--out", "{d}/run", "--workers", "100000"], "--workers 100000 must be in [1, 512]"),
        (["train", "--out", "{d}/run", "--dask", "local", "--dask-timeout", "0"], "--dask-timeout 0.0"),
        (["train", "--out", "{d}/run", "--trajectory", "bogus"], "invalid choice: 'bogus'"),
        (["render", "--width", "abc"], "invalid int value: 'abc'"),
    ],
)
def test_bad_controllers_workers_and_arguments_are_one_line_before_any_work(
    tmp_path, monkeypatch, capsys, argv, message
):
    import space_capture.bench

    run_bench = space_capture.bench.run_bench
    _unwritable(monkeypatch)  # any episode or training started fails the test
    monkeypatch.setattr("space_capture.bench.run_bench", run_bench)  # bench checks its controllers
    try:
        rc = main([a.format(d=tmp_path) for a in argv])
    except SystemExit as exc:  # argparse's own errors
        rc = exc.code  # type: ignore[assignment]  # argparse exits with an int
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and message in err


def test_render_base_free_floating_writes_an_mp4_with_the_start_marks(tmp_path, short_scenario, capsys):
    out, fixed = tmp_path / "ff.mp4", tmp_path / "fixed.mp4"
    args = ["--scenario", str(short_scenario), "--width", "160", "--height", "128", "--controller", "clik"]
    assert main(["render", *args, "--out", str(out), "--base", "free-floating", "--json", "-"]) == 0
    assert json.loads(capsys.readouterr().out)["base"] == "free-floating"
    assert main(["render", *args, "--out", str(fixed)]) == 0
    # the ghost of the servicer's start makes the first frames differ from the fixed base's
    assert np.abs(read_mp4(out)[0].astype(int) - read_mp4(fixed)[0].astype(int)).mean() > 0.5


def test_unknown_base_on_the_cli_is_an_error_rc_2(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["bench", "--base", "wobbly"])
    assert exc.value.code == 2
    assert "invalid choice: 'wobbly'" in capsys.readouterr().err


def test_a_scenario_file_with_an_unknown_base_is_a_one_line_error(tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_text(load_scenario("training").to_toml().replace("[servicer]\n", '[servicer]\nbase = "orbiting"\n'))
    assert main(["bench", "--scenario", str(path), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert "servicer.base" in err and "'orbiting'" in err and "\n" not in err


def test_train_base_free_floating_is_checkpointed_and_resume_refuses_another_base(tmp_path, capsys):
    out = tmp_path / "run"
    rc = main(
        [
            "train",
            "--base",
            "free-floating",
            "--problem",
            "clik-weights",
            "--generations",
            "1",
            "--population",
            "4",
            "--workers",
            "1",
            "--out",
            str(out),
            "--no-progress",
            "--no-video",
        ]
    )
    assert rc == 0
    best = json.loads((out / "best.json").read_text())
    assert best["meta"]["settings"]["base"] == "free-floating"
    rc = main(["train", "--resume", str(out), "--base", "fixed", "--no-progress", "--no-video"])
    assert rc == 2 and "--base 'fixed' (checkpoint: 'free-floating')" in capsys.readouterr().err


def test_train_until_capture_is_checkpointed_and_resume_refuses_to_drop_it(tmp_path, capsys):
    out = tmp_path / "run"
    argv = ["--problem", "clik-weights", "--generations", "1", "--population", "4", "--workers", "1"]
    rc = main(["train", "--until-capture", *argv, "--out", str(out), "--no-progress", "--no-video"])
    assert rc == 0
    assert json.loads((out / "best.json").read_text())["meta"]["settings"]["until_capture"] is True
    other = tmp_path / "other"
    assert main(["train", *argv, "--out", str(other), "--no-progress", "--no-video"]) == 0
    capsys.readouterr()
    rc = main(["train", "--resume", str(other), "--until-capture", "--no-progress", "--no-video"])
    assert rc == 2 and "--until-capture True (checkpoint: False)" in capsys.readouterr().err


def test_lambda_names_work_on_the_command_line_and_unknown_ones_list_the_shipped(tmp_path, capsys):
    out = tmp_path / "fis.png"
    assert main(["fis-plot", "paper_protocol", "--out", str(out)]) == 0 and out.stat().st_size > 10_000
    capsys.readouterr()
    rc = main(["bench", "--scenario", "training", "--controller", "fis-clik", "--lambda", "nosuch", "--no-progress"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "'nosuch'" in err[0] and "paper_protocol" in err[0]


def test_render_and_bench_videos_keep_the_high_quality_by_default():
    from space_capture.bench import BenchConfig
    from space_capture.cli import build_parser

    parser = build_parser()
    assert parser.parse_args(["render"]).quality == "high"
    assert parser.parse_args(["bench"]).quality == "high" and BenchConfig().render_quality == "high"
    assert parser.parse_args(["render", "--quality", "fast"]).quality == "fast"


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["bench", "--suite", "envelope", "--n", "100000000000"], "--n 100000000000 must be between 1 and 100000"),
        (["bench", "--scenario", "training", "--n", "3"], "--n chooses the drawn scenarios: give --suite too"),
        (["bench", "--seed", "3"], "--seed chooses the drawn scenarios: give --suite too"),
        (["scenarios", "--n", "2"], "--n chooses the drawn scenarios: give --out too"),
        (["scenarios", "--suite", "envelope"], "--suite chooses the scenarios to write: give --out DIR too"),
        (["bench", "--json", "-", "--markdown", "-"], "--json - and --markdown - both write to stdout"),
        (["train", "--resume", "/nonexistent/a", "--out", "/nonexistent/b"], "a resumed run writes into its own"),
        (["render", "--snapshot-at", "0.5"], "--snapshot-at places the snapshot: give --snapshot FILE too"),
        (["render", "--lambda", "paper_protocol"], "--lambda 'paper_protocol' is read by fis-clik only"),
        (["bench", "--clik-weights", "clik_tuned"], "--clik-weights 'clik_tuned' is read by clik-tuned only"),
        (["bench", "--controller", "clik", "--controller", "clik"], "--controller clik given more than once"),
        (["train", "--dask", "", "--out", "/nonexistent/x"], "dask='' must be a scheduler address"),
        (["train", "--seed", str(2**32), "--out", "/nonexistent/x"], "seed=4294967296 is invalid"),
    ],
)
def test_flags_that_would_be_ignored_or_hang_are_one_line_errors(argv, message, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err


def test_markdown_dash_writes_the_table_to_stdout(capsys):
    argv = ["bench", "--scenario", "training", "--controller", "zero", "--markdown", "-", "--no-progress"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert out.startswith("| scenario | controller | J |") and "| training | zero |" in out


def test_render_refuses_frames_that_would_not_fit_in_memory_before_rendering_any(tmp_path, capsys):
    rc = main(["render", "--width", "8192", "--height", "8192", "--out", str(tmp_path / "x.mp4")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "\n" not in err and "--width 8192 --height 8192" in err and "GiB of memory" in err
    assert not (tmp_path / "x.mp4").exists()


@pytest.mark.parametrize("code", [0, 2, 130, "interrupt"])
def test_the_command_exits_with_mains_status_and_ignores_ctrl_c_in_its_shutdown(monkeypatch, capsys, code):
    """``space-capture`` is :func:`run`: main's status (130 and one line for a Ctrl-C that
    beats main's own handling, in the parser's imports), and once the command is done a
    further Ctrl-C cannot kill the shutting-down interpreter (it would exit -SIGINT)."""
    import signal

    from space_capture import cli

    def fake_main():
        if code == "interrupt":
            raise KeyboardInterrupt
        return code

    monkeypatch.setattr(cli, "main", fake_main)
    before = signal.getsignal(signal.SIGINT)
    try:
        with pytest.raises(SystemExit) as exit_:
            cli.run()
        assert exit_.value.code == (130 if code == "interrupt" else code)
        assert signal.getsignal(signal.SIGINT) == signal.SIG_IGN
        assert capsys.readouterr().err == ("space-capture: interrupted\n" if code == "interrupt" else "")
    finally:
        signal.signal(signal.SIGINT, before)


@pytest.mark.parametrize(
    "argv",
    [
        ["bench", "--json", "{f}.json", "--markdown", "{f}.json"],
        ["fis-plot", "--out", "{f}.png", "--json", "{f}.png"],
        ["render", "--out", "{f}.mp4", "--json", "{f}.mp4"],
    ],
)
def test_two_outputs_naming_one_file_are_refused_before_any_work(tmp_path, capsys, argv):
    f = str(tmp_path / "same")
    args = [a.format(f=f) for a in argv]
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert "both write" in err and "give them different files" in err and "\n" not in err
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize(
    "argv",
    [
        ["bench", "--scenario", "training", "--controller", "zero", "--json", "{p}.json"],
        ["bench", "--scenario", "training", "--controller", "zero", "--markdown", "{p}.md"],
        ["bench", "--scenario", "training", "--controller", "zero", "--plots", "{p}"],
        ["render", "--out", "{p}.mp4"],
        ["render", "--snapshot", "{p}.png"],
        ["fis-plot", "--out", "{p}.png"],
        ["train", "--out", "{p}"],
        ["train", "--resume", "{p}"],
        ["scenarios", "--out", "{p}"],
    ],
)
def test_a_path_the_system_cannot_take_is_a_one_line_error_naming_the_flag(tmp_path, capsys, argv):
    p = str(tmp_path / ("z" * 300))  # a name longer than any file system's 255 bytes
    args = [a.format(p=p) for a in argv]
    assert main([*args, "--no-progress"] if args[0] == "bench" else args) == 2
    err = capsys.readouterr().err.strip()
    assert "not a usable path" in err and "\n" not in err
    assert f"{args[-2]} " in err or "checkpoint" in err


@pytest.mark.parametrize(
    "argv",
    [
        ["train", "--out", ""],
        ["train", "--resume", ""],
        ["train", "--out", "x", "--scenario", ""],
        ["bench", "--scenario", "training", "--controller", "zero", "--plots", ""],
        ["bench", "--scenario", "training", "--controller", "zero", "--video", ""],
        ["bench", "--scenario", "training", "--controller", "zero", "--json", ""],
        ["bench", "--controller", "zero", "--scenario", ""],
        ["render", "--out", ""],
        ["render", "--lambda", ""],
        ["fis-plot", ""],
        ["scenarios", "--out", ""],
    ],
)
def test_an_empty_path_is_refused_naming_the_flag_not_taken_for_the_working_directory(
    tmp_path, monkeypatch, capsys, argv
):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as exit_:
        main(argv)
    assert exit_.value.code == 2
    err = capsys.readouterr().err.strip()
    assert "'' is an empty path" in err and "\n" not in err
    assert (f"argument {argv[-2]}" if argv[-2].startswith("--") else "argument lambda_file") in err
    assert not any(tmp_path.iterdir())  # nothing written to the working directory


@pytest.mark.parametrize(
    "argv",
    [
        ["train", "--generations", "0", "--out", "a/b/c"],
        ["train", "--scenario", "no-such-scenario", "--out", "a/b/c"],
        ["bench", "--controller", "bogus", "--plots", "a/b/c", "--json", "a/d/e.json"],
        ["bench", "--scenario", "no-such-scenario", "--controller", "zero", "--video", "a/b/c", "--no-progress"],
        ["render", "--scenario", "no-such-scenario", "--out", "a/b/c.mp4"],
        ["scenarios", "--n", "0", "--out", "a/b/c"],
    ],
)
def test_a_refused_command_leaves_no_output_folder_it_made(tmp_path, monkeypatch, capsys, argv):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "a").mkdir()  # a folder that was there stays
    assert main(argv) == 2
    assert "\n" not in capsys.readouterr().err.strip()
    assert [p.name for p in tmp_path.iterdir()] == ["a"] and not any((tmp_path / "a").iterdir())


def test_a_refused_command_keeps_a_folder_the_user_had_even_named_through_dot_dot(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "results").mkdir()
    argv = ["bench", "--plots", "tmp/../results", "--controller", "fis-clik", "--lambda", "bad", "--no-progress"]
    assert main(argv) == 2
    assert main(["render", "--out", "build/../results/c.mp4", "--controller", "bogus"]) == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == ["results"]


@pytest.mark.parametrize("command", [["scenarios", "--n", "1", "--out", "s"], ["train", "--out", "t"]])
def test_scenarios_and_train_refuse_a_json_folder_before_any_work(tmp_path, monkeypatch, capsys, command):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "taken").mkdir()
    assert main([*command, "--json", "taken"]) == 2
    assert "--json 'taken' is a directory" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["taken"]


def test_a_command_that_succeeds_keeps_the_folders_it_made(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["scenarios", "--n", "1", "--out", "x/y"]) == 0
    assert len(list((tmp_path / "x" / "y").iterdir())) == 1


def test_a_fifo_as_lambda_file_is_refused_not_read_forever(tmp_path, capsys):
    fifo = tmp_path / "lambda.json"
    os.mkfifo(fifo)
    assert main(["fis-plot", str(fifo), "--out", str(tmp_path / "x.png")]) == 2
    assert "not a regular file" in capsys.readouterr().err


def test_a_closed_stdout_ends_the_command_quietly_with_sigpipes_status(tmp_path):
    cmd = [sys.executable, "-m", "space_capture.cli", "fis-plot", "--out", str(tmp_path / "f.png"), "--json", "-"]
    # a reader that leaves at once; the JSON is written after the figure, into the closed pipe
    proc = subprocess.run(
        f"{shlex.join(cmd)} | true; echo \"status ${{PIPESTATUS[0]}}\"",
        shell=True, executable="/bin/bash", capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert proc.stdout.strip().endswith("status 141"), proc.stdout + proc.stderr
    assert "Traceback" not in proc.stderr and "BrokenPipeError" not in proc.stderr


def test_an_odd_frame_size_is_padded_and_the_message_says_so(tmp_path, capsys):
    from space_capture.video import read_mp4

    out = tmp_path / "odd.mp4"
    assert main(["render", "--width", "63", "--height", "47", "--out", str(out)]) == 0
    assert "63x47 padded to 64x48" in capsys.readouterr().out
    assert read_mp4(out).shape[1:] == (48, 64, 3)
