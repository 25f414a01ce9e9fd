"""Discrete-time transfer-function models of the paper's section 5 (linear part of eq. 16-17).

The model, in the paper's notation (docs/DESIGN.md section 2)::

    y_k = -a1 y_{k-1} - ... - an y_{k-n} + b1 u_{k-d} + ... + bm u_{k-d-m+1}

i.e. ``y = B(z^-1) / A(z^-1) z^-d u`` with ``A = 1 + a1 z^-1 + ... + an z^-n`` and
``B = b1 + b2 z^-1 + ... + bm z^-(m-1)``. ``structure`` is ``[n, m, d]``. The joint angle y is in
degrees, the normalized input u in [-100, 100] (Table 2 units).

Histories are given in chronological order: ``y_hist[-1]`` is y_{-1}, the sample just before
``u[0]``/``y[0]``. Missing history defaults to zeros.

This module knows nothing of ROS.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

#: Poles closer to 1 than this count as integrators (steady gain infinite).
INTEGRATOR_TOL = 1e-9
#: Relative residual norm below which a free-response column counts as dependent on the others
#: in :meth:`TransferFunction.simulate_data` (``numpy.linalg.lstsq`` on the basis is used then).
BASIS_RANK_TOL = 1e-8


class ModelError(ValueError):
    """A model is malformed (orders, delay, coefficients)."""


def _as_1d(x: ArrayLike, name: str) -> FloatArray:
    arr = np.asarray(x, dtype=np.float64)
    if arr.ndim != 1:
        raise ModelError(f"{name}: expected a 1-D sequence, got shape {arr.shape}")
    return arr


def _history(hist: ArrayLike | None, length: int, name: str) -> FloatArray:
    """Return the last ``length`` history samples (chronological), zero-padded at the far past."""
    out = np.zeros(length)
    if hist is None or length == 0:
        return out
    h = _as_1d(hist, name)
    take = h[-length:] if h.size >= length else h
    if take.size:
        out[length - take.size :] = take
    return out


def _project(cols: list[FloatArray], target: FloatArray) -> FloatArray | None:
    """Least-squares fit of ``target`` by the few long columns ``cols`` (the fitted values).

    Classical Gram-Schmidt with reorthogonalisation ("twice is enough") builds an orthonormal
    basis Q and returns ``Q Q^T target``: accurate to rounding for any well-posed basis and
    several times cheaper than ``numpy.linalg.lstsq`` on the N x n matrix. Returns ``None`` when
    a column is (numerically) in the span of the others (relative residual norm below
    :data:`BASIS_RANK_TOL`); the caller then uses lstsq.
    """
    qs: list[FloatArray] = []
    for c in cols:
        w = c
        for _ in range(2):
            for q in qs:
                w = w - float(q @ w) * q
        norm_c = math.sqrt(float(c @ c))
        norm_w = math.sqrt(float(w @ w))
        if not (math.isfinite(norm_w) and norm_w > BASIS_RANK_TOL * norm_c):
            return None
        qs.append(w / norm_w)
    fit = float(qs[0] @ target) * qs[0]
    for q in qs[1:]:
        fit += float(q @ target) * q
    return fit


@dataclass(frozen=True)
class TransferFunction:
    """A discrete-time TF model ``y = B/A z^-d u`` (eq. 17 with constant parameters)."""

    a: tuple[float, ...]
    b: tuple[float, ...]
    delay: int
    sample_time: float = 0.04

    def __post_init__(self) -> None:
        """Validate orders, delay and coefficients."""
        object.__setattr__(self, "a", tuple(float(v) for v in self.a))
        object.__setattr__(self, "b", tuple(float(v) for v in self.b))
        if len(self.b) < 1:
            raise ModelError("b: at least one numerator coefficient is needed (m >= 1)")
        if not isinstance(self.delay, (int, np.integer)) or isinstance(self.delay, bool) or self.delay < 0:
            raise ModelError(f"delay: must be an integer >= 0, got {self.delay!r}")
        object.__setattr__(self, "delay", int(self.delay))
        for name, vals in (("a", self.a), ("b", self.b)):
            if not all(math.isfinite(v) for v in vals):
                raise ModelError(f"{name}: coefficients must be finite, got {list(vals)}")
        if not (math.isfinite(self.sample_time) and self.sample_time > 0):
            raise ModelError(f"sample_time: must be > 0, got {self.sample_time!r}")

    @classmethod
    def from_structure(
        cls, structure: Sequence[int], theta: ArrayLike, sample_time: float = 0.04
    ) -> TransferFunction:
        """Build from ``[n, m, d]`` and the stacked parameter vector ``[a1..an, b1..bm]``."""
        n, m, d = (int(v) for v in structure)
        th = _as_1d(theta, "theta")
        if th.size != n + m:
            raise ModelError(f"theta: expected {n + m} values for structure {[n, m, d]}, got {th.size}")
        return cls(tuple(th[:n]), tuple(th[n:]), d, sample_time)

    @property
    def n(self) -> int:
        """Denominator order."""
        return len(self.a)

    @property
    def m(self) -> int:
        """Return the number of numerator coefficients."""
        return len(self.b)

    @property
    def structure(self) -> tuple[int, int, int]:
        """Return the triad ``(n, m, d)``."""
        return (self.n, self.m, self.delay)

    @property
    def theta(self) -> FloatArray:
        """Stacked parameters ``[a1..an, b1..bm]``."""
        return np.array(self.a + self.b)

    @property
    def start(self) -> int:
        """First sample index whose regressor needs no history: ``max(n, d + m - 1)``."""
        return max(self.n, self.delay + self.m - 1)

    # ------------------------------------------------------------------ simulation
    def simulate(
        self, u: ArrayLike, y_hist: ArrayLike | None = None, u_hist: ArrayLike | None = None
    ) -> FloatArray:
        """Deterministic response to ``u`` (length N) from the given histories.

        ``y_hist``/``u_hist`` hold the outputs/inputs before ``u[0]`` in chronological order.
        """
        from scipy.signal import lfilter, lfiltic

        uu = _as_1d(u, "u")
        n, m, d = self.structure
        hu = _history(u_hist, d + m - 1, "u_hist")
        hy = _history(y_hist, n, "y_hist")
        num = np.concatenate([np.zeros(d), np.asarray(self.b)])
        den = np.concatenate([[1.0], np.asarray(self.a)])
        if n == 0 and d + m - 1 == 0:
            return np.asarray(lfilter(num, den, uu), dtype=np.float64)
        # lfiltic wants the most recent sample first.
        zi = lfiltic(num, den, hy[::-1], hu[::-1]) if max(n, d + m - 1) > 0 else None
        if zi is None or len(zi) == 0:
            return np.asarray(lfilter(num, den, uu), dtype=np.float64)
        y, _ = lfilter(num, den, uu, zi=zi)
        return np.asarray(y, dtype=np.float64)

    def free_response_basis(self, length: int) -> FloatArray:
        """Responses (length x n) to unit output histories y_{-n..-1}, zero input."""
        basis = np.zeros((length, self.n))
        zeros = np.zeros(length)
        for i in range(self.n):
            h = np.zeros(self.n)
            h[i] = 1.0
            basis[:, i] = self.simulate(zeros, y_hist=h)
        return basis

    def simulate_data(self, u: ArrayLike, y: ArrayLike, ic: Literal["data", "fit"] = "fit") -> FloatArray:
        """Simulate over a record, initial conditions from the data.

        The first :attr:`start` samples are taken from ``y`` (``ic='data'``) or, for
        ``ic='fit'``, the n initial outputs are chosen by least squares so that the whole
        deterministic response best matches ``y`` (for an integrator an initial offset never
        decays, so fitting it is the honest choice). Returns x_hat (length N); samples before
        :attr:`start` equal ``y``.
        """
        uu = _as_1d(u, "u")
        yy = _as_1d(y, "y")
        if uu.size != yy.size:
            raise ModelError(f"u and y lengths differ: {uu.size} != {yy.size}")
        s = self.start
        if yy.size <= s:
            raise ModelError(f"record of {yy.size} samples is too short for structure {list(self.structure)}")
        out = yy.copy()
        if ic == "fit" and self.n > 0:
            from scipy.signal import lfilter

            n = self.n
            num = np.concatenate([np.zeros(self.delay), np.asarray(self.b)])
            den = np.concatenate([[1.0], np.asarray(self.a)])
            N = yy.size
            # Row 0: B u (forced response from rest at sample 0 after 1/A); row 1: a unit
            # impulse, whose response g through 1/A gives the n free solutions g_{k+1+j} that
            # absorb the unknown state at the record's start. One causal filter call for both
            # (zero padding at the end changes nothing before it).
            drive = np.zeros((2, N + n + 1))
            drive[0, :N] = np.convolve(uu, num)[:N]
            drive[1, 0] = 1.0
            with np.errstate(all="ignore"):
                both = lfilter([1.0], den, drive, axis=1)
                head = both[:, : N + n]
                finite = float(head.max()) < 1e150 and float(head.min()) > -1e150  # False for nan
            if not finite:
                raise ModelError(
                    f"simulation of structure {list(self.structure)} diverges "
                    f"(poles {np.round(self.poles(), 4).tolist()})"
                )
            base = both[0, s:N]
            g = both[1]
            cols = [g[1 + j + s : 1 + j + N] for j in range(n)]
            target = yy[s:] - base
            fit = _project(cols, target)
            if fit is None:
                coef = np.linalg.lstsq(np.column_stack(cols), target, rcond=None)[0]
                fit = np.column_stack(cols) @ coef
            forced = base + fit
        elif ic == "data" or self.n == 0:
            forced = self.simulate(uu[s:], y_hist=yy[s - self.n : s] if self.n else None, u_hist=uu[:s])
        else:
            raise ModelError(f"ic: expected 'data' or 'fit', got {ic!r}")
        out[s:] = forced
        return out

    # ------------------------------------------------------------------ properties
    def poles(self) -> NDArray[np.floating[Any] | np.complexfloating[Any, Any]]:
        """Roots of ``z^n A(z^-1)``."""
        if self.n == 0:
            return np.zeros(0)
        return np.asarray(np.roots(np.concatenate([[1.0], np.asarray(self.a)])))

    def zeros(self) -> NDArray[np.floating[Any] | np.complexfloating[Any, Any]]:
        """Roots of ``z^(m-1) B(z^-1)`` (the delay adds poles at 0, not zeros)."""
        if self.m <= 1:
            return np.zeros(0)
        return np.asarray(np.roots(np.asarray(self.b)))

    def is_stable(self, radius: float = 1.0) -> bool:
        """All poles strictly inside ``radius``."""
        p = self.poles()
        return bool(np.all(np.abs(p) < radius)) if p.size else True

    def is_minimum_phase(self) -> bool:
        """All zeros strictly inside the unit circle (exact inversion is then stable)."""
        z = self.zeros()
        return bool(np.all(np.abs(z) < 1.0)) if z.size else True

    def a_at_one(self) -> float:
        """A(1) = 1 + sum(a)."""
        return 1.0 + float(sum(self.a))

    def b_at_one(self) -> float:
        """B(1) = sum(b)."""
        return float(sum(self.b))

    def is_integrator(self) -> bool:
        """A(1) = 0 within :data:`INTEGRATOR_TOL` (a pole at z = 1)."""
        return abs(self.a_at_one()) < INTEGRATOR_TOL

    def steady_gain(self) -> float:
        """Steady-state gain B(1)/A(1) (deg per unit u); ``inf`` for an integrator."""
        a1 = self.a_at_one()
        if abs(a1) < INTEGRATOR_TOL:
            return math.copysign(math.inf, self.b_at_one()) if self.b_at_one() != 0 else math.nan
        return self.b_at_one() / a1

    def steady_speed(self) -> float:
        """Steady speed per unit u of an integrator, deg/s per unit u (nan if not one).

        With ``A = (1 - z^-1) A'(z^-1)`` the ramp slope is B(1)/A'(1) per sample.
        """
        if not self.is_integrator():
            return math.nan
        den = np.concatenate([[1.0], np.asarray(self.a)])
        q, _ = np.polydiv(den, np.array([1.0, -1.0]))
        return self.b_at_one() / float(np.sum(q)) / self.sample_time

    def time_constants(self) -> list[float]:
        """Time constants -dt/ln|p| (s) of the real positive poles inside the unit circle."""
        out = []
        for p in self.poles():
            if abs(complex(p).imag) < 1e-12 and 0 < complex(p).real < 1 - INTEGRATOR_TOL:
                out.append(-self.sample_time / math.log(complex(p).real))
        return sorted(out, reverse=True)

    def steady_input(self, y: float) -> float:
        """Constant input that holds a constant output ``y`` (0 for an integrator)."""
        if self.is_integrator():
            return 0.0
        bsum = self.b_at_one()
        if bsum == 0:
            raise ModelError("B(1) = 0: no constant input holds a constant output")
        return y * self.a_at_one() / bsum
