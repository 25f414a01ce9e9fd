"""Normalised point-to-point time laws s(τ) for joint and task-space moves.

Each law takes τ = t / T in [0, 1] from s(0) = 0 to s(1) = 1 with zero velocity at both ends:
``cubic`` s = 3τ² - 2τ³, ``quintic`` s = 10τ³ - 15τ⁴ + 6τ⁵ (also zero end acceleration), ``septic``
s = 35τ⁴ - 84τ⁵ + 70τ⁶ - 20τ⁷ (also zero end jerk). Their first and second derivatives and the
peak of s' (at τ = 1/2) come with them (:class:`TimeLaw`), so a planner can check the joint speed
limits before producing a sample. This module knows nothing of ROS.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class TimeLaw:
    """A normalised point-to-point law s(τ), τ in [0, 1], s(0)=0, s(1)=1, s'(0)=s'(1)=0."""

    name: str
    s: Callable[[FloatArray], FloatArray]
    ds: Callable[[FloatArray], FloatArray]
    dds: Callable[[FloatArray], FloatArray]
    peak_ds: float  # max of s' over [0, 1], reached at τ = 1/2


def _cubic(t: FloatArray) -> FloatArray:
    out: FloatArray = t * t * (3.0 - 2.0 * t)
    return out


def _cubic_d(t: FloatArray) -> FloatArray:
    out: FloatArray = 6.0 * t * (1.0 - t)
    return out


def _cubic_dd(t: FloatArray) -> FloatArray:
    out: FloatArray = 6.0 - 12.0 * t
    return out


def _quintic(t: FloatArray) -> FloatArray:
    out: FloatArray = t**3 * (10.0 + t * (-15.0 + 6.0 * t))
    return out


def _quintic_d(t: FloatArray) -> FloatArray:
    out: FloatArray = 30.0 * t**2 * (1.0 - t) ** 2
    return out


def _quintic_dd(t: FloatArray) -> FloatArray:
    out: FloatArray = 60.0 * t * (1.0 - t) * (1.0 - 2.0 * t)
    return out


def _septic(t: FloatArray) -> FloatArray:
    out: FloatArray = t**4 * (35.0 + t * (-84.0 + t * (70.0 - 20.0 * t)))
    return out


def _septic_d(t: FloatArray) -> FloatArray:
    out: FloatArray = 140.0 * t**3 * (1.0 - t) ** 3
    return out


def _septic_dd(t: FloatArray) -> FloatArray:
    out: FloatArray = 420.0 * t**2 * (1.0 - t) ** 2 * (1.0 - 2.0 * t)
    return out


#: Available time laws: cubic (zero end velocity), quintic (also zero end acceleration),
#: septic (also zero end jerk).
LAWS: dict[str, TimeLaw] = {
    "cubic": TimeLaw("cubic", _cubic, _cubic_d, _cubic_dd, 1.5),
    "quintic": TimeLaw("quintic", _quintic, _quintic_d, _quintic_dd, 15.0 / 8.0),
    "septic": TimeLaw("septic", _septic, _septic_d, _septic_dd, 35.0 / 16.0),
}
