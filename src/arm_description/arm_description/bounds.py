"""Finite, bounded parameter values: the one check behind every safety-relevant node parameter.

A safety knob that accepts NaN, infinity or an absurd value switches the safety off without
saying so (a NaN limit margin disables every soft limit, a watchdog of 10^6 samples never trips).
Each node lists its knobs with a :class:`Bound`; :func:`check` refuses anything outside it with a
message naming the key and the allowed range, which the node prints before exiting with status 2
(``arm_description.ros_common.declare`` does it for ROS parameters).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any


class BoundError(ValueError):
    """A parameter value outside its allowed range; ``str()`` names the key and the range."""


def _num(x: float) -> str:
    return f"{x:g}"


@dataclass(frozen=True)
class Bound:
    """An allowed range: ``lo <= v <= hi`` (``<`` where open), always finite; optionally whole."""

    lo: float
    hi: float
    unit: str = ""
    lo_open: bool = False
    hi_open: bool = False
    integer: bool = False

    def describe(self) -> str:
        """Return the range as text, e.g. ``[0, 20] deg`` or ``(0, 1)``."""
        text = (f"{'(' if self.lo_open else '['}{_num(self.lo)}, {_num(self.hi)}"
                f"{')' if self.hi_open else ']'}")
        return f"{text} {self.unit}" if self.unit else text

    def contains(self, value: float) -> bool:
        """Return True if ``value`` is finite and inside the range (and whole, if required)."""
        if not math.isfinite(value):
            return False
        if self.integer and value != int(value):
            return False
        above = value > self.lo if self.lo_open else value >= self.lo
        below = value < self.hi if self.hi_open else value <= self.hi
        return above and below


def check(key: str, value: Any, bound: Bound) -> float:
    """Return ``value`` as a float if it lies in ``bound``; else raise BoundError naming ``key``.

    Booleans and non-numbers are refused too (``True`` is not a margin).
    """
    kind = "a whole number" if bound.integer else "a finite number"
    if isinstance(value, bool):
        raise BoundError(f"{key}: must be {kind} in {bound.describe()}, got {value!r}")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise BoundError(f"{key}: must be {kind} in {bound.describe()}, got {value!r}") from None
    if not bound.contains(v):
        raise BoundError(f"{key}: must be {kind} in {bound.describe()}, got {value!r}")
    return v


def check_each(key: str, values: Any, bound: Bound) -> list[float]:
    """:func:`check` every element of a sequence (keys ``key[i]``); return them as floats."""
    if isinstance(values, (str, bytes)) or not hasattr(values, "__iter__"):
        raise BoundError(f"{key}: expected a list of numbers in {bound.describe()}, got {values!r}")
    return [check(f"{key}[{i}]", v, bound) for i, v in enumerate(values)]


def check_value(key: str, value: Any, bounds: Mapping[str, Bound]) -> Any:
    """Check ``value`` against ``bounds[key]`` if the key has a bound (lists element-wise)."""
    bound = bounds.get(key)
    if bound is None:
        return value
    if hasattr(value, "__iter__") and not isinstance(value, (str, bytes)):
        check_each(key, value, bound)
    else:
        check(key, value, bound)
    return value
