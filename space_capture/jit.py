"""The optional numba of every compiled kernel (issue 8, item 5): the controllers'
(:mod:`~space_capture.controllers.fis_jit`, :mod:`~space_capture.controllers.clik_jit`,
:mod:`~space_capture.controllers.chain_jit`) and the env's
(:mod:`~space_capture.envs.core_jit`).

numba is used when it is installed (``pip install "space-capture[numba]"``) and
``SPACE_CAPTURE_NUMBA`` is not ``0``; each kernel's numpy (or plain Python) path stays the
fallback and the reference its tests compare it with.
"""

from __future__ import annotations

import importlib
import os
from types import ModuleType

import numpy as np


def _load_numba() -> ModuleType | None:
    """numba, unless ``SPACE_CAPTURE_NUMBA=0`` turns it off (then it is not even imported,
    which costs a fifth of a second) or the optional extra is not installed."""
    if os.environ.get("SPACE_CAPTURE_NUMBA", "1") == "0":
        return None
    try:
        return importlib.import_module("numba")
    except ImportError:  # the optional extra is not installed
        return None


numba = _load_numba()


def jit(fn, **options):
    """``fn`` compiled by numba (``njit``), cached on disk where numba finds a writable place
    for its cache (the package's ``__pycache__``, ``NUMBA_CACHE_DIR``, the user's cache
    folder); compiled afresh in each process where none is writable."""
    assert numba is not None
    try:
        return numba.njit(cache=True, fastmath=False, **options)(fn)
    except RuntimeError:  # "cannot cache function ...: no locator available"
        return numba.njit(cache=False, fastmath=False, **options)(fn)


def _c(a) -> np.ndarray:
    """``a`` as a C-contiguous, writable float64 array (a copy only where it is not one), so
    that every call meets a kernel's one compiled signature (a read-only array would compile
    another)."""
    if type(a) is np.ndarray and a.dtype == np.float64:  # the common cases, without np.require's overhead
        if not a.flags.c_contiguous:
            return np.ascontiguousarray(a)  # a copy: writable
        return a if a.flags.writeable else a.copy()
    return np.require(a, np.float64, ("C", "W"))


def cross(a, b, out):
    """``a x b`` into ``out`` (3,), component i ``a_{i+1} b_{i+2} - a_{i+2} b_{i+1}`` (the
    arithmetic of :func:`~space_capture.rotations.cross3`): the one cross product of the
    compiled kernels (compiled where numba is on)."""
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]


if numba is not None:
    cross = jit(cross)
