"""The GA: Table 4 settings on pygad, identical results on every backend, exact resume."""

import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import asdict

import numpy as np
import pytest

from space_capture.cli import main
from space_capture.controllers import FISCLIK
from space_capture.controllers import genes as G
from space_capture.errors import CheckpointError, SpaceCaptureError
from space_capture.train import GASettings, Trainer

SMOKE = GASettings(population=6, generations=2, elitism=1, tournament_size=2, seed=3)


def _run(tmp_path, name, **kwargs):
    return Trainer(SMOKE, tmp_path / name, progress=False, video=False, **kwargs).run()


@pytest.fixture(scope="module")
def serial(tmp_path_factory):
    return _run(tmp_path_factory.mktemp("ga"), "serial", workers=1)


def test_population_respects_the_gene_table(serial, tmp_path):
    t = Trainer(SMOKE, tmp_path / "x", progress=False, video=False, workers=1)
    pop = t.initial_population()
    assert pop.shape == (6, G.N_GENES)
    assert np.all(pop >= G.LOWER) and np.all(pop <= G.UPPER)
    np.testing.assert_array_equal(pop[:, G.INTEGER], np.round(pop[:, G.INTEGER]))
    assert serial.best_genes.shape == (30,)
    G.validate_lambda(serial.best_genes)


def test_pool_and_dask_backends_agree_with_serial(serial, tmp_path):
    pool = _run(tmp_path, "pool", workers=2)
    np.testing.assert_array_equal(pool.best_genes, serial.best_genes)
    assert pool.best_J == serial.best_J
    dask = _run(tmp_path, "dask", workers=2, dask="local")
    np.testing.assert_array_equal(dask.best_genes, serial.best_genes)
    assert dask.best_J == serial.best_J


def test_outputs_are_written_and_best_json_loads_into_fisclik(tmp_path, capsys):
    out = tmp_path / "run"
    rc = main(
        [
            "train",
            "--generations",
            "2",
            "--population",
            "6",
            "--elitism",
            "1",
            "--tournament-size",
            "2",
            "--workers",
            "1",
            "--out",
            str(out),
            "--no-progress",
            "--json",
            "-",
        ]
    )
    assert rc == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["status"] == "done" and summary["generations"] == 2 and len(summary["genes"]) == 30
    for name in ("best.json", "history.csv", "fitness.png", "best.mp4", "checkpoint.json"):
        assert (out / name).stat().st_size > 0, name
    rows = (out / "history.csv").read_text().splitlines()
    assert rows[0].startswith("generation,best_J,mean_J,worst_J") and len(rows) == 3
    ctrl = FISCLIK.from_lambda(out / "best.json")
    assert ctrl.meta["scenario"] == "training" and ctrl.meta["seed"] == 0
    assert ctrl.meta["best_J"] < 1e9 and "mujoco" in ctrl.meta["versions"]


def test_killed_run_resumes_to_the_same_result(tmp_path):
    args = [
        "--generations",
        "4",
        "--population",
        "6",
        "--elitism",
        "1",
        "--tournament-size",
        "2",
        "--seed",
        "5",
        "--workers",
        "1",
        "--no-video",
        "--no-progress",
    ]
    full = tmp_path / "full"
    assert main(["train", *args, "--out", str(full)]) == 0
    part = tmp_path / "part"
    proc = subprocess.Popen(
        [sys.executable, "-m", "space_capture.cli", "train", *args, "--out", str(part)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    ckpt = part / "checkpoint.json"
    deadline = time.time() + 120
    while time.time() < deadline:
        if ckpt.exists() and json.loads(ckpt.read_text())["generation"] >= 2:
            break
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    stopped_at = json.loads(ckpt.read_text())["generation"]
    assert 2 <= stopped_at < 4, "the run finished before it could be killed"
    assert main(["train", "--resume", str(part), "--workers", "1", "--no-video", "--no-progress"]) == 0
    a, b = json.loads((full / "best.json").read_text()), json.loads((part / "best.json").read_text())
    assert a["lambda"] == b["lambda"] and a["meta"]["best_J"] == b["meta"]["best_J"]
    ha = (full / "history.csv").read_text().splitlines()
    hb = (part / "history.csv").read_text().splitlines()
    assert [r.split(",")[:4] for r in ha] == [r.split(",")[:4] for r in hb]


def test_corrupt_checkpoint_fails_clearly(tmp_path, capsys):
    out = tmp_path / "bad"
    out.mkdir()
    (out / "checkpoint.json").write_text('{"format": "space-capture-ga-checkpoint", "vers')
    rc = main(["train", "--resume", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and "corrupt checkpoint" in err and "Traceback" not in err
    with pytest.raises(CheckpointError, match="no checkpoint"):
        Trainer.resume(tmp_path / "nowhere")


def test_mismatched_checkpoint_is_rejected(serial, tmp_path):
    out = tmp_path / "m"
    Trainer(SMOKE, out, progress=False, video=False, workers=1).run()
    other = GASettings(population=6, generations=2, elitism=1, tournament_size=2, seed=4)
    with pytest.raises(CheckpointError, match="seed=4"):
        Trainer.resume(out, expect=other)
    state = json.loads((out / "checkpoint.json").read_text())
    state["population"][0][0] = 99.0
    (out / "checkpoint.json").write_text(json.dumps(state))
    with pytest.raises(CheckpointError, match="was edited"):
        Trainer.resume(out)
    state.pop("digest")  # without a digest (an older checkpoint) the genes are still checked
    (out / "checkpoint.json").write_text(json.dumps(state))
    with pytest.raises(CheckpointError, match="gene 1"):
        Trainer.resume(out)


def test_bad_settings_are_rejected():
    with pytest.raises(SpaceCaptureError, match="elitism"):
        GASettings(population=4, elitism=4)


def test_ctrl_c_writes_the_checkpoint_and_exits_cleanly(tmp_path):
    out = tmp_path / "int"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "space_capture.cli",
            "train",
            "--generations",
            "100000",
            "--population",
            "6",
            "--elitism",
            "1",
            "--tournament-size",
            "2",
            "--workers",
            "2",
            "--out",
            str(out),
            "--no-video",
            "--no-progress",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    ckpt = out / "checkpoint.json"
    deadline = time.time() + 120
    while time.time() < deadline and not (ckpt.exists() and json.loads(ckpt.read_text())["generation"] >= 1):
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGINT)  # as a terminal's Ctrl-C: the whole process group
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130
    assert "interrupted after generation" in err and "Traceback" not in err
    state = json.loads(ckpt.read_text())
    assert 1 <= state["generation"] < 100000  # far more generations than a run reaches before the signal
    resumed = Trainer.resume(out, workers=1, progress=False, video=False)
    assert resumed.generation == state["generation"]


def test_multi_scenario_run_checkpoints_and_resumes_its_scenarios(tmp_path):
    settings = GASettings(population=4, generations=1, elitism=1, tournament_size=2, extra_scenarios=("testing",))
    assert settings.scenarios == ("training", "testing")
    out = tmp_path / "multi"
    r = Trainer(settings, out, workers=1, progress=False, video=False).run()
    assert r.best_J > 30000  # the sum of two episodes
    again = Trainer.resume(out, workers=1, progress=False, video=False)
    assert again.settings == settings
    assert FISCLIK.from_lambda(out / "best.json").meta["extra_scenarios"] == ["testing"]


def test_settings_base_is_checked_and_gives_the_scenarios_that_base():
    with pytest.raises(SpaceCaptureError, match="base='orbit'"):
        GASettings(base="orbit")
    assert GASettings().scenarios == "training"  # the paper's settings pass the name as before
    ff = GASettings(base="free-floating", extra_scenarios=("testing",))
    assert [s.base for s in ff.scenarios] == ["free-floating", "free-floating"]
    assert [s.name for s in ff.scenarios] == ["training", "testing"]


def test_settings_until_capture_is_checked_and_checkpointed(tmp_path):
    with pytest.raises(SpaceCaptureError, match="until_capture='yes'"):
        GASettings(until_capture="yes")  # type: ignore[arg-type]
    s = GASettings(problem="clik-weights", population=4, generations=1, until_capture=True)
    assert GASettings.from_dict(asdict(s)) == s
    assert GASettings.from_dict({k: v for k, v in asdict(s).items() if k != "until_capture"}).until_capture is False
