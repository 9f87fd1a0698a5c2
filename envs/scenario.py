"""Scenario files (a public contract): the paper's Tables 4 and 5 as TOML data.

A scenario fixes the initial state of the servicer and the target, the target's inertia,
the episode timing and an optional sinusoidal disturbance ``d(t)`` on the servicer (eq. 10).
See the README section "Scenario format" for the file layout.
"""

from __future__ import annotations

import functools
import math
import os
import tomllib
import unicodedata
from collections.abc import Sequence
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from space_capture.assets import SCENARIO_DIR
from space_capture.checks import is_real, short_repr
from space_capture.envs.floating import BASES
from space_capture.envs.model import N_Q
from space_capture.errors import ScenarioError

# key: (expected length or None for scalar, required)
_TOP = {"name": (None, True), "duration": (None, True), "control_dt": (None, True)}
_SECTIONS = {
    "servicer": {"q0": (N_Q, True), "qdot0": (N_Q, True)},
    "target": {
        "position": (3, True),
        "euler0": (3, True),
        "omega0": (3, True),
        "inertia": (3, False),
    },
    "disturbance": {"amplitude": (N_Q, True), "frequency": (N_Q, True), "phase": (N_Q, True)},
}
_OPTIONAL_SECTIONS = {"disturbance"}
#: Optional string keys: ``[servicer] base``, the servicer's base (``envs.floating.BASES``).
_STRING_KEYS = {"servicer": {"base"}}


def _vec(v) -> tuple[float, ...]:
    return tuple(float(x) for x in v)


#: Admissible ranges of the scenario fields (beyond them a file is refused with the key and
#: the value): ``key: (low, high, what the bound is on)``. Wide enough for any study of this
#: system, narrow enough that no episode overflows, runs for hours or leaves the arm's world.
RANGES: dict[str, tuple[float, float, str]] = {
    "duration": (0.0, 600.0, "value [s]"),
    "control_dt": (0.0, 1.0, "value [s]"),
    "servicer.q0": (-4 * math.pi, 4 * math.pi, "each entry [rad]"),
    "servicer.qdot0": (-5.0, 5.0, "each entry [rad/s]"),
    "target.position": (1.0, 5.0, "norm [m]"),
    "target.euler0": (-4 * math.pi, 4 * math.pi, "each entry [rad]"),
    "target.omega0": (0.0, 2.0, "norm [rad/s]"),
    "target.inertia": (0.1, 1e4, "each entry [kg m^2]"),
    "disturbance.amplitude": (-100.0, 100.0, "each entry [N m]"),
    "disturbance.frequency": (-100.0, 100.0, "each entry [rad/s]"),
    "disturbance.phase": (-4 * math.pi, 4 * math.pi, "each entry [rad]"),
}


#: The most control steps an episode may have (``duration / control_dt``): 10**6 steps are
#: hours of simulation; the shipped scenarios have 50, the envelope tumbles 300.
MAX_CONTROL_STEPS = 1_000_000

#: Unicode categories refused in a scenario's name: control characters (newline, tab, ...)
#: and the line and paragraph separators, which would break a table or a log line.
_CONTROL_CATEGORIES = frozenset({"Cc", "Zl", "Zp"})


def _has_control_characters(text: str) -> bool:
    """Whether ``text`` holds a control character or a line break (:data:`_CONTROL_CATEGORIES`)."""
    return any(unicodedata.category(ch) in _CONTROL_CATEGORIES for ch in text)


def _plain(value):
    """``value`` with numpy scalars and arrays as plain Python numbers and lists (for messages)."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, list):
        return [_plain(v) for v in value]
    if isinstance(value, tuple):
        return tuple(_plain(v) for v in value)
    return value


def _shown(value) -> str:
    """``value`` for a one-line error message: plain numbers, on one line, cut if long."""
    return short_repr(_plain(value), limit=240)


def _one_line(text) -> str:
    """``text`` as given, or its ``repr`` if it holds a control character (one line)."""
    text = str(text)
    return repr(text) if _has_control_characters(text) else text


def _check_range(src: str, key: str, value) -> None:
    lo, hi, what = RANGES[key]
    if what.startswith("norm"):
        x = math.sqrt(sum(v * v for v in value))
        ok = lo <= x <= hi
    elif what.startswith("value"):
        ok = lo < value <= hi
    else:
        ok = all(lo <= v <= hi for v in value)
    if not ok:
        interval = f"({lo}, {hi}]" if what.startswith("value") else f"[{lo}, {hi}]"
        _fail(
            src,
            key,
            list(value) if isinstance(value, tuple) else value,
            f"outside the admissible range: {what} in {interval}",
        )


@dataclass(frozen=True)
class Disturbance:
    """``d_i(t) = amplitude_i sin(frequency_i t + phase_i)`` [N m], paper order (eq. 10)."""

    amplitude: tuple[float, ...] = (0.0,) * N_Q
    frequency: tuple[float, ...] = (0.0,) * N_Q  # [rad/s]
    phase: tuple[float, ...] = (0.0,) * N_Q  # [rad]

    def __post_init__(self):
        for key in ("amplitude", "frequency", "phase"):
            _check_vector("Disturbance", f"disturbance.{key}", getattr(self, key), N_Q)
        _as_floats(self, ("amplitude", "frequency", "phase"))

    def __call__(self, t) -> np.ndarray:
        """``d(t)`` [N m] at a time ``t`` [s] (shape (5,)), or at a column of times (n, 1)."""
        amplitude, frequency, phase = self._arrays
        return amplitude * np.sin(frequency * t + phase)

    @functools.cached_property
    def _arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """amplitude, frequency and phase as arrays, made once (the env asks every control step)."""
        return np.asarray(self.amplitude), np.asarray(self.frequency), np.asarray(self.phase)

    def at(self, times) -> np.ndarray:
        """``d(t)`` at each of ``times`` [s]: shape (len(times), 5), row i equal to ``self(times[i])``."""
        return self(np.asarray(times, dtype=float)[:, None])

    @property
    def active(self) -> bool:
        return any(a != 0.0 for a in self.amplitude)


@dataclass(frozen=True)
class Scenario:
    """A validated capture scenario. Angles [rad], rates [rad/s], lengths [m], time [s].

    Every field is checked on construction (also by :meth:`with_`): numbers are finite reals
    (not bools), vectors are sequences of the right length, each within :data:`RANGES`; an
    episode has at most :data:`MAX_CONTROL_STEPS` control steps; the name is a non-empty
    string without control characters.
    """

    name: str
    duration: float
    control_dt: float
    q0: tuple[float, ...]  # [phi, theta, psi, theta1, theta2]
    qdot0: tuple[float, ...]
    target_position: tuple[float, ...]
    target_euler0: tuple[float, ...]  # 3-2-1 Euler angles [phi, theta, psi] of the target
    target_omega0: tuple[float, ...]  # body-frame angular velocity (eq. 20)
    target_inertia: tuple[float, ...] | None = None  # principal moments [kg m^2]
    disturbance: Disturbance = field(default_factory=Disturbance)
    # where it came from, for messages: not part of what the scenario is (equality, hash)
    source: str = field(default="<memory>", compare=False)
    base: str = "fixed"  # "fixed" (the paper) or "free-floating" (space_capture.envs.floating)

    def __post_init__(self):
        _validate(self)
        # stored as tuples of Python floats, whatever sequence of numbers was given: a list
        # or an array would stay mutable (past the checks) and make == and hash fail
        object.__setattr__(self, "duration", float(self.duration))
        object.__setattr__(self, "control_dt", float(self.control_dt))
        _as_floats(self, ("q0", "qdot0", "target_position", "target_euler0", "target_omega0", "target_inertia"))

    @property
    def n_steps(self) -> int:
        """Control steps in an episode: duration / control_dt."""
        return round(self.duration / self.control_dt)

    def with_(self, **changes) -> Scenario:
        """A copy with some fields changed, validated again."""
        known = [f.name for f in fields(self)]
        for key in changes:
            if key not in known:
                raise ScenarioError(f"Scenario.with_: unknown field {_shown(key)} (fields: {known})")
        # its checks name the changed copy, not a file that holds none of the changes
        source = changes.pop("source", None) or f"{self.source}, with_({', '.join(sorted(changes))})"
        return replace(self, source=source, **changes)

    def to_dict(self) -> dict[str, Any]:
        """The scenario as the TOML format's nested dict."""
        d: dict[str, Any] = {
            "name": self.name,
            "duration": self.duration,
            "control_dt": self.control_dt,
            "servicer": {"q0": list(self.q0), "qdot0": list(self.qdot0)},
            "target": {
                "position": list(self.target_position),
                "euler0": list(self.target_euler0),
                "omega0": list(self.target_omega0),
            },
        }
        if self.target_inertia is not None:
            d["target"]["inertia"] = list(self.target_inertia)
        if self.base != "fixed":  # the paper's files stay as they were
            d["servicer"]["base"] = self.base
        if self.disturbance.active:
            d["disturbance"] = {
                "amplitude": list(self.disturbance.amplitude),
                "frequency": list(self.disturbance.frequency),
                "phase": list(self.disturbance.phase),
            }
        return d

    def to_toml(self) -> str:
        """Serialise to the scenario file format (round-trips through :func:`load_scenario`)."""
        d = self.to_dict()
        lines = [f"name = {_toml_str(d['name'])}"]
        lines += [f"duration = {float(d['duration'])!r}", f"control_dt = {float(d['control_dt'])!r}"]
        for sec in ("servicer", "target", "disturbance"):
            if sec in d:
                lines.append(f"\n[{sec}]")
                lines += [f"{k} = {_toml_value(v)}" for k, v in d[sec].items()]
        return "\n".join(lines) + "\n"


def _toml_value(v) -> str:
    return _toml_str(v) if isinstance(v, str) else repr([float(x) for x in v])


def _toml_str(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _fail(src: str, key: str, value, why: str):
    raise ScenarioError(f"{_one_line(src)}: key {key!r} = {_shown(value)}: {why}")


def _check_vector(src: str, key: str, v, n: int) -> None:
    """``v`` must be a sequence (or 1-D array) of ``n`` finite real numbers, not bools."""
    is_sequence = isinstance(v, (Sequence, np.ndarray)) and not isinstance(v, (str, bytes, bytearray))
    if not is_sequence or (isinstance(v, np.ndarray) and v.ndim != 1):
        _fail(src, key, v, f"must be a sequence of {n} numbers")
    if len(v) != n:
        _fail(src, key, list(v), f"must have length {n}, got {len(v)}")
    if not all(is_real(x) for x in v):
        _fail(src, key, list(v), "must hold finite numbers (real, not bools)")


def _check_name(src: str, name) -> None:
    if not isinstance(name, str) or not name:
        _fail(src, "name", name, "must be a non-empty string")
    if _has_control_characters(name):
        _fail(src, "name", name, "must not hold control characters (newline, tab, ...)")
    if any(unicodedata.category(ch) == "Cs" for ch in name):
        _fail(src, "name", name, "must be valid Unicode text (it holds a lone surrogate, which no file can store)")


def _check_timing(src: str, s: Scenario) -> None:
    """``duration`` and ``control_dt`` [s]: finite, positive, in range, a whole number of at
    most :data:`MAX_CONTROL_STEPS` control steps."""
    for key in ("duration", "control_dt"):
        v = getattr(s, key)
        if not (is_real(v) and v > 0):
            _fail(src, key, v, "must be a finite positive number (real, not a bool)")
    _check_range(src, "duration", s.duration)
    _check_range(src, "control_dt", s.control_dt)
    if not math.isfinite(s.duration / s.control_dt):
        _fail(src, "control_dt", s.control_dt, f"too small for duration={_shown(s.duration)}")
    if s.duration / s.control_dt > MAX_CONTROL_STEPS:
        _fail(
            src,
            "control_dt",
            s.control_dt,
            f"duration / control_dt = {_shown(s.duration)} / {_shown(s.control_dt)} = {s.n_steps} control "
            f"steps, more than MAX_CONTROL_STEPS = {MAX_CONTROL_STEPS}; raise control_dt or shorten duration",
        )
    if abs(s.duration / s.control_dt - s.n_steps) > 1e-9 * s.n_steps:
        _fail(src, "duration", s.duration, f"must be a whole number of control_dt={_shown(s.control_dt)}")


def _as_floats(obj, names: tuple[str, ...]) -> None:
    """Store each of ``names`` of the frozen ``obj`` (a checked sequence of numbers, or None)
    as a tuple of Python floats."""
    for name in names:
        value = getattr(obj, name)
        if value is not None:
            object.__setattr__(obj, name, tuple(float(x) for x in value))


def _validate(s: Scenario) -> None:
    src = s.source
    _check_name(src, s.name)
    if not isinstance(s.base, str) or s.base not in BASES:
        _fail(src, "servicer.base", s.base, f"unknown base, choose one of {list(BASES)}")
    _check_timing(src, s)
    if not isinstance(s.disturbance, Disturbance):
        _fail(src, "disturbance", s.disturbance, "must be a Disturbance")
    vectors = {
        "servicer.q0": (s.q0, N_Q),
        "servicer.qdot0": (s.qdot0, N_Q),
        "target.position": (s.target_position, 3),
        "target.euler0": (s.target_euler0, 3),
        "target.omega0": (s.target_omega0, 3),
        "disturbance.amplitude": (s.disturbance.amplitude, N_Q),
        "disturbance.frequency": (s.disturbance.frequency, N_Q),
        "disturbance.phase": (s.disturbance.phase, N_Q),
    }
    if s.target_inertia is not None:
        vectors["target.inertia"] = (s.target_inertia, 3)
    for key, (v, n) in vectors.items():
        _check_vector(src, key, v, n)
    for key, (v, _n) in vectors.items():
        _check_range(src, key, tuple(v))
    if s.target_inertia is not None:
        a, b, c = s.target_inertia
        if min(a, b, c) <= 0 or a + b < c or b + c < a or a + c < b:
            _fail(
                src,
                "target.inertia",
                list(s.target_inertia),
                "principal moments must be positive and satisfy the triangle inequality",
            )


def _read_vec(src, sec, key, raw, n):
    full = f"{sec}.{key}"
    if not isinstance(raw, list):
        _fail(src, full, raw, f"must be a list of {n} numbers")
    if len(raw) != n:
        _fail(src, full, raw, f"must have length {n}, got {len(raw)}")
    if not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in raw):
        _fail(src, full, raw, "must hold numbers")
    try:
        vec = _vec(raw)
    except OverflowError:
        _fail(src, full, raw, "holds an integer too large for a float")
    if not all(math.isfinite(x) for x in vec):  # here, before a Disturbance is built without the file
        _fail(src, full, raw, "must hold finite numbers")
    return vec


def scenario_from_dict(data: dict[str, Any], source: str = "<dict>") -> Scenario:
    """Validate a nested dict in the scenario file format and build a :class:`Scenario`."""
    if not isinstance(data, dict):
        raise ScenarioError(f"{source}: a scenario must be a table of keys, got {type(data).__name__}")
    allowed = set(_TOP) | set(_SECTIONS)
    for key in data:
        if key not in allowed:
            _fail(source, key, data[key], f"unknown key (allowed: {sorted(allowed)})")
    for key, (_, req) in _TOP.items():
        if req and key not in data:
            _fail(source, key, None, "missing required key")
    name = data["name"]
    if not isinstance(name, str):
        _fail(source, "name", name, "must be a string")
    for key in ("duration", "control_dt"):
        if not isinstance(data[key], (int, float)) or isinstance(data[key], bool):
            _fail(source, key, data[key], "must be a number")
        try:
            float(data[key])
        except OverflowError:
            _fail(source, key, data[key], "is an integer too large for a float")
    sections: dict[str, dict[str, tuple[float, ...]]] = {}
    for sec, keys in _SECTIONS.items():
        if sec not in data:
            if sec in _OPTIONAL_SECTIONS:
                continue
            _fail(source, sec, None, "missing required section")
        body = data[sec]
        if not isinstance(body, dict):
            _fail(source, sec, body, "must be a table")
        strings = _STRING_KEYS.get(sec, set())
        for key in body:
            if key not in keys and key not in strings:
                _fail(source, f"{sec}.{key}", body[key], f"unknown key (allowed: {sorted(set(keys) | strings)})")
        sections[sec] = {}
        for key, (n, req) in keys.items():
            if key not in body:
                if req:
                    _fail(source, f"{sec}.{key}", None, "missing required key")
                continue
            sections[sec][key] = _read_vec(source, sec, key, body[key], n)
    base = data["servicer"].get("base", "fixed")
    if not isinstance(base, str) or base not in BASES:
        _fail(source, "servicer.base", base, f"unknown base, choose one of {list(BASES)}")
    dist = Disturbance(**sections["disturbance"]) if "disturbance" in sections else Disturbance()
    tgt = sections["target"]
    return Scenario(
        name=name,
        duration=float(data["duration"]),
        control_dt=float(data["control_dt"]),
        q0=sections["servicer"]["q0"],
        qdot0=sections["servicer"]["qdot0"],
        target_position=tgt["position"],
        target_euler0=tgt["euler0"],
        target_omega0=tgt["omega0"],
        target_inertia=tgt.get("inertia"),
        disturbance=dist,
        source=source,
        base=base,
    )


def shipped_scenarios() -> list[str]:
    """Names of the scenario files that ship with the package."""
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.toml"))


def load_scenario(spec: str | Path | Scenario) -> Scenario:
    """Load a scenario from a shipped name (``"training"``, ``"testing"``) or a TOML path."""
    if isinstance(spec, Scenario):
        return spec
    if not isinstance(spec, (str, os.PathLike)):
        raise ScenarioError(f"scenario={_shown(spec)}: must be a shipped scenario's name, a TOML path or a Scenario")
    path = Path(spec)
    try:  # a path the OS cannot take (too long, a NUL byte) fails already here
        path = _scenario_file(path, spec)
    except OSError as exc:
        raise ScenarioError(f"{_shown(str(spec))}: not a usable scenario path ({exc.strerror})") from None
    except ValueError as exc:
        if isinstance(exc, ScenarioError):
            raise
        raise ScenarioError(f"{_shown(str(spec))}: not a usable scenario path ({exc})") from None
    try:
        data = tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"{_one_line(path)}: not valid TOML: {exc}") from None
    except RecursionError:  # tomllib parses nested arrays and tables recursively
        raise ScenarioError(f"{_one_line(path)}: not a scenario: its TOML nests too deeply") from None
    except OSError as exc:
        raise ScenarioError(f"{_one_line(path)}: cannot read the scenario file ({exc.strerror})") from None
    return scenario_from_dict(data, source=str(path))


def _scenario_file(path: Path, spec) -> Path:
    """The scenario file ``spec`` names: the path, or a shipped scenario's file."""
    if not path.suffix and not path.exists():
        path = SCENARIO_DIR / f"{spec}.toml"
        if not path.exists():
            raise ScenarioError(
                f"unknown scenario {str(spec)!r}: not a file and not a shipped scenario {shipped_scenarios()}"
            )
    if path.is_dir():
        shadow = (
            f" (it hides the shipped scenario {path.name!r}: rename it or give a .toml path)"
            if path.name in shipped_scenarios()
            else ""
        )
        raise ScenarioError(f"{_one_line(path)}: is a folder, not a scenario file{shadow}")
    if not path.is_file():
        raise ScenarioError(f"{_one_line(path)}: scenario file does not exist")
    return path
