"""Small file helpers shared by Lambda files, checkpoints and every output.

Every output is written atomically: into a temporary file beside its path, then renamed
over it, so a failed write (a full disk, a read-only folder) leaves the old file or none,
never half a file, and raises :class:`~space_capture.errors.OutputError` naming the path.
"""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

from space_capture.errors import OutputError


def _reason(exc: OSError) -> str:
    return exc.strerror or str(exc) or type(exc).__name__


def ensure_writable_dir(path: str | Path, what: str = "output folder") -> Path:
    """Make the folder ``path`` (with its parents) and probe that a file can be created in
    it, before any work is done; :class:`OutputError` with the path and the reason if not."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise OutputError(f"{what} {str(path)!r} is a file, not a folder")
    try:
        path.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=path, prefix=".space-capture-probe."):
            pass
    except OSError as exc:
        raise OutputError(f"{what} {str(path)!r}: cannot write there ({_reason(exc)})") from None
    return path


@contextlib.contextmanager
def atomic_path(path: str | Path, what: str = "output") -> Iterator[Path]:
    """Yield a temporary path beside ``path`` (same suffix, so writers that pick a format by
    extension still work); on success rename it over ``path``, on any failure remove it.
    An ``OSError`` of the write becomes :class:`OutputError` naming ``path``."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=f".tmp{path.suffix}")
        os.close(fd)
    except OSError as exc:
        raise OutputError(f"{path}: cannot write the {what} ({_reason(exc)})") from None
    try:
        yield Path(tmp)
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; outputs get the usual mode
        os.replace(tmp, path)
    except OSError as exc:
        raise OutputError(f"{path}: cannot write the {what} ({_reason(exc)})") from None
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def write_atomic(path: str | Path, text: str, what: str = "output") -> Path:
    """Write ``text`` to a temporary file beside ``path``, fsync it, then rename it over."""
    path = Path(path)
    with atomic_path(path, what) as tmp, open(tmp, "w") as fh:
        fh.write(text)
        fh.flush()
        os.fsync(fh.fileno())
    return path


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def read_json(path: str | Path, error: type[Exception], what: str):
    """Parse a JSON file, raising ``error`` with the path for a missing or corrupt file."""
    path = Path(path)
    if path.is_dir():
        raise error(f"{path}: {what} is a directory, not a file")
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise error(f"{path}: {what} does not exist") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise error(f"{path}: corrupt {what} (not valid JSON: {exc})") from None
    except RecursionError:
        raise error(f"{path}: corrupt {what} (nested too deeply)") from None
    except OSError as exc:
        raise error(f"{path}: cannot read the {what} ({exc.strerror})") from None
