"""Small file helpers shared by Lambda files, checkpoints and every output.

Every output is written atomically: into a temporary file beside its path, then renamed
over it, so a failed write (a full disk, a read-only folder) leaves the old file or none,
never half a file, and raises :class:`~space_capture.errors.OutputError` naming the path.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import tempfile
import threading
from collections.abc import Iterator
from pathlib import Path

from space_capture.checks import short_repr
from space_capture.errors import OutputError


def _reason(exc: OSError, folder: Path | None = None) -> str:
    """The system's reason in one line; a writer whose pipe broke (ffmpeg) on a full disk
    says so."""
    text = exc.strerror or (str(exc).strip().splitlines() or [type(exc).__name__])[0]
    if folder is not None and exc.errno != errno.ENOSPC:
        try:
            st = os.statvfs(folder)
            if st.f_bavail * st.f_frsize < 1 << 20:
                text += "; the disk is full"
        except OSError:
            pass
    return text


def usable_path(path, what: str = "output", error: type[Exception] = OutputError) -> Path:
    """``path`` as a :class:`~pathlib.Path`, or ``error`` (one line, naming ``what`` and the
    path) where the system cannot take it at all: a NUL byte, a name too long, a loop of
    links. A path that merely does not exist yet, or that cannot be read, passes."""
    try:
        p = Path(path)
        os.stat(p)
    except (FileNotFoundError, NotADirectoryError, PermissionError):
        return p
    except OSError as exc:
        raise error(f"{what} {short_repr(str(path))}: not a usable path ({_reason(exc)})") from None
    except (TypeError, ValueError) as exc:
        raise error(f"{what} {short_repr(str(path))}: not a usable path ({exc})") from None
    return p


def _special(path: Path) -> bool:
    """An existing path that is not a regular file (``/dev/null``, a FIFO): written in place,
    never replaced by a rename."""
    return path.exists() and not path.is_file() and not path.is_dir()


def ensure_writable_file(path: str | Path, what: str = "output") -> Path:
    """Probe, before any work, that the file ``path`` can be written: its folder is made and
    accepts a new file, or ``path`` is a writable device such as ``/dev/null``."""
    path = usable_path(path, what)
    if _special(path):
        if not os.access(path, os.W_OK):
            raise OutputError(f"{what} {str(path)!r}: cannot write there (Permission denied)")
        return path
    ensure_writable_dir(path.parent, f"{what} {str(path)!r}: its folder")
    return path


#: per thread, the folders :func:`make_dirs` made, parents first, until
#: :func:`remove_empty_made` (a command refused before its work) or :func:`keep_made`
_MADE = threading.local()


def _made() -> list[Path]:
    if not hasattr(_MADE, "dirs"):
        _MADE.dirs = []
    return _MADE.dirs


def make_dirs(path: Path) -> None:
    """``path.mkdir(parents=True, exist_ok=True)``, one level at a time as it makes them
    (``a/../b`` makes ``a``), remembering each folder that this call itself made."""
    made = _made()
    for level in [*reversed(Path(path).parents), Path(path)]:
        try:
            os.mkdir(level)
        except FileExistsError:
            if not os.path.isdir(level):  # a file in the way: mkdir's own error
                Path(path).mkdir(parents=True, exist_ok=True)
        else:
            made.append(level)


def remove_empty_made() -> None:
    """Remove the folders :func:`make_dirs` made in this thread that are still empty,
    deepest first: a command refused after probing its outputs leaves no folder behind."""
    made = _made()
    while made:
        with contextlib.suppress(OSError):
            made.pop().rmdir()


def keep_made() -> None:
    """Forget the folders made so far in this thread (they are the command's outputs)."""
    _made().clear()


def ensure_writable_dir(path: str | Path, what: str = "output folder") -> Path:
    """Make the folder ``path`` (with its parents) and probe that a file can be created in
    it, before any work is done; :class:`OutputError` with the path and the reason if not."""
    path = usable_path(path, what)
    if path.exists() and not path.is_dir():
        raise OutputError(f"{what} {str(path)!r} is a file, not a folder")
    try:
        make_dirs(path)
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
    path = usable_path(path, what)
    if _special(path):
        try:
            yield path
        except OSError as exc:
            raise OutputError(f"{path}: cannot write the {what} ({_reason(exc)})") from None
        return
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
        raise OutputError(f"{path}: cannot write the {what} ({_reason(exc, path.parent)})") from None
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def write_atomic(path: str | Path, text: str, what: str = "output") -> Path:
    """Write ``text`` to a temporary file beside ``path``, fsync it, then rename it over."""
    path = Path(path)
    with atomic_path(path, what) as tmp, open(tmp, "w") as fh:
        fh.write(text)
        fh.flush()
        if tmp != path:  # a device such as /dev/null is written in place and cannot fsync
            os.fsync(fh.fileno())
    return path


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def read_json(path: str | Path, error: type[Exception], what: str, object_pairs_hook=None):
    """Parse a JSON file, raising ``error`` with the path for a missing, unreadable or
    corrupt file or an impossible path (a NUL byte, a name too long); ``object_pairs_hook``
    goes to :func:`json.loads` (it may raise ``error`` itself)."""
    path = Path(path)
    try:
        if path.is_dir():
            raise error(f"{path}: {what} is a directory, not a file")
        return json.loads(path.read_text(), object_pairs_hook=object_pairs_hook)
    except error:
        raise
    except FileNotFoundError:
        raise error(f"{path}: {what} does not exist") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise error(f"{path}: corrupt {what} (not valid JSON: {exc})") from None
    except RecursionError:
        raise error(f"{path}: corrupt {what} (nested too deeply)") from None
    except OSError as exc:
        raise error(f"{path}: cannot read the {what} ({exc.strerror})") from None
    except ValueError as exc:  # a path numpy or the OS cannot take (an embedded NUL byte)
        raise error(f"{short_repr(str(path))}: not a usable path for the {what} ({exc})") from None
