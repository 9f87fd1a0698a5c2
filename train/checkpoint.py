"""Atomic, pickle-free training checkpoints (JSON).

A checkpoint holds the settings, the generation count, the population and its fitness,
both of pygad's random generators' states, the evaluation cache, the best solution and
the history. It is written after every generation to a temporary file and renamed over
``checkpoint.json``, so a crash never leaves a half-written file.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any

from space_capture.errors import CheckpointError

FORMAT = "space-capture-ga-checkpoint"
VERSION = 1
REQUIRED = ("format", "version", "settings", "generation", "population", "fitness",
            "numpy_rng", "python_rng", "best", "history", "cache")


def write_atomic(path: Path, text: str) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def save_checkpoint(path: Path, state: dict[str, Any]) -> None:
    write_atomic(path, json.dumps({"format": FORMAT, "version": VERSION, **state}))


def load_checkpoint(path: Path) -> dict[str, Any]:
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: no checkpoint to resume from")
    try:
        state = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise CheckpointError(f"{path}: corrupt checkpoint (not valid JSON: {exc})") from None
    if not isinstance(state, dict) or state.get("format") != FORMAT:
        raise CheckpointError(f"{path}: not a space-capture GA checkpoint")
    if state.get("version") != VERSION:
        raise CheckpointError(f"{path}: checkpoint version {state.get('version')!r} != {VERSION}")
    missing = [k for k in REQUIRED if k not in state]
    if missing:
        raise CheckpointError(f"{path}: corrupt checkpoint, missing keys {missing}")
    pop, fit = state["population"], state["fitness"]
    n = state["settings"].get("population")
    if not (isinstance(pop, list) and len(pop) == n and len(fit) == n):
        raise CheckpointError(f"{path}: corrupt checkpoint, population of {len(pop)} and "
                              f"{len(fit)} fitness values for population={n!r}")
    return state
