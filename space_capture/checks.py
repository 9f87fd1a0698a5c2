"""Argument checks shared by the modules beyond the paper: one definition of "a real number"."""

from __future__ import annotations

import math
import numbers


def is_real(value) -> bool:
    """A finite real number (numpy scalars included), not a bool."""
    return (isinstance(value, numbers.Real) and not isinstance(value, bool)
            and math.isfinite(float(value)))


def is_count(value) -> bool:
    """A non-negative integer (numpy integers included), not a bool."""
    return isinstance(value, numbers.Integral) and not isinstance(value, bool) and value >= 0
