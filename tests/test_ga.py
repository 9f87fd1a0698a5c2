"""The GA: Table 4 settings on pygad, identical results on every backend, exact resume."""

import contextlib
import json
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import asdict

import numpy as np
import pytest

from space_capture.cli import main
from space_capture.controllers import FISCLIK
from space_capture.controllers import genes as G
from space_capture.errors import CheckpointError, SpaceCaptureError
from space_capture.train import GASettings, Trainer
from space_capture.train.ga import MAX_WORKERS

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
    try:
        while time.time() < deadline and not (ckpt.exists() and json.loads(ckpt.read_text())["generation"] >= 1):
            time.sleep(0.05)
        os.killpg(proc.pid, signal.SIGINT)  # as a terminal's Ctrl-C: the whole process group
        _, err = proc.communicate(timeout=120)
    finally:  # whatever failed, no trainer or worker outlives the test
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 130
    assert "interrupted after generation" in err and "Traceback" not in err
    state = json.loads(ckpt.read_text())
    assert 1 <= state["generation"] < 100000  # far more generations than a run reaches before the signal
    resumed = Trainer.resume(out, workers=1, progress=False, video=False)
    assert resumed.generation == state["generation"]


def test_a_ctrl_c_whose_keyboard_interrupt_is_swallowed_still_stops_the_run_at_the_next_generation(tmp_path):
    """A KeyboardInterrupt raised where it is swallowed (a finaliser's: Python only prints
    it) must not let the run go on: the latch stops it at the next generation boundary,
    with the checkpoint of the last whole generation."""
    out = tmp_path / "latched"
    trainer = Trainer(
        GASettings(population=4, generations=40, elitism=1, tournament_size=2), out, progress=False, video=False
    )
    own = trainer._on_generation

    def on_generation(ga):
        own(ga)
        if ga.generations_completed == 2:
            with contextlib.suppress(KeyboardInterrupt):  # Ctrl-C, its KeyboardInterrupt lost
                signal.raise_signal(signal.SIGINT)

    trainer._on_generation = on_generation  # type: ignore[method-assign]
    result = trainer.run()
    assert result.interrupted and result.generations == 2
    assert json.loads((out / "checkpoint.json").read_text())["generation"] == 2
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # the latch is gone
    assert Trainer.resume(out, workers=1, progress=False, video=False).generation == 2


def test_a_ctrl_c_while_the_last_checkpoint_is_written_reports_the_interrupted_run(tmp_path, monkeypatch):
    """The checkpoints are written on a background thread: a Ctrl-C that arrives while the
    trainer waits for the last one is handled as any other (the outputs are written and the
    run can resume), not raised out of ``run`` (a red-team pass found it escaped)."""
    from space_capture.train import checkpoint

    out, writes = tmp_path / "last", []
    real = checkpoint.save_checkpoint

    def save(path, state):
        writes.append(state["generation"])
        if len(writes) == SMOKE.generations:  # the last generation's write: Ctrl-C meanwhile
            real(path, state)
            raise KeyboardInterrupt
        real(path, state)

    monkeypatch.setattr(checkpoint, "save_checkpoint", save)
    result = Trainer(SMOKE, out, progress=False, video=False).run()
    assert result.interrupted and result.generations == SMOKE.generations
    assert (out / "best.json").exists() and json.loads((out / "checkpoint.json").read_text())["generation"] == 2
    assert not [t for t in threading.enumerate() if t.name.startswith("checkpoint")]  # the writer is gone


def test_resume_refuses_a_scenario_file_that_changed_since_the_checkpoint(tmp_path):
    """The resumed run would score its new evaluations on another episode than the restored
    ones (before, a red-team pass found it mixed both silently)."""
    from space_capture.envs import load_scenario

    path = tmp_path / "sc.toml"
    path.write_text(load_scenario("training").with_(name="sc").to_toml())
    settings = GASettings(population=4, generations=2, elitism=1, tournament_size=2, scenario=str(path))
    Trainer(settings, tmp_path / "run", workers=1, progress=False, video=False).run()
    again = Trainer.resume(tmp_path / "run", workers=1, progress=False, video=False)  # unchanged: resumes
    assert again.generation == 2
    path.write_text(load_scenario("training").with_(name="sc", target_omega0=(0.0, 0.1, 0.0)).to_toml())
    with pytest.raises(CheckpointError, match=r"sc\.toml.*changed since the checkpoint"):
        Trainer.resume(tmp_path / "run", workers=1, progress=False, video=False)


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


def _one_line(err) -> str:
    msg = str(err.value)
    assert "\n" not in msg, msg
    return msg


@pytest.mark.parametrize("workers", ["x", 2.5, 0, -3, True, False, None, np.float64(2.0), 513, 100_000])
def test_trainer_refuses_workers_that_are_not_an_integer_from_one_to_the_cap_at_construction(tmp_path, workers):
    with pytest.raises(SpaceCaptureError) as err:
        Trainer(SMOKE, tmp_path / "run", workers=workers, progress=False, video=False)
    msg = _one_line(err)
    assert f"workers={workers!r}" in msg and f"must be an integer in [1, {MAX_WORKERS}]" in msg
    assert not (tmp_path / "run").exists()  # refused before any folder is made


@pytest.mark.parametrize("workers", [1, 2, np.int64(3)])
def test_trainer_accepts_the_workers_train_accepts(tmp_path, workers):
    assert Trainer(SMOKE, tmp_path / "run", workers=workers).workers == workers


@pytest.mark.parametrize(
    "kwargs, fragment",
    [
        ({"settings": {"population": 4}}, "settings={'population': 4} must be a GASettings"),
        ({"out_dir": 3}, "out_dir=3 must be a folder path"),
        ({"out_dir": None}, "out_dir=None must be a folder path"),
        ({"dask": 8786}, "dask=8786 must be a scheduler address"),
        ({"dask_timeout": 0}, "dask_timeout=0 must be a number of seconds in (0, 3600]"),
        ({"dask_timeout": 1e9}, "dask_timeout=1000000000.0 must be a number of seconds in (0, 3600]"),
        ({"dask": ""}, "dask='' must be a scheduler address"),
        ({"dask_timeout": float("nan")}, "dask_timeout=nan must be"),
        ({"dask_timeout": True}, "dask_timeout=True must be"),
    ],
)
def test_trainer_refuses_bad_arguments_naming_them(tmp_path, kwargs, fragment):
    args = {"settings": SMOKE, "out_dir": tmp_path / "run", **kwargs}
    with pytest.raises(SpaceCaptureError) as err:
        Trainer(args.pop("settings"), args.pop("out_dir"), **args)
    assert fragment in _one_line(err)


@pytest.mark.parametrize("name", ["file", "file/below"])
def test_an_out_dir_that_is_a_file_is_an_output_error_naming_it(tmp_path, name):
    from space_capture.errors import OutputError

    (tmp_path / "file").write_text("x")
    out = tmp_path / name
    with pytest.raises(OutputError) as err:
        Trainer(SMOKE, out, workers=1, progress=False, video=False).run()
    msg = _one_line(err)
    assert "out_dir" in msg and str(tmp_path / "file") in msg


@pytest.mark.parametrize(
    "changes, key",
    [
        ({"scenario": "missing.toml"}, "scenario='missing.toml'"),
        ({"scenario": "nope"}, "scenario='nope'"),
        ({"extra_scenarios": ("missing.toml",)}, "extra_scenarios[0]='missing.toml'"),
        ({"extra_scenarios": ("testing", "README.md")}, "extra_scenarios[1]='README.md'"),
        ({"scenario": "x" * 5000 + ".toml"}, "scenario='xxx"),
    ],
)
def test_a_scenario_that_does_not_load_is_refused_at_construction_naming_its_setting(tmp_path, changes, key):
    from dataclasses import replace

    from space_capture.errors import ScenarioError

    with pytest.raises(ScenarioError) as err:
        Trainer(replace(SMOKE, **changes), tmp_path / "run", workers=1)
    msg = _one_line(err)
    assert msg.startswith(f"GA setting {key}") and "does not load" in msg


@pytest.mark.parametrize(
    "changes, rule",
    [
        ({"population": 2}, "population=2 is invalid: must be an integer in [4, 16384]"),
        ({"population": 10**8}, "population=100000000 is invalid: must be an integer in [4, 16384]"),
        ({"generations": 0}, "generations=0 is invalid: must be an integer in [1, 1000000]"),
        ({"generations": 10**12}, "generations=1000000000000 is invalid: must be an integer in [1, 1000000]"),
        ({"population": 6, "elitism": 10}, "elitism=10 is invalid: must be an integer >= 0 and less than population=6"),
        ({"elitism": -1}, "elitism=-1 is invalid: must be an integer >= 0 and less than population=20"),
        (
            {"population": 6, "tournament_size": 7},
            "tournament_size=7 is invalid: must be an integer in [1, population=6]",
        ),
        ({"crossover_probability": 1.5}, "crossover_probability=1.5 is invalid: must be a probability in [0, 1]"),
        ({"mutation_probability": -0.1}, "mutation_probability=-0.1 is invalid: must be a probability in [0, 1]"),
        ({"crossover": "blend"}, "crossover='blend' is invalid: must be one of scattered, single_point"),
        ({"penalty": 0.0}, "penalty=0.0 is invalid: must be a finite number > 0"),
        ({"trajectory": "curved"}, "trajectory='curved' is invalid: must be one of direct, predictive"),
        ({"base": "orbit"}, "base='orbit' is invalid: must be one of fixed, free-floating"),
        ({"seed": -1}, "seed=-1 is invalid: must be a Python int in [0, 2**32 - 1 = 4294967295]"),
        ({"population": np.arange(4)}, "population=array([0, 1, 2, 3]) is invalid: must be an integer"),
    ],
)
def test_bad_settings_name_the_field_the_value_and_the_rule(changes, rule):
    with pytest.raises(SpaceCaptureError) as err:
        GASettings(**changes)
    assert f"GA setting {rule}" in _one_line(err)


def _crafted_checkpoint(out, settings: dict, **changes) -> None:
    """A checkpoint at generation 0 written by hand (without a digest, as an older one)."""
    import random
    from types import SimpleNamespace

    from space_capture.train.ga import _rng_to_json

    fresh = SimpleNamespace(numpy_random_generator=np.random.RandomState(0), python_random_generator=random.Random(0))
    numpy_rng, python_rng = _rng_to_json(fresh)
    state = {
        "format": "space-capture-ga-checkpoint",
        "version": 1,
        "settings": settings,
        "generation": 0,
        "population": [G.load_lambda("default")[0].tolist()] * 6,
        "fitness": [0.0] * 6,
        "numpy_rng": numpy_rng,
        "python_rng": python_rng,
        "best": {"J": 1.0, "genes": G.load_lambda("default")[0].tolist()},
        "history": [],
        "cache": {},
        **changes,
    }
    out.mkdir(exist_ok=True)
    (out / "checkpoint.json").write_text(json.dumps(state))


@pytest.mark.parametrize(
    ("changes", "fragment"),
    [
        ({"best": {"J": -5.0, "genes": None}}, "best = {'J': -5.0, 'genes': None} must hold a J >= 0"),
        ({"best": {"J": 3.0, "genes": None}}, "must hold a J >= 0 with its genes, or J inf and no genes"),
        ({"fitness": [1.0] * 6}, "fitness must hold real numbers <= 0"),
        ({"cache": {"k": -1.0}}, "cache must map gene keys to real numbers >= 0"),
    ],
)
def test_a_crafted_checkpoint_with_impossible_scores_is_refused(tmp_path, changes, fragment):
    _crafted_checkpoint(tmp_path, asdict(SMOKE), **changes)
    with pytest.raises(CheckpointError) as err:
        Trainer.resume(tmp_path, workers=1)
    assert fragment in _one_line(err)


def test_a_crafted_checkpoint_resumes(tmp_path):
    _crafted_checkpoint(tmp_path, asdict(SMOKE))
    assert Trainer.resume(tmp_path, workers=1).settings == SMOKE
    old = {
        k: v for k, v in asdict(SMOKE).items() if k not in ("extra_scenarios", "trajectory", "base", "until_capture")
    }
    _crafted_checkpoint(tmp_path, old)  # a checkpoint from before the settings beyond the paper
    assert Trainer.resume(tmp_path, workers=1).settings == SMOKE


@pytest.mark.parametrize(
    "drop, add, fragment",
    [
        (("seed",), {}, "miss keys ['seed']"),
        (("problem", "crossover"), {}, "miss keys ['problem', 'crossover']"),
        ((), {"mutation_rate": 0.1}, "hold unknown keys ['mutation_rate']; allowed: ['problem',"),
    ],
)
def test_checkpoint_settings_with_missing_or_unknown_keys_are_named(tmp_path, drop, add, fragment):
    settings = {k: v for k, v in asdict(SMOKE).items() if k not in drop} | add
    _crafted_checkpoint(tmp_path, settings)
    with pytest.raises(CheckpointError) as err:
        Trainer.resume(tmp_path, workers=1)
    msg = _one_line(err)
    assert f"{tmp_path}: checkpoint settings are invalid: checkpoint settings {fragment}" in msg


@pytest.mark.parametrize(
    "changes",
    [
        {"numpy_rng": ["MT19937", [1, 2], 0, 0, 0.0]},
        {"numpy_rng": ["MT19937"]},
        {"numpy_rng": ["PCG64", [0] * 624, 0, 0, 0.0]},
        {"python_rng": [3]},
        {"python_rng": [3, [1, 2], None]},
    ],
)
def test_a_corrupt_random_generator_state_names_the_checkpoint_path(tmp_path, changes):
    _crafted_checkpoint(tmp_path, asdict(SMOKE), **changes)
    with pytest.raises(CheckpointError) as err:
        Trainer.resume(tmp_path, workers=1)
    msg = _one_line(err)
    assert msg.startswith(f"{tmp_path / 'checkpoint.json'}: corrupt checkpoint: the random generators' state")


def test_a_checkpoint_whose_scenario_no_longer_loads_is_a_checkpoint_error(tmp_path):
    _crafted_checkpoint(tmp_path / "run", dict(asdict(SMOKE), scenario=str(tmp_path / "gone.toml")))
    with pytest.raises(CheckpointError) as err:
        Trainer.resume(tmp_path / "run", workers=1)
    msg = _one_line(err)
    assert "the checkpoint's scenario does not load" in msg and "scenario=" in msg and "gone.toml" in msg


@pytest.mark.parametrize(
    "out_dir, expect, fragment",
    [(3, None, "out_dir=3 must be a folder path"), ("{tmp}", {"seed": 4}, "expect={'seed': 4} must be a GASettings")],
)
def test_resume_refuses_bad_arguments_naming_them(tmp_path, out_dir, expect, fragment):
    out = out_dir.format(tmp=tmp_path) if isinstance(out_dir, str) else out_dir
    with pytest.raises(SpaceCaptureError) as err:
        Trainer.resume(out, expect=expect, workers=1)
    assert fragment in _one_line(err)


def test_numpy_numbers_in_the_settings_become_python_numbers_the_checkpoint_can_hold():
    given: dict = {"population": np.int64(6), "generations": np.int64(1), "mutation_probability": np.float64(0.2)}
    s = GASettings(**given)
    assert type(s.population) is int and type(s.generations) is int and type(s.mutation_probability) is float
    json.dumps(asdict(s))


@pytest.mark.parametrize("digests", [5, None, [1, 2], "abc"])
def test_a_checkpoint_whose_scenario_digests_are_no_list_of_digests_is_a_checkpoint_error(tmp_path, digests):
    from space_capture.train.checkpoint import load_checkpoint, save_checkpoint

    out = tmp_path / "run"
    Trainer(
        GASettings(population=4, generations=1, elitism=1, tournament_size=2),
        out,
        workers=1,
        progress=False,
        video=False,
    ).run()
    state = {
        k: v for k, v in load_checkpoint(out / "checkpoint.json").items() if k not in ("format", "version", "digest")
    }
    state["scenario_digests"] = digests
    save_checkpoint(out / "checkpoint.json", state)  # digested again: only the field's check can refuse it
    with pytest.raises(CheckpointError, match="scenario_digests"):
        Trainer.resume(out, workers=1, progress=False, video=False)
