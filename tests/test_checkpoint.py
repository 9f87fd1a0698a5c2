"""Checkpoints are atomic JSON and reject anything that is not one of ours."""

import json

import pytest

from space_capture.errors import CheckpointError
from space_capture.fileio import write_atomic
from space_capture.train.checkpoint import load_checkpoint, save_checkpoint

STATE = {"settings": {"population": 2}, "generation": 1, "population": [[0.1], [0.2]],
         "fitness": [-1.0, -2.0], "numpy_rng": [], "python_rng": [], "best": {}, "history": [],
         "cache": {}}


def test_round_trip_and_no_temporary_file_left(tmp_path):
    path = tmp_path / "checkpoint.json"
    save_checkpoint(path, STATE)
    assert load_checkpoint(path)["population"] == STATE["population"]
    assert [p.name for p in tmp_path.iterdir()] == ["checkpoint.json"]


def test_failed_write_keeps_the_old_file(tmp_path):
    path = tmp_path / "f.txt"
    write_atomic(path, "old")


    with pytest.raises(TypeError):
        write_atomic(path, 123)  # not text: the write fails half-way
    assert path.read_text() == "old" and len(list(tmp_path.iterdir())) == 1


@pytest.mark.parametrize("mutate, fragment", [
    (lambda s: s.update(format="other"), "not a space-capture GA checkpoint"),
    (lambda s: s.update(version=99), "version 99"),
    (lambda s: s.pop("cache"), "missing keys \\['cache'\\]"),
    (lambda s: s.update(fitness=[-1.0]), "population of 2 and 1 fitness"),
])
def test_bad_checkpoints_are_rejected(tmp_path, mutate, fragment):
    path = tmp_path / "checkpoint.json"
    save_checkpoint(path, STATE)
    state = json.loads(path.read_text())
    mutate(state)
    path.write_text(json.dumps(state))
    with pytest.raises(CheckpointError, match=fragment):
        load_checkpoint(path)
