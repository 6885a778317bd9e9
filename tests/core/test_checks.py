"""evdepth.checks: the validation vocabulary (values returned in canonical types, errors naming the field)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from evdepth.checks import check_array, check_choice, check_int, check_number, check_positive, check_shape
from evdepth.errors import EvdepthInputError


def test_check_int_accepts_integers_in_range_and_returns_int():
    assert check_int("src", "n", 3, low=1) == 3
    value = check_int("src", "n", np.int64(5), low=0, high=5)
    assert value == 5 and type(value) is int
    assert check_int("src", "n", None, allow_none=True) is None


@pytest.mark.parametrize("value", [True, 1.0, "3", None, 0, -2, 7])
def test_check_int_rejects_with_source_field_and_value(value):
    with pytest.raises(EvdepthInputError) as err:
        check_int("data", "batch_size", value, low=1, high=6)
    message = str(err.value)
    assert message.startswith("data: field 'batch_size'") and repr(value) in message


def test_check_int_names_the_bound():
    with pytest.raises(EvdepthInputError, match="an integer >= 1, found 0"):
        check_int("s", "n", 0, low=1)
    with pytest.raises(EvdepthInputError, match="an integer >= 0 or null, found -1"):
        check_int("s", "n", -1, low=0, allow_none=True)
    with pytest.raises(EvdepthInputError, match="expected a number of pixels, found 0"):
        check_int("s", "n", 0, low=1, expected="a number of pixels")
    with pytest.raises(EvdepthInputError, match=">= 2 and <= 4"):
        check_int("s", "n", 5, low=2, high=4)


def test_check_number_finite_bounds_and_open_low():
    assert check_number("s", "lr", 1e-4, low=0, low_open=True) == 1e-4
    assert check_number("s", "x", 2, low=2) == 2.0 and isinstance(check_number("s", "x", 2), float)
    for bad in (math.inf, math.nan, True, "1"):
        with pytest.raises(EvdepthInputError, match="'lr'"):
            check_number("s", "lr", bad)
    with pytest.raises(EvdepthInputError, match="> 0"):
        check_number("s", "x", 0.0, low=0, low_open=True, high=1)
    with pytest.raises(EvdepthInputError, match="a positive finite number, found 0.0"):
        check_positive("s", "duration", 0.0)
    assert check_positive("s", "duration", None, allow_none=True) is None


def test_check_choice_and_shapes():
    assert check_choice("s", "mode", "gt", ("gt", "pt")) == "gt"
    with pytest.raises(EvdepthInputError, match=r"one of \['gt', 'pt'\]"):
        check_choice("s", "mode", "x", ("gt", "pt"))
    a = np.zeros((2, 3, 4))
    assert check_shape("s", "flows", a, (2, None, 4)) is a
    with pytest.raises(EvdepthInputError, match=r"\(B, T, 5\).*\(2, 3, 4\)"):
        check_shape("s", "flows", a, (None, None, 5), what="(B, T, 5)")
    with pytest.raises(EvdepthInputError, match="shape"):
        check_shape("s", "flows", a, (2, 3))  # wrong rank
    out = check_array("s", "K", [[1, 0, 0], [0, 1, 0], [0, 0, 1]], (3, 3), np.float64)
    assert out.dtype == np.float64 and out.shape == (3, 3)
