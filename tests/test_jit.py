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


def test_every_module_that_compiles_kernels_is_in_the_cache_stamp():
    import re

    files = jit.kernel_files()
    assert len(files) == len(jit.KERNEL_MODULES)  # each found where this install keeps it
    roots = {f.parent for f in files}
    compiling = {
        p.resolve()
        for root in roots
        for p in root.glob("*.py")
        if re.search(r"from space_capture\.jit import [^\n]*\bjit\b", p.read_text()) or p.name == "jit.py"
    }
    assert compiling <= {f.resolve() for f in files}


@pytest.mark.skipif(jit.numba is None, reason="needs numba")
def test_a_kernels_disk_cache_is_stamped_with_every_kernel_module_and_other_functions_keep_numbas(
    tmp_path, monkeypatch
):
    import importlib.util

    from space_capture.controllers import clik_jit, step_jit

    kernels: list = [step_jit._step, clik_jit._law]
    for kernel in kernels:
        locator = kernel._cache._impl._locator
        assert type(locator).__name__.startswith("SpaceCapture")
        assert locator.get_source_stamp()[1] == jit.kernels_digest()
    monkeypatch.setattr(jit, "kernels_digest", lambda: "edited")  # a callee's module changed
    assert kernels[0]._cache._impl._locator.get_source_stamp()[1] == "edited"
    other = tmp_path / "other_numba_module.py"
    other.write_text("import numba\n\n@numba.njit(cache=True)\ndef f(x):\n    return x + 1\n")
    spec = importlib.util.spec_from_file_location("other_numba_module", other)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert module.f(1) == 2 and not type(module.f._cache._impl._locator).__name__.startswith("SpaceCapture")


@pytest.mark.parametrize("layout", ["wheel", "source tree"])
def test_the_kernel_modules_are_found_in_a_wheel_and_in_the_source_tree(tmp_path, monkeypatch, layout):
    for name in jit.KERNEL_MODULES:
        top = "space_capture/" if layout == "wheel" and not name.startswith("space_capture/") else ""
        path = tmp_path / top / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text("")
    monkeypatch.setattr(jit, "__file__", str(tmp_path / "space_capture" / "jit.py"))
    assert len(jit.kernel_files()) == len(jit.KERNEL_MODULES)
