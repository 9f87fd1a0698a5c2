"""The optional numba loader and compiler of every kernel (space_capture.jit)."""

from __future__ import annotations

import numpy as np
import pytest

from space_capture import jit


def test_the_kernels_compile_without_a_writable_cache(tmp_path):
    """numba refuses ``cache=True`` where it finds no place for its cache: compiled uncached."""
    from unittest import mock

    if jit.numba is None:
        pytest.skip("needs numba (installed, and SPACE_CAPTURE_NUMBA not 0)")

    def twice(x):
        return 2.0 * x

    real = jit.numba.njit

    def refusing(*args, cache=False, **kwargs):
        if cache:
            raise RuntimeError("cannot cache function 'twice': no locator available")
        return real(*args, cache=cache, **kwargs)

    with mock.patch.object(jit.numba, "njit", refusing):
        f = jit.jit(twice)
    assert f(1.5) == 3.0


def test_c_returns_a_contiguous_writable_float64_array_copying_only_when_needed():
    a = np.arange(6.0).reshape(2, 3)
    assert jit._c(a) is a
    t = jit._c(a.T)
    assert t.flags.c_contiguous and np.array_equal(t, a.T)
    ro = a.copy()
    ro.flags.writeable = False
    w = jit._c(ro)
    assert w.flags.writeable and w is not ro and np.array_equal(w, ro)
    i = jit._c([[1, 2], [3, 4]])
    assert i.dtype == np.float64 and i.flags.c_contiguous and i.flags.writeable


def test_numba_is_off_when_space_capture_numba_is_0(monkeypatch):
    monkeypatch.setenv("SPACE_CAPTURE_NUMBA", "0")
    assert jit._load_numba() is None
