"""arm_description.bounds: every non-finite or out-of-range value is refused, naming key and range."""

from __future__ import annotations

import math

import pytest

from arm_description.bounds import Bound, BoundError, check, check_each, check_value


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf, -1e-9, 20.000001, 1e300, "x", None, True])
def test_values_outside_a_closed_range_are_refused(value: object) -> None:
    with pytest.raises(BoundError, match=r"^margin: must be a finite number in \[0, 20\] deg, got "):
        check("margin", value, Bound(0.0, 20.0, "deg"))


@pytest.mark.parametrize("value", [0.0, 1e-12, 7, "3.5", 20.0])
def test_values_inside_a_closed_range_pass(value: object) -> None:
    assert check("margin", value, Bound(0.0, 20.0, "deg")) == float(value)  # type: ignore[arg-type]


def test_open_ends_and_whole_numbers() -> None:
    frac = Bound(0.0, 1.0, lo_open=True, hi_open=True)
    assert frac.describe() == "(0, 1)"
    for bad in (0.0, 1.0, -0.5, math.nan):
        assert not frac.contains(bad)
    assert frac.contains(0.5) and frac.contains(1e-9)
    whole = Bound(1, 1000, "samples", integer=True)
    assert whole.describe() == "[1, 1000] samples"
    with pytest.raises(BoundError, match=r"n: must be a whole number in \[1, 1000\] samples, got 2.5"):
        check("n", 2.5, whole)
    assert check("n", 1000, whole) == 1000.0


def test_lists_are_checked_element_by_element() -> None:
    b = Bound(0.0, 10.0, "s")
    assert check_each("stop_time", (0.3, 0.3, 0.3, 10.0), b) == [0.3, 0.3, 0.3, 10.0]
    with pytest.raises(BoundError, match=r"stop_time\[2\]: must be a finite number in \[0, 10\] s, got nan"):
        check_each("stop_time", [0.3, 0.3, math.nan, 0.3], b)
    with pytest.raises(BoundError, match="expected a list"):
        check_each("stop_time", 0.3, b)
    with pytest.raises(BoundError, match=r"stop_time\[0\]"):
        check_value("stop_time", [11.0], {"stop_time": b})
    assert check_value("other", math.nan, {"stop_time": b}) is not None  # keys without a bound pass
