"""The optional numba of every compiled kernel (issue 8, item 5): the controllers'
(:mod:`~space_capture.controllers.fis_jit`, :mod:`~space_capture.controllers.clik_jit`,
:mod:`~space_capture.controllers.chain_jit`) and the env's
(:mod:`~space_capture.envs.core_jit`).

numba is used when it is installed (``pip install "space-capture[numba]"``) and
``SPACE_CAPTURE_NUMBA`` is not ``0``; each kernel's numpy (or plain Python) path stays the
fallback and the reference its tests compare it with.
"""

from __future__ import annotations

import functools
import hashlib
import importlib
import os
from pathlib import Path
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

#: every module of the package that compiles kernels, relative to the folder above the
#: package: their kernels call each other across modules (the one-call step calls them all)
KERNEL_MODULES = (
    "space_capture/jit.py",
    "controllers/chain_jit.py",
    "controllers/clik_jit.py",
    "controllers/fis_jit.py",
    "controllers/step_jit.py",
    "controllers/tumble.py",
    "envs/core_jit.py",
)


def kernel_files() -> list[Path]:
    """The files of :data:`KERNEL_MODULES` as installed: beside this package's folder in a
    wheel (``space_capture/controllers/...``), or beside the package in the source tree that
    ``pip install -e`` maps (``controllers/...`` next to ``space_capture/``)."""
    here = Path(__file__).resolve().parent
    out = []
    for name in KERNEL_MODULES:
        top, rest = name.split("/", 1)
        for path in (here / name, here.parent / name) if top != "space_capture" else (here / rest,):
            if path.is_file():
                out.append(path)
                break
    return out


@functools.cache
def kernels_digest() -> str:
    """SHA-256 of the kernel modules' sources (read once per process)."""
    h = hashlib.sha256()
    for path in kernel_files():
        h.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    return h.hexdigest()


def _stamp_caches_with_every_kernel_module() -> None:
    """Make numba's on-disk cache of this package's kernels depend on the sources of all its
    kernel modules, not only on each kernel's own file, which is all numba checks: a kernel
    loaded from the cache would otherwise keep the code of a callee in another module as it
    was when it was compiled (an edited ``clik_jit._law`` under an unchanged ``step_jit``).
    numba's other functions keep numba's own locators. Skipped (numba's default) where
    numba's cache locators are not as expected."""
    try:
        from numba.core import caching

        impl = getattr(caching, "CacheImpl", None) or getattr(caching, "_CacheImpl")  # noqa: B009  # numba 0.68, or older
        names = ("UserProvidedCacheLocator", "InTreeCacheLocator", "UserWideCacheLocator")
        bases = [getattr(caching, n, None) or getattr(caching, "_" + n) for n in names]
        if not all(b in impl._locator_classes for b in bases):
            return
    except (ImportError, AttributeError):
        return
    ours = {str(p) for p in kernel_files()}

    def make(base):
        def from_function(cls, py_func, py_file):
            if str(Path(py_file).resolve()) not in ours:
                return None  # not a kernel of this package: numba's own locators
            return super(cls, cls).from_function(py_func, py_file)

        def get_source_stamp(self):
            return (base.get_source_stamp(self), kernels_digest())

        return type(f"SpaceCapture{base.__name__}", (base,), {"from_function": classmethod(from_function),
                                                              "get_source_stamp": get_source_stamp})  # fmt: skip

    mine = [make(b) for b in bases]
    impl._locator_classes = [*mine, *(c for c in impl._locator_classes if c not in mine)]


if numba is not None:
    _stamp_caches_with_every_kernel_module()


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
