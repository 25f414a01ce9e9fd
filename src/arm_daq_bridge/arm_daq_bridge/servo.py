"""The joint servo's maths: per-joint PI tracking plus optional model feedforward.

For every sample k the servo computes, per joint (motor) j,

    e_k  = T (r_k - theta_k)                     (tracking error of the angle motor j drives, rad)
    I_k  = I_{k-1} + e_k dt                      (integral of the error, rad s)
    u_k  = clip(ff_k + Kp e_k + Ki I_k, -100, 100)

where r and theta are the reference and measured DH angles of eq. (1) and T maps them onto the
absolute link angles q = T theta = [th1, th2, th2+th3, th2+th3+th4] that the motors really drive
(belt drives from the base, docs/DESIGN.md section 2), so motor j's loop sees exactly the error of the
angle it moves and the loops do not fight each other (``coordinates="dh"`` uses r - theta instead).
``ff_k`` is the chosen model's feedforward input (``none`` -> 0, or the FEM input of eq. (19),
or the inverted DBM), all in the paper's normalised input units (u in [-100, 100]). Kp is in
u/rad, Ki in u/(rad s).

Anti-windup (both rules apply):

* the integral term Ki I is kept within +-100 (it alone can never ask for more than full input);
* conditional integration: when the unclipped output is saturated and the new error would push it
  further into saturation, the integral is not advanced in that sample.

The servo runs inside the bridge's sample loop, between the read and the write of each sample
(:mod:`arm_daq_bridge.control`; docs/DESIGN.md section 7): reference and feedforward come from the
bridge's time-indexed buffer (:mod:`arm_daq_bridge.stream`), the measured angles from the read.

This module knows nothing of ROS.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from arm_description.bounds import Bound, BoundError, check

U_LIMIT = 100.0
#: the servo's knobs (ROS parameters of the same names): finite and bounded, checked where declared
BOUNDS: dict[str, Bound] = {
    "u_limit": Bound(0.0, U_LIMIT, lo_open=True),
    "sample_time": Bound(0.0005, 1.0, "s"),
    "kp": Bound(0.0, 1e5, "u/rad"),
    "ki": Bound(0.0, 1e5, "u/(rad s)"),
}
FEEDFORWARD_CHOICES = ("none", "fem", "dbm")
#: what the bridge applies while active: the servo (PI + feedforward), the feedforward alone
#: (open loop: the purest test of a feedforward model) or the /arm/command stream (direct input)
CONTROL_CHOICES = ("servo", "open_loop", "direct")
COORDINATE_CHOICES = ("motor", "dh")

#: q = T theta: the absolute link angles the motors drive (belt drives from the base,
#: docs/DESIGN.md section 2).
MOTOR_TRANSMISSION = np.array(
    [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 1.0, 1.0, 0.0], [0.0, 1.0, 1.0, 1.0]]
)

FloatArray = NDArray[np.float64]


class ServoError(ValueError):
    """Malformed servo parameters or data; the message names the offending key or value."""


@dataclass(frozen=True)
class ServoGains:
    """Per-joint PI gains: ``kp`` in u/rad, ``ki`` in u/(rad s)."""

    kp: tuple[float, ...]
    ki: tuple[float, ...]

    def __post_init__(self) -> None:
        """Check lengths, finiteness and signs."""
        if len(self.kp) != len(self.ki) or not self.kp:
            raise ServoError(f"kp and ki need one entry per joint, got {len(self.kp)} and {len(self.ki)}")
        for name, values in (("kp", self.kp), ("ki", self.ki)):
            for i, v in enumerate(values):
                if not math.isfinite(v) or v < 0.0:
                    raise ServoError(f"{name}[{i}]: must be a finite number >= 0, got {v!r}")

    @property
    def n(self) -> int:
        """Return the number of joints."""
        return len(self.kp)


#: Gains (motor coordinates) tuned on the physics sim of arm_daq_bridge (docs/RUNNING.md): each motor
#: is close to an integrator (steady speed per unit input from eq. 19 at V_s = 12 V) behind the
#: driver's lag and delay (slew 0.15 s lag, shoulder 3 samples delay, wrist 0.13 s lag), so the
#: crossover is kept at ~4-9 rad/s; the integral removes the gravity offset during the goal hold
#: and stays stable with one extra sample of delay (real-time mode).
DEFAULT_KP: tuple[float, ...] = (300.0, 300.0, 600.0, 120.0)
DEFAULT_KI: tuple[float, ...] = (400.0, 400.0, 1200.0, 200.0)


def validate_feedforward(choice: str) -> str:
    """Return ``choice`` if it is one of none|fem|dbm, else raise :class:`ServoError`."""
    if choice not in FEEDFORWARD_CHOICES:
        raise ServoError(f"feedforward: must be one of {'|'.join(FEEDFORWARD_CHOICES)}, got {choice!r}")
    return choice


def validate_control(choice: str) -> str:
    """Return ``choice`` if it is one of servo|open_loop|direct, else raise :class:`ServoError`."""
    if choice not in CONTROL_CHOICES:
        raise ServoError(f"control: must be one of {'|'.join(CONTROL_CHOICES)}, got {choice!r}")
    return choice


@dataclass
class PIServo:
    """Per-joint PI tracking with anti-windup and output clipping at +-``u_limit``."""

    gains: ServoGains
    dt: float
    u_limit: float = U_LIMIT
    coordinates: str = "motor"
    integral: FloatArray = field(init=False)

    def __post_init__(self) -> None:
        """Check the sample time and zero the integrators."""
        try:
            check("sample_time", self.dt, BOUNDS["sample_time"])
            check("u_limit", self.u_limit, BOUNDS["u_limit"])
        except BoundError as exc:
            raise ServoError(str(exc)) from None
        if self.coordinates not in COORDINATE_CHOICES:
            raise ServoError(f"coordinates: must be one of {'|'.join(COORDINATE_CHOICES)}, "
                             f"got {self.coordinates!r}")
        if self.coordinates == "motor" and self.gains.n != MOTOR_TRANSMISSION.shape[0]:
            raise ServoError(f"coordinates=motor needs {MOTOR_TRANSMISSION.shape[0]} joints, "
                             f"got {self.gains.n}")
        self.integral = np.zeros(self.gains.n)

    def reset(self) -> None:
        """Forget the integrated error (new run, bridge reset, stream gap)."""
        self.integral[:] = 0.0

    def error(self, reference: FloatArray, measured: FloatArray) -> FloatArray:
        """Tracking error per motor: T (r - theta) in ``motor`` coordinates, r - theta in ``dh``."""
        e: FloatArray = np.asarray(reference, dtype=float) - np.asarray(measured, dtype=float)
        if self.coordinates == "motor":
            return np.asarray(MOTOR_TRANSMISSION @ e, dtype=float)
        return e

    def step(self, reference: Sequence[float] | FloatArray, measured: Sequence[float] | FloatArray,
             feedforward: Sequence[float] | FloatArray | None = None, dt: float | None = None) -> FloatArray:
        """One sample: the clipped input u for ``reference`` and ``measured`` angles (rad).

        ``dt`` overrides the nominal sample time for this sample (the stamp difference); it is
        clamped to [0, 5 dt] so that a gap in the stream never dumps a large integral step.
        """
        r = np.asarray(reference, dtype=float)
        y = np.asarray(measured, dtype=float)
        n = self.gains.n
        ff = np.zeros(n) if feedforward is None else np.asarray(feedforward, dtype=float)
        for name, arr in (("reference", r), ("measured", y), ("feedforward", ff)):
            if arr.shape != (n,):
                raise ServoError(f"{name}: expected {n} values, got shape {arr.shape}")
            if not np.all(np.isfinite(arr)):
                raise ServoError(f"{name}: non-finite value in {arr.tolist()}")
        h = self.dt if dt is None else min(max(float(dt), 0.0), 5.0 * self.dt)
        kp = np.asarray(self.gains.kp)
        ki = np.asarray(self.gains.ki)
        e = self.error(r, y)
        candidate = self.integral + e * h
        # Integral term alone within +-u_limit.
        with np.errstate(divide="ignore", invalid="ignore"):
            bound = np.where(ki > 0.0, self.u_limit / np.where(ki > 0.0, ki, 1.0), np.inf)
        candidate = np.clip(candidate, -bound, bound)
        u_raw = ff + kp * e + ki * candidate
        # Conditional integration: do not integrate further into saturation.
        pushing = ((u_raw > self.u_limit) & (e > 0.0)) | ((u_raw < -self.u_limit) & (e < 0.0))
        self.integral = np.where(pushing, self.integral, candidate)
        u = ff + kp * e + ki * self.integral
        return np.asarray(np.clip(u, -self.u_limit, self.u_limit), dtype=float)


def gains_from_parameters(params: Mapping[str, Sequence[float]], n: int) -> ServoGains:
    """Build :class:`ServoGains` from a ``{"kp": [...], "ki": [...]}`` mapping with ``n`` joints."""
    try:
        kp = tuple(float(v) for v in params["kp"])
        ki = tuple(float(v) for v in params["ki"])
    except KeyError as exc:
        raise ServoError(f"missing servo parameter {exc.args[0]!r}") from None
    except (TypeError, ValueError) as exc:
        raise ServoError(f"servo gains must be numbers: {exc}") from None
    if len(kp) != n:
        raise ServoError(f"kp: expected {n} values (one per joint), got {len(kp)}")
    if len(ki) != n:
        raise ServoError(f"ki: expected {n} values (one per joint), got {len(ki)}")
    return ServoGains(kp, ki)
