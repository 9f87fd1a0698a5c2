"""The 30-gene layout of Lambda (the paper's GA vector): one table, everything derives from it.

=========  =====================================================================
Genes      Meaning (1-based, as in the paper)
=========  =====================================================================
1-6        FIS1 MF parameters: (centre, spread) of the angle, rate and output variables
7-15       FIS1 rule consequents, Table 1 order: the rule for angle A, rate R is 7 + 3A + R
16-21      FIS2 MF parameters: (centre, spread) of the distance, velocity and output
22-30      FIS2 rule consequents, Table 2 order: distance D, velocity V is 22 + 3D + V
=========  =====================================================================

A rule consequent is an integer 0, 1, 2 for the output MF S, M, L. MF parameters are
real; see :mod:`space_capture.controllers.fis` for how a (centre, spread) pair defines
three triangles.
"""

from __future__ import annotations

import functools
import json
import numbers
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from space_capture.checks import short_repr
from space_capture.errors import LambdaError
from space_capture.fileio import read_json, write_atomic

LEVELS = ("S", "M", "L")
CENTRE_BOUNDS = (0.05, 0.95)
SPREAD_BOUNDS = (0.1, 1.0)


@dataclass(frozen=True)
class Gene:
    name: str
    low: float
    high: float
    integer: bool
    description: str


def _mf_genes(fis: str, variables: tuple[str, ...]) -> list[Gene]:
    out = []
    for var in variables:
        out.append(Gene(f"{fis}.{var}.centre", *CENTRE_BOUNDS, False, f"{fis} {var}: peak of M"))
        out.append(Gene(f"{fis}.{var}.spread", *SPREAD_BOUNDS, False, f"{fis} {var}: half-width of M"))
    return out


def _rule_genes(fis: str, in1: str, in2: str) -> list[Gene]:
    return [
        Gene(f"{fis}.rule.{in1}_{a}.{in2}_{b}", 0, 2, True, f"{fis}: if {in1} is {a} and {in2} is {b}")
        for a in LEVELS
        for b in LEVELS
    ]


#: The single source of the Lambda layout (paper order).
GENES: tuple[Gene, ...] = tuple(
    _mf_genes("fis1", ("angle", "rate", "output"))
    + _rule_genes("fis1", "angle", "rate")
    + _mf_genes("fis2", ("distance", "velocity", "output"))
    + _rule_genes("fis2", "distance", "velocity")
)
N_GENES = len(GENES)
GENE_NAMES: tuple[str, ...] = tuple(g.name for g in GENES)
LOWER = np.array([g.low for g in GENES], dtype=float)
UPPER = np.array([g.high for g in GENES], dtype=float)
INTEGER = np.array([g.integer for g in GENES])


def _block(prefix: str, kind: str) -> np.ndarray:
    return np.array(
        [i for i, g in enumerate(GENES) if g.name.startswith(prefix) and (".rule." in g.name) == (kind == "rule")]
    )


FIS1_MF, FIS1_RULES = _block("fis1.", "mf"), _block("fis1.", "rule")
FIS2_MF, FIS2_RULES = _block("fis2.", "mf"), _block("fis2.", "rule")


#: Beyond the paper: conventional CLIK's constant weights p_i (eq. 32) and w_jk (eq. 33),
#: tuned by the same GA as a fairer baseline for FIS+CLIK.
CLIK_WEIGHT_GENES: tuple[Gene, ...] = tuple(
    [Gene(f"clik.p{i + 1}", 0.01, 5.0, False, f"joint-limit weight p_{i + 1} (eq. 32)") for i in range(5)]
    + [
        Gene(f"clik.w{j + 1}{k + 1}", 0.001, 0.2, False, f"collision weight w_{j + 1}{k + 1} [m^2] (eq. 33)")
        for j in range(3)
        for k in range(2)
    ]
)


def validate_genes(values, table: tuple[Gene, ...], source: str = "genes") -> np.ndarray:
    """Check a gene vector against any gene table (length, finiteness, bounds, integers).

    It must be an array of real numbers or a list of them: strings, booleans and nested
    lists are refused rather than converted."""
    if isinstance(values, np.ndarray):
        if values.dtype.kind not in "iuf":
            raise LambdaError(f"{source}: must be {len(table)} numbers, got an array of {values.dtype}")
    elif not isinstance(values, (list, tuple)):
        raise LambdaError(f"{source}: must be a list of {len(table)} numbers, got {short_repr(values)}")
    else:
        for i, v in enumerate(values):
            if not (isinstance(v, numbers.Real) and not isinstance(v, bool)):
                name = f" ({table[i].name})" if i < len(table) else ""
                raise LambdaError(f"{source}: gene {i + 1}{name} = {short_repr(v)} is not a number")
    try:
        x = np.asarray(values, dtype=float)
    except OverflowError:
        raise LambdaError(f"{source}: holds an integer too large for a float") from None
    if x.shape != (len(table),):
        raise LambdaError(f"{source}: must hold {len(table)} genes, got shape {x.shape}")
    for i, (g, v) in enumerate(zip(table, x, strict=True)):
        where = f"{source}: gene {i + 1} ({g.name}) = {float(v)!r}"
        if not np.isfinite(v):
            raise LambdaError(f"{where} is not finite")
        if v < g.low or v > g.high:
            raise LambdaError(f"{where} is outside its bounds [{g.low}, {g.high}]")
        if g.integer and v != round(v):
            raise LambdaError(f"{where} must be an integer (a rule consequent 0=S, 1=M, 2=L)")
    return x


def validate_gene_rows(values, table: tuple[Gene, ...], source) -> np.ndarray:
    """:func:`validate_genes` of each row of a real array (n, k), checked together: a new
    array (n, k) of floats, or the first bad row's own error, with ``source(i)`` the source
    text of row i (as a population's rows are checked once per GA chunk). Anything but a
    real array (lists, other dtypes) is checked row by row, with the same messages."""
    if not (isinstance(values, np.ndarray) and values.dtype.kind in "iuf"):  # lists, other types: row by row
        try:
            rows = np.ndim(values)
        except ValueError:  # a ragged nesting
            rows = -1
        if rows != 2:
            raise LambdaError(f"{source(0)}: must hold {len(table)} genes per row, got {short_repr(values)}")
        return np.array([validate_genes(row, table, source(i)) for i, row in enumerate(values)], dtype=float)
    x = np.array(values, dtype=float)  # a copy: the caller may go on changing its array
    lo, hi, integer = _limits(table)
    if x.ndim == 2 and x.shape[1] == len(table):
        with np.errstate(invalid="ignore"):
            ok = np.isfinite(x) & (x >= lo) & (x <= hi) & (~integer | (x == np.round(x)))
        if ok.all():
            return x
    for i, row in enumerate(x if x.ndim == 2 else ()):  # the first bad row raises its own message
        validate_genes(row, table, source(i))
    raise LambdaError(f"{source(0)}: must hold {len(table)} genes per row, got shape {x.shape}")


@functools.cache
def _limits(table: tuple[Gene, ...]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A gene table's lower and upper bounds and integer mask, as arrays (made once)."""
    return (
        np.array([g.low for g in table], dtype=float),
        np.array([g.high for g in table], dtype=float),
        np.array([g.integer for g in table], dtype=bool),
    )


#: The shipped Lambda files (``assets/lambdas``, package data) by name. ``default`` is
#: FIS+CLIK's default: the best-generalising shipped Lambda trained without the testing
#: scenario (training + 3 random scenarios); ``paper_protocol`` is the paper's GA run on the
#: training scenario alone (the README's paper table); ``envelope`` (beyond the paper) is
#: trained with the predictive trajectory on the training scenario and 16 envelope
#: tumbles, episodes ending at capture (``benchmarks/robust_training.py``).
SHIPPED_LAMBDAS = {
    "default": "multi_scenario.json",
    "multi_scenario": "multi_scenario.json",
    "paper_protocol": "paper_protocol.json",
    "hand_designed": "hand_designed.json",
    "envelope": "envelope.json",
}
#: The shipped tuned-CLIK weights files by name (``clik-tuned``'s default is ``clik_tuned``).
SHIPPED_WEIGHTS = {"clik_tuned": "clik_tuned.json"}


#: The top-level keys of a Lambda file and of a tuned-CLIK weights file, the gene values'
#: key first: all that :func:`save_lambda` and ``train.outputs.write_best`` write.
LAMBDA_KEYS = ("lambda", "gene_names", "meta")
WEIGHTS_KEYS = ("genes", "gene_names", "meta")


def _resolve(name_or_path: str | Path, shipped: dict[str, str], what: str) -> Path:
    """A shipped name's file, else the path itself; a bare word that is neither is an error
    naming the shipped ones."""
    from space_capture.assets import LAMBDA_DIR

    if not isinstance(name_or_path, (str, os.PathLike)):
        raise LambdaError(
            f"{what} {short_repr(name_or_path)}: must be a shipped name ({', '.join(sorted(shipped))}) or a path"
        )
    text = str(name_or_path)
    if text in shipped:
        return LAMBDA_DIR / shipped[text]
    if not text.strip():
        names = ", ".join(sorted(shipped))
        raise LambdaError(f"{what} {text!r}: an empty name; give a shipped name ({names}) or a path")
    path = Path(name_or_path)
    try:
        exists = path.exists()
    except (OSError, ValueError) as exc:  # a name the OS cannot take (too long, a NUL byte)
        reason = exc.strerror if isinstance(exc, OSError) else str(exc)
        raise LambdaError(f"{what} {short_repr(text)}: not a usable path ({reason})") from None
    if exists and not path.is_file() and not path.is_dir():  # a FIFO, a device: reading it may never end
        raise LambdaError(f"{what} {text!r}: not a regular file")
    if not exists and path.suffix == "" and len(path.parts) == 1:
        raise LambdaError(f"{what} {text!r}: no such shipped name or file; shipped names: {', '.join(sorted(shipped))}")
    return path


def resolve_lambda(name_or_path: str | Path) -> Path:
    """The file of a shipped Lambda name (:data:`SHIPPED_LAMBDAS`) or a path, unchanged."""
    return _resolve(name_or_path, SHIPPED_LAMBDAS, "Lambda")


def resolve_clik_weights(name_or_path: str | Path) -> Path:
    """The file of a shipped weights name (:data:`SHIPPED_WEIGHTS`) or a path, unchanged."""
    return _resolve(name_or_path, SHIPPED_WEIGHTS, "CLIK weights")


def load_clik_weights(path: str | Path) -> tuple[np.ndarray, np.ndarray, dict]:
    """Read a tuned-CLIK weights file (``genes``, ``gene_names``, ``meta``) or a shipped
    name (:data:`SHIPPED_WEIGHTS`): ``(p, w, meta)``."""
    path = resolve_clik_weights(path)
    x, meta = _read_gene_file(path, CLIK_WEIGHT_GENES, WEIGHTS_KEYS, "weights file")
    return x[:5], x[5:].reshape(3, 2), meta


def gene_space(table: tuple[Gene, ...] = GENES) -> list:
    """pygad's ``gene_space``: ``{"low", "high"}`` for reals, a range for integers."""
    return [list(range(int(g.low), int(g.high) + 1)) if g.integer else {"low": g.low, "high": g.high} for g in table]


def validate_lambda(values, source: str = "Lambda") -> np.ndarray:
    """Check length, finiteness, bounds and integer-ness; return a float array (30,)."""
    return validate_genes(values, GENES, source)


def save_lambda(path: str | Path, values, meta: dict | None = None) -> Path:
    """Write a Lambda JSON file (``lambda``, ``gene_names``, ``meta``) atomically."""
    lam = validate_lambda(values)
    if meta is not None and not isinstance(meta, dict):
        raise LambdaError(f"Lambda file {path}: meta={short_repr(meta)} must be a dict")
    if meta and not all(isinstance(k, str) for k in meta):  # JSON would turn 1 and "1" into one key
        raise LambdaError(f"Lambda file {path}: meta keys must be strings, got {short_repr(list(meta))}")
    payload = {
        "lambda": [int(v) if g.integer else float(v) for g, v in zip(GENES, lam, strict=True)],
        "gene_names": list(GENE_NAMES),
        "meta": dict(meta or {}),
    }
    try:
        text = json.dumps(payload, indent=2, allow_nan=False)  # NaN is no JSON: load_lambda would refuse it
    except (TypeError, ValueError) as exc:  # a value JSON has no form for, a circular meta, NaN
        raise LambdaError(f"Lambda file {path}: meta cannot be written as JSON ({exc})") from None
    return write_atomic(path, text + "\n", "Lambda file")


def load_lambda(path: str | Path) -> tuple[np.ndarray, dict]:
    """Read and validate a Lambda JSON file or a shipped Lambda by name
    (:data:`SHIPPED_LAMBDAS`); returns ``(lambda, meta)``."""
    path = resolve_lambda(path)
    return _read_gene_file(path, GENES, LAMBDA_KEYS, "Lambda file")


def _read_gene_file(path: Path, table: tuple[Gene, ...], keys: tuple[str, ...], what: str) -> tuple[np.ndarray, dict]:
    """The validated genes and the meta of a gene file whose top-level keys are ``keys``
    (``keys[0]``, the genes, required): every key once, none unknown, ``gene_names`` (if
    given) the table's names, ``meta`` (if given) an object."""
    # a missing, unreadable or corrupt file, or a key written twice in one object
    payload = read_json(path, LambdaError, what, object_pairs_hook=_pairs_once(path, what))
    values_key = keys[0]
    if not isinstance(payload, dict):
        raise LambdaError(
            f"{path}: the {what} must be a JSON object with key {values_key!r}, got {short_repr(payload)}"
        )
    if values_key not in payload:
        raise LambdaError(f"{path}: key {values_key!r} is missing")
    unknown = [k for k in payload if k not in keys]
    if unknown:
        raise LambdaError(
            f"{path}: unknown key(s) {short_repr(unknown)} in the {what}; allowed: {', '.join(map(repr, keys))}"
        )
    _check_gene_names(payload.get("gene_names"), table, payload[values_key], values_key, path)
    meta = payload.get("meta", {})
    if not isinstance(meta, dict):
        raise LambdaError(f"{path}: key 'meta' = {short_repr(meta)} must be an object")
    return validate_genes(payload[values_key], table, source=str(path)), meta


def _pairs_once(path: Path, what: str):
    """A :func:`json.loads` ``object_pairs_hook`` that refuses a key written twice in one
    object (plain JSON would keep the last silently)."""

    def pairs_once(pairs: list[tuple[str, object]]) -> dict:
        seen: set[str] = set()
        for key, _ in pairs:
            if key in seen:
                raise LambdaError(f"{path}: key {short_repr(key)} appears twice in one object of the {what}")
            seen.add(key)
        return dict(pairs)

    return pairs_once


def _check_gene_names(names, table: tuple[Gene, ...], values, values_key: str, path: Path) -> None:
    """``gene_names`` (None: not given) must be the table's names in order; a wrong count
    is reported as such (with the genes' count), before any name is compared."""
    if names is None:
        return
    if not (isinstance(names, list) and all(isinstance(n, str) for n in names)):
        raise LambdaError(f"{path}: key 'gene_names' = {short_repr(names)} must be a list of names")
    if len(names) != len(table):
        also = f" (and {len(values)} values in {values_key!r})" if isinstance(values, list) else ""
        raise LambdaError(f"{path}: {len(names)} gene_names{also}, expected {len(table)}")
    for i, (got, gene) in enumerate(zip(names, table, strict=True)):
        if got != gene.name:
            raise LambdaError(
                f"{path}: key 'gene_names' differs from the gene table at gene {i + 1}: "
                f"{short_repr(got)} != {gene.name!r}"
            )
