"""Checkpoints are atomic JSON and reject anything that is not one of ours."""

import hashlib
import json

import pytest

from space_capture.errors import CheckpointError
from space_capture.fileio import write_atomic
from space_capture.train.checkpoint import CheckpointWriter, EncodedMapping, load_checkpoint, save_checkpoint

STATE = {
    "settings": {"population": 2},
    "generation": 1,
    "population": [[0.1], [0.2]],
    "fitness": [-1.0, -2.0],
    "numpy_rng": [],
    "python_rng": [],
    "best": {},
    "history": [],
    "cache": {},
}


def test_round_trip_and_no_temporary_file_left(tmp_path):
    path = tmp_path / "checkpoint.json"
    save_checkpoint(path, STATE)
    assert load_checkpoint(path)["population"] == STATE["population"]
    assert [p.name for p in tmp_path.iterdir()] == ["checkpoint.json"]


def test_the_digest_is_the_sha256_of_the_rest_as_written_and_every_value_round_trips(tmp_path):
    path = tmp_path / "checkpoint.json"
    state = dict(STATE, cache={"0.1|1e-300": 1.5e300, "x": 0.30000000000000004}, best={"J": 14695.799678382768})
    save_checkpoint(path, state)
    written = json.loads(path.read_text())
    rest = {k: v for k, v in written.items() if k != "digest"}
    assert written["digest"] == hashlib.sha256(json.dumps(rest).encode()).hexdigest()
    loaded = load_checkpoint(path)
    assert all(loaded[k] == v for k, v in state.items())
    assert list(loaded)[2:-1] == list(state)  # the key order survives (the history's columns)


def test_a_checkpoint_digested_with_sorted_keys_still_loads_and_an_edit_to_it_is_refused(tmp_path):
    path = tmp_path / "checkpoint.json"
    old = {"format": "space-capture-ga-checkpoint", "version": 1, **STATE}
    old["digest"] = hashlib.sha256(json.dumps(old, sort_keys=True).encode()).hexdigest()
    write_atomic(path, json.dumps(old))
    assert load_checkpoint(path)["fitness"] == STATE["fitness"]
    write_atomic(path, json.dumps(dict(old, generation=0)))
    with pytest.raises(CheckpointError, match="edited"):
        load_checkpoint(path)


def test_failed_write_keeps_the_old_file(tmp_path):
    path = tmp_path / "f.txt"
    write_atomic(path, "old")

    with pytest.raises(TypeError):
        write_atomic(path, 123)  # type: ignore[arg-type]  # not text: the write fails half-way
    assert path.read_text() == "old" and len(list(tmp_path.iterdir())) == 1


@pytest.mark.parametrize(
    "mutate, fragment",
    [
        (lambda s: s.update(format="other"), "not a space-capture GA checkpoint"),
        (lambda s: s.update(version=99), "version 99"),
        (lambda s: s.pop("cache"), "missing keys \\['cache'\\]"),
        (lambda s: s.update(fitness=[-1.0]), "population of 2 and 1 fitness"),
    ],
)
def test_bad_checkpoints_are_rejected(tmp_path, mutate, fragment):
    path = tmp_path / "checkpoint.json"
    save_checkpoint(path, STATE)
    state = json.loads(path.read_text())
    state.pop("digest")  # a checkpoint from before digests: its structure is still checked
    mutate(state)
    path.write_text(json.dumps(state))
    with pytest.raises(CheckpointError, match=fragment):
        load_checkpoint(path)


def test_an_edited_checkpoint_is_refused(tmp_path):
    path = tmp_path / "checkpoint.json"
    save_checkpoint(path, STATE)
    payload = json.loads(path.read_text())
    payload["settings"]["seed"] = 9  # hand-edited seed
    path.write_text(json.dumps(payload))
    with pytest.raises(CheckpointError, match="was edited"):
        load_checkpoint(path)


@pytest.mark.parametrize("key, value", [("settings", [1, 2]), ("numpy_rng", "x"), ("cache", [])])
def test_structurally_corrupt_checkpoints_are_checkpoint_errors(tmp_path, key, value):
    path = tmp_path / "checkpoint.json"
    state = dict(STATE, **{key: value})
    path.write_text(json.dumps({"format": "space-capture-ga-checkpoint", "version": 1, **state}))
    with pytest.raises(CheckpointError, match=key):
        load_checkpoint(path)


def test_truncated_rng_state_is_a_checkpoint_error():
    from space_capture.train.ga import _rng_from_json

    with pytest.raises(CheckpointError, match="random generators"):
        _rng_from_json(None, ["MT19937", [1, 2]], [3])


@pytest.mark.parametrize(
    "settings, fragment",
    [
        ({}, "key 'settings' misses key 'population' (it is empty)"),
        ({"seed": 1, "elitism": 2}, "key 'settings' misses key 'population' (it holds ['elitism', 'seed'])"),
        ({"population": "2"}, "settings population='2' must be a whole number"),
        ({"population": True}, "settings population=True must be a whole number"),
        ({"population": -2}, "settings population=-2 must be a whole number"),
    ],
)
def test_checkpoint_settings_without_a_population_size_are_named_not_compared_with_none(tmp_path, settings, fragment):
    path = tmp_path / "checkpoint.json"
    save_checkpoint(path, dict(STATE, settings=settings))
    with pytest.raises(CheckpointError) as err:
        load_checkpoint(path)
    msg = str(err.value)
    assert "\n" not in msg and msg == f"{path}: corrupt checkpoint, {fragment}"


@pytest.mark.parametrize("where", ["corrupt checkpoint", "/runs/a/checkpoint.json: corrupt checkpoint"])
def test_a_random_generator_state_error_starts_with_where_and_is_one_line(where):
    from space_capture.train.ga import _rng_from_json

    with pytest.raises(CheckpointError) as err:
        _rng_from_json(None, ["MT19937", [1, 2]], [3], where)
    msg = str(err.value)
    assert "\n" not in msg and msg.startswith(f"{where}: the random generators' state cannot be restored (")


def test_the_background_writer_lands_every_checkpoint_in_order_by_flush(tmp_path):
    path = tmp_path / "checkpoint.json"
    with CheckpointWriter() as writer:
        for g in range(1, 6):
            writer.submit(path, dict(STATE, generation=g))
        writer.flush()
        assert load_checkpoint(path)["generation"] == 5
    assert [p.name for p in tmp_path.iterdir()] == ["checkpoint.json"]


def test_a_failed_background_write_raises_at_the_next_flush(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    writer = CheckpointWriter()
    writer.submit(blocker / "checkpoint.json", STATE)  # its directory is a file
    with pytest.raises(OSError):
        writer.flush()
    writer.submit(tmp_path / "checkpoint.json", STATE)  # the writer goes on after a failure
    writer.close()
    assert load_checkpoint(tmp_path / "checkpoint.json")["generation"] == 1


def test_an_encoded_cache_writes_the_same_file_as_the_cache_itself_generation_after_generation(tmp_path):
    encoded, cache = EncodedMapping(), {}
    for gen, new in enumerate(({"a": 1.5, 'q"uote\\': -0.1}, {}, {"\u00e9": 1e300, "z": 14695.799678382768})):
        cache.update(new)
        plain, fast = tmp_path / f"plain{gen}.json", tmp_path / f"fast{gen}.json"
        save_checkpoint(plain, dict(STATE, generation=gen, cache=dict(cache)))
        save_checkpoint(fast, dict(STATE, generation=gen, cache=encoded.snapshot(cache)))
        assert fast.read_bytes() == plain.read_bytes()
        assert load_checkpoint(fast)["cache"] == cache


def test_an_encoded_value_whose_slot_text_occurs_elsewhere_is_still_written_right(tmp_path):
    from space_capture.train.checkpoint import _SLOT

    cache = {"k": 2.0}
    state = dict(STATE, best={"cache": _SLOT}, cache=cache)
    plain, fast = tmp_path / "plain.json", tmp_path / "fast.json"
    save_checkpoint(plain, state)
    save_checkpoint(fast, dict(state, cache=EncodedMapping().snapshot(cache)))
    assert fast.read_bytes() == plain.read_bytes()


def test_an_encoded_mapping_refuses_a_mapping_that_shrank():
    encoded = EncodedMapping()
    encoded.snapshot({"a": 1.0, "b": 2.0})
    with pytest.raises(CheckpointError, match="shrank from 2 to 1"):
        encoded.snapshot({"a": 1.0})
