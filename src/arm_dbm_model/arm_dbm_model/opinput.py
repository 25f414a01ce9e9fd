"""The input operating point of a linear DBM, constant or state-dependent, and sanity checks.

A linear DBM in deviation form (docs/DBM.md "Deviation form") reads

    A(q^-1) (y_k - y0) = B(q^-1) (u_{k-d} - u_op(q_{k-d}))
    u_op(q) = u0 + u_g(q),   u_g(q) = sum_r g_r f_r(q_{j_r})        (f_r = cos or sin)

with y0 the output operating point and u_op the input that holds it: u0 a constant (an input
that holds the joint at y0 against a constant load; for an integrator, the input without drift)
and u_g a state-dependent input offset, the gravity-holding input as a function of the motors'
absolute angles (the SDP family of eq. 16-17 with a state-dependent input term: physically
u_g(q) = tau_g(q) / gain with tau_g the gravity torque on the motor and gain = (K_m/R) r of
eq. 19, which for a serial arm in motor coordinates is cos/sin of the joint's own absolute angle
alone: see :func:`gravity_angles`). The identification estimates ``c = -B(1) u0`` as an offset nuisance
parameter of SRIV and ``c_r = -B(1) g_r`` with the regressors ``f_r(q_{k-d})`` (the exogenous
regressors of :func:`arm_dbm_model.sriv.sriv`; B(1) times the value at the lag d, which for the
slowly changing gravity term is the sum over the m lags of B to within its change over m
samples).

Steady state: holding y needs ``u = u0 + u_g(q) + (A(1)/B(1)) (y - y0)`` (the last term 0 for an
integrator). The feedforward (:mod:`arm_dbm_model.feedforward`) adds to the deviation inverse w
the operating input along the plan, ``u_k = w_k + u0 + (A(1)/B(1)) (y_start - y0) + u_g(q_k)``.

Sanity checks of an identified model (:func:`sanity_flags`): a pole outside the unit circle
beyond :data:`POLE_TOL` (flagged, never shipped silently), and the short-step speed of the model
against the motor's no-load speed of eq. 19 (a warning beyond :data:`SPEED_TOL` = 30 %).

This module knows nothing of ROS.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .tf import ModelError, TransferFunction

FloatArray = NDArray[np.float64]

FUNCTIONS = ("cos", "sin")
#: Complex poles beyond 1 + POLE_TOL in modulus are flagged: a growing oscillation, which no joint
#: of the arm has (the shipped shoulder model of issue 13: modulus 1.00083).
POLE_TOL = 2e-4
#: Real poles beyond this are flagged: an estimated integrator lands a hair either side of 1
#: (the structure search's ``MAX_POLE``).
REAL_POLE_MAX = 1.001
#: Relative difference of the model's step speed from eq. 19's beyond which a warning is given.
SPEED_TOL = 0.30
#: The short step test: speed between these times after the step (s).
STEP_WINDOW = (0.5, 1.0)


@dataclass(frozen=True)
class GravityTerm:
    """One term ``coeff * fn(q_angle)`` of u_g (angle: a joint name; q in degrees)."""

    fn: str
    angle: str
    coeff: float
    se: float = math.nan

    def __post_init__(self) -> None:
        """Check the function name and the coefficient."""
        if self.fn not in FUNCTIONS:
            raise ModelError(f"u_g: fn must be one of {list(FUNCTIONS)}, got {self.fn!r}")
        if not math.isfinite(self.coeff):
            raise ModelError(f"u_g: coeff must be finite, got {self.coeff!r}")

    def value(self, q_deg: FloatArray) -> FloatArray:
        """Return ``coeff * fn(q)`` for angles in degrees."""
        f = np.cos if self.fn == "cos" else np.sin
        return np.asarray(self.coeff * f(np.radians(q_deg)), dtype=np.float64)


@dataclass(frozen=True)
class OperatingInput:
    """u_op of one joint's linear model (module docstring)."""

    joint: str
    u0: float
    y0: float
    slope: float  # A(1)/B(1): input per degree of deviation in steady state (0 for an integrator)
    terms: tuple[GravityTerm, ...] = ()

    @property
    def angles(self) -> tuple[str, ...]:
        """Joints whose angles u_g needs."""
        return tuple(dict.fromkeys(t.angle for t in self.terms))

    def u_g(self, q_deg: Mapping[str, FloatArray], length: int | None = None) -> FloatArray:
        """Return the state-dependent part along angle sequences ``q_deg[joint]`` (degrees)."""
        if not self.terms:
            return np.zeros(int(length or 0) if length is not None else 1)
        out: FloatArray | None = None
        for t in self.terms:
            if t.angle not in q_deg:
                raise ModelError(f"u_g of {self.joint!r} needs the angle of {t.angle!r}")
            v = t.value(np.asarray(q_deg[t.angle], dtype=np.float64))
            out = v if out is None else out + v
        assert out is not None
        return out

    def hold(self, y_deg: float, q_deg: Mapping[str, float]) -> float:
        """Return the constant input that holds the joint at ``y_deg`` (other angles ``q_deg``)."""
        g = self.u_g({k: np.array([v]) for k, v in q_deg.items()}, 1) if self.terms else np.zeros(1)
        return float(self.u0 + self.slope * (y_deg - self.y0) + g[0])

    def along(self, y_deg: FloatArray, q_deg: Mapping[str, FloatArray], start: int = 0) -> FloatArray:
        """Operating input per sample of a move from rest at ``y_deg[start]`` (module docstring)."""
        y = np.asarray(y_deg, dtype=np.float64)
        base = self.u0 + self.slope * (float(y[start]) - self.y0)
        if not self.terms:
            return np.full(y.size, base)
        return np.asarray(base + self.u_g(q_deg, y.size), dtype=np.float64)


def operating_input(
    joint: str, model: TransferFunction, stats: Mapping[str, object]
) -> OperatingInput | None:
    """Build the :class:`OperatingInput` of a linear model from its file keys (None without ``u0``)."""
    u0 = stats.get("u0")
    if u0 is None:
        return None
    u0s = [float(v) for v in u0]  # type: ignore[attr-defined]
    y0s = [float(v) for v in stats.get("y0", [0.0] * len(u0s))]  # type: ignore[attr-defined]
    b1 = model.b_at_one()
    slope = 0.0 if model.is_integrator() or b1 == 0.0 else model.a_at_one() / b1
    terms: tuple[GravityTerm, ...] = tuple(stats.get("u_g_terms", ()))  # type: ignore[arg-type]
    return OperatingInput(joint, float(np.mean(u0s)), float(np.mean(y0s)) if y0s else 0.0, slope, terms)


def gravity_angles(joint: str, joints: Sequence[str], coordinates: str) -> list[str]:
    """Angles u_g of ``joint`` depends on: the joint's own angle.

    In motor coordinates q_j is the absolute angle of link j, and the gravity torque conjugate to
    q_j is g cos(q_j) times the first moment about joint j of everything it carries (link j's mass
    at its COM plus every distal mass at the link's length: the potential of a serial arm in
    absolute angles is a sum of terms each in one q_i), so cos and sin of q_j alone carry it (the
    sin term takes a COM off the link's line). The distal angles do not enter; fitting them anyway
    makes the regressors nearly collinear over an experiment's narrow bands. In joint (DH)
    coordinates the exact term would need the absolute angles of the distal links; the joint's own
    angle is used as an approximation (motor coordinates are the default for the physics plant).
    """
    del joints, coordinates  # the same rule in both coordinates (see above)
    return [joint]


def gravity_regressors(
    q_deg: Mapping[str, FloatArray], angles: Sequence[str], lag: int
) -> tuple[FloatArray, list[tuple[str, str]]]:
    """Rows ``f(q_{k-lag})`` for f in cos, sin and every angle; and their (fn, angle) labels.

    Samples before ``lag`` take the first value (the record starts at rest there).
    """
    rows, labels = [], []
    for a in angles:
        q = np.radians(np.asarray(q_deg[a], dtype=np.float64))
        lagged = np.concatenate([np.full(min(lag, q.size), q[0]), q[: q.size - lag]]) if lag else q
        for fn in FUNCTIONS:
            rows.append(np.cos(lagged) if fn == "cos" else np.sin(lagged))
            labels.append((fn, a))
    return np.array(rows), labels


def terms_from_fit(
    model: TransferFunction, coef: Sequence[float], se: Sequence[float], labels: Sequence[tuple[str, str]]
) -> tuple[GravityTerm, ...]:
    """u_g terms from the exogenous coefficients c_r = -B(1) g_r of the fit."""
    b1 = model.b_at_one()
    if b1 == 0.0:
        raise ModelError("B(1) = 0: no input offset can be derived")
    return tuple(
        GravityTerm(fn, a, -float(c) / b1, abs(float(s) / b1)) for c, s, (fn, a) in zip(coef, se, labels)
    )


def simulate_op(
    model: TransferFunction,
    u: FloatArray,
    op: OperatingInput,
    q_other: Mapping[str, FloatArray] | None = None,
    x0: float = 0.0,
) -> FloatArray:
    """Simulate ``A (y - y0) = B (u - u_op(q))`` from rest at ``y = op.y0 + x0`` (absolute y out).

    The joint's own angle in u_g is the simulated output (the model's state); other joints'
    angles come from ``q_other`` (sequences as long as u).
    """
    uu = np.asarray(u, dtype=np.float64)
    n, m, d = model.structure
    N = uu.size
    L = max(n, d + m, 1)
    # At rest at x0: v = u - u_op holds x0, A(1) x0 = B(1) v.
    x = np.full(N + L, float(x0))
    v = np.full(N + L, op.slope * float(x0))
    a = np.asarray(model.a)
    b = np.asarray(model.b)
    others = {k: np.asarray(w, dtype=np.float64) for k, w in (q_other or {}).items()}

    def offset(k: int, own: float) -> float:
        if not op.terms:
            return op.u0
        q_now = {key: w[k : k + 1] for key, w in others.items()}
        q_now[op.joint] = np.array([op.y0 + own])
        return op.u0 + float(op.u_g(q_now, 1)[0])

    for k in range(N):
        i = L + k
        if d == 0:
            v[i] = uu[k] - offset(k, x[i - 1])
        acc = 0.0
        for j in range(1, n + 1):
            acc -= a[j - 1] * x[i - j]
        for j in range(m):
            acc += b[j] * v[i - d - j]
        x[i] = acc
        if d > 0:
            v[i] = uu[k] - offset(k, x[i])
    return np.asarray(op.y0 + x[L:], dtype=np.float64)


# ----------------------------------------------------------------------------- sanity checks


def max_pole(model: TransferFunction) -> float:
    """Return the largest pole modulus (0 for n = 0)."""
    p = model.poles()
    return float(np.max(np.abs(p))) if p.size else 0.0


def unstable_poles(model: TransferFunction, pole_tol: float = POLE_TOL) -> list[complex]:
    """Poles beyond the tolerances: complex ones beyond 1 + ``pole_tol``, real ones beyond 1.001."""
    out = []
    for p in model.poles():
        c = complex(p)
        lim = 1.0 + pole_tol if abs(c.imag) > 1e-12 else REAL_POLE_MAX
        if abs(c) > lim:
            out.append(c)
    return out


def step_speed(model: TransferFunction, window: tuple[float, float] = STEP_WINDOW) -> float:
    """Speed (deg/s per unit u) of the model's response to a unit step, over ``window`` after it."""
    dt = model.sample_time
    k0, k1 = (round(t / dt) for t in window)
    y = model.simulate(np.ones(k1 + model.delay + 1))
    k0, k1 = k0 + model.delay, k1 + model.delay
    return float((y[k1] - y[k0]) / ((k1 - k0) * dt))


def eq19_speed(gain: float, damping: float, supply_voltage: float) -> float:
    """No-load speed of eq. 19 per unit u, deg/s: q' = gain V / damping with V = u/100 V_s."""
    return math.degrees(gain * supply_voltage / 100.0 / damping)


def sanity_flags(
    joint: str, model: TransferFunction, expected_speed: float | None = None, pole_tol: float = POLE_TOL,
    speed_tol: float = SPEED_TOL,
) -> tuple[list[str], dict[str, float]]:
    """Warnings for an identified model (module docstring) and the figures behind them.

    ``expected_speed``: eq. 19's no-load speed per unit u (deg/s), or None to skip that check.
    """
    flags: list[str] = []
    info: dict[str, float] = {"max_pole": max_pole(model)}
    bad = unstable_poles(model, pole_tol)
    if bad:
        p = max(bad, key=abs)
        kind = "complex" if abs(complex(p).imag) > 1e-12 else "real"
        lim = f"1 + {pole_tol:g}" if kind == "complex" else f"{REAL_POLE_MAX:g}"
        flags.append(f"{joint}: unstable model: a {kind} pole of modulus {abs(p):.5f} "
                     f"lies outside the unit circle (beyond {lim})")
    if expected_speed is not None and expected_speed > 0:
        v = step_speed(model)
        info["step_speed"] = v
        info["eq19_speed"] = expected_speed
        info["speed_ratio"] = v / expected_speed
        if not abs(v / expected_speed - 1.0) <= speed_tol:
            flags.append(f"{joint}: step-test speed {v:.4g} deg/s per unit u differs from eq. 19's no-load "
                         f"{expected_speed:.4g} by {100 * (v / expected_speed - 1):+.0f} % "
                         f"(beyond ±{100 * speed_tol:.0f} %)")
    return flags, info
