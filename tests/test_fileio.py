"""Outputs are atomic: a failed write (full disk, read-only folder) leaves the old file or
none, no temporary file, and an OutputError naming the path."""

import errno
import os
import stat
from pathlib import Path

import pytest

from space_capture.errors import OutputError, SpaceCaptureError
from space_capture.fileio import atomic_path, ensure_writable_dir, ensure_writable_file, write_atomic

as_root = os.geteuid() == 0 if hasattr(os, "geteuid") else False


def _raise(err: int):
    def fail(*args, **kwargs):
        raise OSError(err, os.strerror(err))

    return fail


def test_output_error_is_a_project_error_and_an_os_error():
    assert issubclass(OutputError, SpaceCaptureError) and issubclass(OutputError, OSError)


@pytest.mark.parametrize("err", [errno.ENOSPC, errno.EROFS, errno.EACCES])
def test_a_failed_write_keeps_the_old_file_and_names_the_path(tmp_path, monkeypatch, err):
    path = tmp_path / "r.json"
    write_atomic(path, "old")
    monkeypatch.setattr("space_capture.fileio.os.fsync", _raise(err))
    with pytest.raises(OutputError, match=f"{path}: cannot write the JSON output \\({os.strerror(err)}\\)"):
        write_atomic(path, "new", "JSON output")
    assert path.read_text() == "old" and [p.name for p in tmp_path.iterdir()] == ["r.json"]


def test_a_failed_rename_leaves_no_file_at_all(tmp_path, monkeypatch):
    monkeypatch.setattr("space_capture.fileio.os.replace", _raise(errno.ENOSPC))
    with pytest.raises(OutputError, match="No space left on device"):
        write_atomic(tmp_path / "new.md", "text")
    assert list(tmp_path.iterdir()) == []


def test_atomic_path_keeps_the_suffix_and_renames_only_on_success(tmp_path):
    target = tmp_path / "fig.png"
    with atomic_path(target) as tmp:
        assert tmp.suffix == ".png" and tmp.parent == tmp_path and tmp != target
        tmp.write_bytes(b"png")
    assert target.read_bytes() == b"png"
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        tmp.write_bytes(b"half")
        raise RuntimeError("the writer failed")
    assert target.read_bytes() == b"png" and [p.name for p in tmp_path.iterdir()] == ["fig.png"]


def test_written_files_get_the_usual_mode_not_mkstemps_0600(tmp_path):
    mask = os.umask(0o022)
    try:
        path = write_atomic(tmp_path / "x.txt", "x")
    finally:
        os.umask(mask)
    assert stat.S_IMODE(path.stat().st_mode) == 0o644


def test_ensure_writable_dir_makes_the_folder(tmp_path):
    assert ensure_writable_dir(tmp_path / "a" / "b").is_dir()


def test_ensure_writable_dir_refuses_a_file(tmp_path):
    f = tmp_path / "f"
    f.write_text("x")
    with pytest.raises(OutputError, match="is a file, not a folder"):
        ensure_writable_dir(f, "--out")


def test_ensure_writable_dir_refuses_a_full_or_read_only_folder(tmp_path, monkeypatch):
    monkeypatch.setattr("space_capture.fileio.tempfile.TemporaryFile", _raise(errno.EROFS))
    with pytest.raises(OutputError, match=r"--out .*: cannot write there \(Read-only file system\)"):
        ensure_writable_dir(tmp_path, "--out")


@pytest.mark.skipif(as_root, reason="root ignores file permissions")
def test_ensure_writable_dir_refuses_a_read_only_folder_for_real(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        with pytest.raises(OutputError, match="Permission denied"):
            ensure_writable_dir(ro, "--out")
        with pytest.raises(OutputError, match="Permission denied"):
            write_atomic(ro / "x.json", "{}")
    finally:
        ro.chmod(0o755)


def test_a_device_is_written_in_place_never_replaced(tmp_path):
    devnull = Path(os.devnull)
    assert write_atomic(devnull, "discarded") == devnull
    assert devnull.is_char_device() and ensure_writable_file(devnull) == devnull


@pytest.mark.skipif(not Path("/dev/full").exists(), reason="no /dev/full")
def test_a_full_device_is_an_output_error_and_stays_a_device():
    with pytest.raises(OutputError, match="/dev/full: cannot write the output \\(No space left on device\\)"):
        write_atomic("/dev/full", "x" * 100_000)
    assert Path("/dev/full").is_char_device()


def test_ensure_writable_file_probes_the_folder(tmp_path, monkeypatch):
    assert ensure_writable_file(tmp_path / "new" / "x.json") == tmp_path / "new" / "x.json"
    monkeypatch.setattr("space_capture.fileio.tempfile.TemporaryFile", _raise(errno.ENOSPC))
    with pytest.raises(OutputError, match=r"--json .*: its folder .*No space left on device"):
        ensure_writable_file(tmp_path / "y.json", "--json")


@pytest.mark.parametrize(("name", "reason"), [("z" * 300, "File name too long"), ("a\0b", "embedded null byte")])
def test_a_path_the_system_cannot_take_is_one_output_error_everywhere(tmp_path, name, reason):
    from space_capture.fileio import usable_path

    bad = tmp_path / name if "\0" not in name else str(tmp_path) + "/" + name
    for call in (
        lambda: usable_path(bad, "--json"),
        lambda: ensure_writable_file(bad, "--json"),
        lambda: ensure_writable_dir(bad, "--json"),
        lambda: write_atomic(bad, "x", "--json"),
    ):
        with pytest.raises(OutputError, match=f"--json .*: not a usable path \\({reason}\\)") as err:
            call()
        assert "\n" not in str(err.value)
    assert usable_path(tmp_path / "new" / "file.json") == tmp_path / "new" / "file.json"  # not there yet: fine


def test_make_dirs_records_only_the_folders_it_made_even_through_dot_dot(tmp_path):
    from space_capture import fileio

    (tmp_path / "results").mkdir()
    fileio.keep_made()
    fileio.make_dirs(tmp_path / "tmp" / ".." / "results" / "new")
    fileio.make_dirs(tmp_path / "a" / "b")
    fileio.remove_empty_made()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["results"]  # "tmp", "new", "a/b" made, all gone
    assert not any((tmp_path / "results").iterdir())


def test_make_dirs_keeps_a_folder_that_holds_a_file_and_raises_for_a_file_in_the_way(tmp_path):
    from space_capture import fileio

    fileio.keep_made()
    fileio.make_dirs(tmp_path / "x" / "y")
    (tmp_path / "x" / "kept.txt").write_text("output")
    fileio.remove_empty_made()
    assert sorted(p.name for p in (tmp_path / "x").iterdir()) == ["kept.txt"]
    with pytest.raises(OSError):  # as mkdir's own (Not a directory)
        fileio.make_dirs(tmp_path / "x" / "kept.txt" / "z")


def test_each_thread_has_its_own_record_of_the_folders_made(tmp_path):
    import threading

    from space_capture import fileio

    fileio.keep_made()
    fileio.make_dirs(tmp_path / "mine")
    other = threading.Thread(target=fileio.keep_made)  # another command finishing meanwhile
    other.start()
    other.join()
    fileio.remove_empty_made()
    assert not (tmp_path / "mine").exists()
