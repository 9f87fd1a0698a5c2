"""Atomic, pickle-free training checkpoints (JSON).

A checkpoint holds the settings, the generation count, the population and its fitness,
both of pygad's random generators' states, the evaluation cache, the best solution and
the history. It is written after every generation to a temporary file and renamed over
``checkpoint.json``, so a crash never leaves a half-written file. The trainer writes it
on a background thread (:class:`CheckpointWriter`), while the workers evaluate the next
generation; a kill before that write lands leaves the previous generation's checkpoint,
from which ``--resume`` gives the same run.
"""

from __future__ import annotations

import hashlib
import itertools
import json
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from space_capture.checks import is_count, short_repr
from space_capture.errors import CheckpointError
from space_capture.fileio import read_json, usable_path, write_atomic

FORMAT = "space-capture-ga-checkpoint"
VERSION = 1
REQUIRED = (
    "format",
    "version",
    "settings",
    "generation",
    "population",
    "fitness",
    "numpy_rng",
    "python_rng",
    "best",
    "history",
    "cache",
)


def json_digest(value: Any, sort_keys: bool = False) -> str:
    """SHA-256 (hex) of ``value``'s JSON, its keys in their order or sorted."""
    return hashlib.sha256(json.dumps(value, sort_keys=sort_keys).encode()).hexdigest()


def _digest(payload: dict[str, Any], sort_keys: bool = False) -> str:
    """SHA-256 of the payload's JSON without its digest: as written (the key order of the
    file), or with sorted keys (how earlier versions digested them, still accepted)."""
    return json_digest({k: v for k, v in payload.items() if k != "digest"}, sort_keys)


class EncodedMapping:
    """A growing ``str`` -> number mapping (the trainer's evaluation cache) kept as the
    JSON text of its entries, so that each checkpoint encodes only the entries added
    since the one before instead of every evaluation so far again.

    :meth:`snapshot` takes a mapping that holds every key seen before, in the same order
    and with the same value (a dict that only grows), and returns its encoded copy for
    :func:`save_checkpoint`, whose text is ``json.dumps(mapping)``'s."""

    def __init__(self) -> None:
        self._parts: list[str] = []

    def snapshot(self, mapping: dict[str, Any]) -> EncodedJSON:
        if len(mapping) < len(self._parts):
            raise CheckpointError(
                f"EncodedMapping: the mapping shrank from {len(self._parts)} to {len(mapping)} entries"
            )
        new = itertools.islice(mapping.items(), len(self._parts), None)
        self._parts.extend(f"{json.dumps(k)}: {json.dumps(v)}" for k, v in new)
        return EncodedJSON(tuple(self._parts))


@dataclass(frozen=True)
class EncodedJSON:
    """A JSON object given as the encoded text of its entries (:class:`EncodedMapping`)."""

    parts: tuple[str, ...]

    def text(self) -> str:
        return "{" + ", ".join(self.parts) + "}"


#: what :func:`save_checkpoint` encodes in place of an :class:`EncodedJSON` value, then
#: replaces by its text (json writes the NULs as ``\u0000``: no other text of a state holds it)
_SLOT = "\x00encoded\x00"


def _encode(state: dict[str, Any]) -> str:
    """``json.dumps({"format", "version", **state})``, its :class:`EncodedJSON` values
    spliced in as their text."""
    encoded = {k: v for k, v in state.items() if isinstance(v, EncodedJSON)}

    def dumps(value_of) -> str:
        return json.dumps({"format": FORMAT, "version": VERSION, **{k: value_of(k, v) for k, v in state.items()}})

    body = dumps(lambda k, v: _SLOT if k in encoded else v)
    for key, value in encoded.items():
        slot = f"{json.dumps(key)}: {json.dumps(_SLOT)}"
        if body.count(slot) != 1:  # the slot's text met elsewhere: encode the state whole
            return dumps(lambda k, v: json.loads(v.text()) if k in encoded else v)
        body = body.replace(slot, f"{json.dumps(key)}: {value.text()}", 1)
    return body


def save_checkpoint(path: Path, state: dict[str, Any]) -> None:
    """Write the state with a SHA-256 digest of its contents, so that an edited checkpoint
    (a changed seed or scenario, say) is refused instead of misreported. A value may be an
    :class:`EncodedJSON` (the evaluation cache): the file is the same as for the mapping."""
    # the digest is taken of the file's own text, so the state (which holds every
    # evaluation so far, growing each generation) is encoded once
    body = _encode(state)
    digest = hashlib.sha256(body.encode()).hexdigest()
    write_atomic(path, f'{body[:-1]}, "digest": "{digest}"}}', "checkpoint")


class CheckpointWriter:
    """:func:`save_checkpoint` on one background thread, the writes in the order submitted.

    Encoding and writing a checkpoint (which holds every evaluation so far) then overlaps
    the next generation's evaluations instead of delaying them. At most one write is in
    flight: :meth:`submit` first waits for the one before. A failed write raises its error
    in the caller at the next :meth:`submit`, :meth:`flush` or :meth:`close`. The state
    handed over must not change afterwards (pass copies of what the caller goes on
    mutating)."""

    def __init__(self) -> None:
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="checkpoint")
        self._pending: Future | None = None

    def submit(self, path: Path, state: dict[str, Any]) -> None:
        self.flush()
        self._pending = self._pool.submit(save_checkpoint, path, state)

    def flush(self) -> None:
        """Wait until every submitted checkpoint is written (or raise why one was not)."""
        pending, self._pending = self._pending, None
        if pending is not None:
            pending.result()

    def close(self) -> None:
        try:
            self.flush()
        finally:
            self._pool.shutdown(wait=True)

    def __enter__(self) -> CheckpointWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def load_checkpoint(path: Path) -> dict[str, Any]:
    path = usable_path(path, "checkpoint", CheckpointError)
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
    # the sorted form is only computed for a checkpoint whose digest the written form misses
    if "digest" in state and state["digest"] != _digest(state) and state["digest"] != _digest(state, sort_keys=True):
        raise CheckpointError(
            f"{path}: the checkpoint was edited: its contents no longer match "
            "its digest; resume only from the checkpoint the trainer wrote"
        )
    for key, kind in (
        ("settings", dict),
        ("population", list),
        ("fitness", list),
        ("best", dict),
        ("history", list),
        ("cache", dict),
        ("numpy_rng", list),
        ("python_rng", list),
    ):
        if not isinstance(state[key], kind):
            raise CheckpointError(
                f"{path}: corrupt checkpoint, key {key!r} must be a JSON {'object' if kind is dict else 'array'}"
            )
    pop, fit = state["population"], state["fitness"]
    n = _settings_population(state["settings"], path)
    if not (isinstance(pop, list) and len(pop) == n and len(fit) == n):
        raise CheckpointError(
            f"{path}: corrupt checkpoint, population of {len(pop)} and {len(fit)} fitness values for population={n!r}"
        )
    return state


def _settings_population(settings: dict[str, Any], path: Path) -> int:
    """The population size the checkpoint's settings hold (the count its population and
    fitness must match); the settings' other keys are checked by ``GASettings.from_dict``."""
    if "population" not in settings:
        held = f"it holds {short_repr(sorted(settings))}" if settings else "it is empty"
        raise CheckpointError(f"{path}: corrupt checkpoint, key 'settings' misses key 'population' ({held})")
    n = settings["population"]
    if not is_count(n):
        raise CheckpointError(f"{path}: corrupt checkpoint, settings population={short_repr(n)} must be a whole number")
    return n
