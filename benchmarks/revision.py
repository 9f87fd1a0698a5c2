"""Benchmark helpers: run a benchmark script against another git revision of the package,
in a fresh process, so that a speed-up is measured side by side with the path it replaced.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tarfile
import tempfile
from io import BytesIO
from pathlib import Path

from space_capture.train.backends import die_with_parent

ROOT = Path(__file__).resolve().parents[1]
PACKAGE_DIRS = ("envs", "controllers", "train", "assets")


def baseline_tree(rev: str, where: Path) -> Path:
    """A copy of revision ``rev`` laid out as the installed package (pyproject's package-dir);
    returns the folder to put on PYTHONPATH."""
    blob = subprocess.run(
        ["git", "-C", str(ROOT), "archive", rev, "space_capture", *PACKAGE_DIRS],
        check=True,
        capture_output=True,
    ).stdout
    src = where / "src"
    with tarfile.open(fileobj=BytesIO(blob)) as tar:
        tar.extractall(src, filter="data")
    pkg = where / "pkg" / "space_capture"
    shutil.copytree(src / "space_capture", pkg)
    for sub in PACKAGE_DIRS:
        shutil.copytree(src / sub, pkg / sub)
    return pkg.parent


def run_script(script: Path, argv: list[str], pythonpath: str | None = None, env: dict | None = None) -> str:
    """Run ``script`` with ``argv`` in a fresh process and return its stdout; with
    ``pythonpath`` (a :func:`baseline_tree`), on that copy of the package instead of this tree."""
    environ = dict(os.environ, **(env or {}))
    if pythonpath:
        environ["PYTHONPATH"] = pythonpath
    # a copy of another revision is found through PYTHONPATH only without the editable install's finder
    code = (
        "import sys, runpy; root, script = sys.argv[1], sys.argv[2]; sys.argv = [script, *sys.argv[3:]]; "
        + (
            "sys.meta_path[:] = [f for f in sys.meta_path "
            "if not getattr(f, '__module__', '').startswith('__editable__')]; "
            if pythonpath
            else ""
        )
        + "import space_capture; assert space_capture.__file__.startswith(root), space_capture.__file__; "
        "runpy.run_path(script, run_name='__main__')"
    )
    # run from outside this tree: "python -c" puts the working directory first on sys.path
    return subprocess.run(
        [sys.executable, "-c", code, pythonpath or str(ROOT), str(script), *argv],
        cwd=tempfile.gettempdir(),
        check=True,
        capture_output=True,
        text=True,
        env=environ,
        preexec_fn=die_with_parent,  # a benchmark's run never outlives it
    ).stdout
