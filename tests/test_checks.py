"""The shared argument checks: one definition of a real number, a count, a short repr."""

import numpy as np
import pytest

from space_capture.checks import is_count, is_real, require_non_negative, short_repr
from space_capture.errors import ScenarioError


def test_is_real_takes_finite_numbers_and_numpy_scalars_but_not_bools_strings_or_huge_ints():
    assert all(is_real(v) for v in (0, -2.5, np.float32(1.0), np.int64(3)))
    assert not any(is_real(v) for v in (True, "1", None, float("nan"), float("inf"), 10**400, [1.0]))


def test_is_count_takes_non_negative_integers_only():
    assert all(is_count(v) for v in (0, 7, np.int64(2)))
    assert not any(is_count(v) for v in (-1, 1.0, True, "3", None))


def test_short_repr_is_one_line_and_cut_to_the_limit():
    assert short_repr("a\nb") == "'a\\nb'"
    text = short_repr(np.arange(1000), 40)
    assert "\n" not in text and len(text) == 43 and text.endswith("...")


def test_require_non_negative_names_the_first_bad_value_with_the_prefix():
    require_non_negative((("a", 0.0), ("b", 2)), ScenarioError)
    with pytest.raises(ScenarioError, match=r"^where: b='x' must be a finite number >= 0$"):
        require_non_negative((("a", 1.0), ("b", "x"), ("c", -1)), ScenarioError, "where: ")
