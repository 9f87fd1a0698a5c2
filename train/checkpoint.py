"""Atomic, pickle-free training checkpoints (JSON).

A checkpoint holds the settings, the generation count, the population and its fitness,
both of pygad's random generators' states, the evaluation cache, the best solution and
the history. It is written after every generation to a temporary file and renamed over
``checkpoint.json``, so a crash never leaves a half-written file.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from space_capture.errors import CheckpointError
from space_capture.fileio import read_json, write_atomic

FORMAT = "space-capture-ga-checkpoint"
VERSION = 1
REQUIRED = ("format", "version", "settings", "generation", "population", "fitness",
            "numpy_rng", "python_rng", "best", "history", "cache")


def save_checkpoint(path: Path, state: dict[str, Any]) -> None:
    write_atomic(path, json.dumps({"format": FORMAT, "version": VERSION, **state}))


def load_checkpoint(path: Path) -> dict[str, Any]:
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: no checkpoint to resume from")
    state = read_json(path, CheckpointError, "checkpoint")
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
