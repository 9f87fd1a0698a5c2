"""Argument checks shared by the modules beyond the paper: one definition of "a real number"."""

from __future__ import annotations

import math
import numbers


def is_real(value) -> bool:
    """A finite real number (numpy scalars included), not a bool, nor an integer too large
    for a float."""
    if not isinstance(value, numbers.Real) or isinstance(value, bool):
        return False
    try:
        return math.isfinite(float(value))
    except OverflowError:  # an integer too large for a float
        return False


def is_count(value) -> bool:
    """A non-negative integer (numpy integers included), not a bool."""
    return isinstance(value, numbers.Integral) and not isinstance(value, bool) and int(value) >= 0


def short_repr(value, limit: int = 120) -> str:
    """``repr(value)`` on one line, cut to ``limit`` characters, for an error message."""
    text = " ".join(repr(value).split())
    return text if len(text) <= limit else text[:limit] + "..."


def require_non_negative(values, error: type[Exception], where: str = "") -> None:
    """Raise ``error`` naming the first ``(name, value)`` of ``values`` that is not a finite
    number >= 0 (``where`` prefixes the message)."""
    for name, value in values:
        if not (is_real(value) and value >= 0):
            raise error(f"{where}{name}={value!r} must be a finite number >= 0")
