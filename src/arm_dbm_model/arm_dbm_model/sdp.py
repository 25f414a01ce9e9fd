"""State-dependent-parameter (SDP) TF models, eq. (16)-(17) of the paper: the model and its simulation.

``y_k = -a1(chi) y_{k-1} - ... - an(chi) y_{k-n} + b1(chi) u_{k-d} + ... + bm(chi) u_{k-d-m+1}``

Each parameter is a polynomial in one chosen state, ``p(chi) = sum_r c_r chi^r`` over a set
of powers r, with the state a lagged input or output: ``u[k-1]``, ``y[k-1]`` ... (the paper's
Table 2 uses u_{k-1}, u_{k-2} and y_{k-1}). A parameter without a state is a constant.

The estimation of such a model from data (identifiability check, LS, iterative IV,
simulation-error refinement) is :func:`arm_dbm_model.sdp_estimation.sdp_fit`.

This module knows nothing of ROS.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .sriv import DataError
from .tf import ModelError, TransferFunction

FloatArray = NDArray[np.float64]

_STATE_RE = re.compile(r"^\s*([uy])\s*\[\s*k\s*-\s*(\d+)\s*\]\s*$")
_STATE_RE0 = re.compile(r"^\s*([uy])\s*\[\s*k\s*\]\s*$")


@dataclass(frozen=True)
class State:
    """A lagged signal ``u[k-lag]`` or ``y[k-lag]``."""

    signal: Literal["u", "y"]
    lag: int

    @classmethod
    def parse(cls, text: str) -> State:
        """Parse ``"u[k-1]"`` / ``"y[k-2]"`` / ``"u[k]"``."""
        mt = _STATE_RE.match(str(text))
        if mt:
            sig, lag = mt.group(1), int(mt.group(2))
        elif _STATE_RE0.match(str(text)):
            sig, lag = str(text).strip()[0], 0
        else:
            raise ModelError(f"state: expected 'u[k-<lag>]' or 'y[k-<lag>]', got {text!r}")
        if sig == "y" and lag < 1:
            raise ModelError(
                f"state: an output state needs lag >= 1 (y_k is what the model predicts), got {text!r}"
            )
        return cls(sig, lag)  # type: ignore[arg-type]

    def __str__(self) -> str:
        """Return the canonical text form, e.g. ``u[k-1]``."""
        return f"{self.signal}[k]" if self.lag == 0 else f"{self.signal}[k-{self.lag}]"


@dataclass(frozen=True)
class SDPParam:
    """``p(chi) = sum_r coeffs[i] chi^powers[i]``; ``state`` None means a constant."""

    coeffs: tuple[float, ...]
    powers: tuple[int, ...] = (0,)
    state: State | None = None

    def __post_init__(self) -> None:
        """Validate lengths and values."""
        object.__setattr__(self, "coeffs", tuple(float(c) for c in self.coeffs))
        object.__setattr__(self, "powers", tuple(int(p) for p in self.powers))
        if len(self.coeffs) != len(self.powers):
            raise ModelError(f"coeffs {list(self.coeffs)} and powers {list(self.powers)} differ in length")
        if any(p < 0 for p in self.powers) or len(set(self.powers)) != len(self.powers):
            raise ModelError(f"powers must be distinct and >= 0, got {list(self.powers)}")
        if self.state is None and any(p != 0 for p in self.powers):
            raise ModelError("a parameter with powers > 0 needs a state")
        if not all(math.isfinite(c) for c in self.coeffs):
            raise ModelError(f"coeffs must be finite, got {list(self.coeffs)}")

    def value(self, chi: float) -> float:
        """Evaluate at the state value ``chi``."""
        return sum(c * chi**p for c, p in zip(self.coeffs, self.powers))

    def values(self, chi: FloatArray) -> FloatArray:
        """Vectorised :meth:`value`."""
        out = np.zeros_like(chi, dtype=np.float64)
        for c, p in zip(self.coeffs, self.powers):
            out = out + c * chi**p
        return out

    def poly(self) -> np.polynomial.Polynomial:
        """Return the parameter as a numpy Polynomial in chi."""
        deg = max(self.powers)
        c = np.zeros(deg + 1)
        for ci, p in zip(self.coeffs, self.powers):
            c[p] += ci
        return np.polynomial.Polynomial(c)

    def at_zero(self) -> float:
        """Value at chi = 0 (the constant coefficient)."""
        return sum(c for c, p in zip(self.coeffs, self.powers) if p == 0)


@dataclass(frozen=True)
class SDPModel:
    """An SDP-TF model (eq. 16) with polynomial parameters."""

    a: tuple[SDPParam, ...]
    b: tuple[SDPParam, ...]
    delay: int
    sample_time: float = 0.04

    def __post_init__(self) -> None:
        """Validate orders and delay."""
        object.__setattr__(self, "a", tuple(self.a))
        object.__setattr__(self, "b", tuple(self.b))
        if len(self.b) < 1:
            raise ModelError("b: at least one numerator parameter is needed")
        if int(self.delay) < 0:
            raise ModelError(f"delay: must be >= 0, got {self.delay}")

    @property
    def structure(self) -> tuple[int, int, int]:
        """Return the triad ``(n, m, d)``."""
        return (len(self.a), len(self.b), int(self.delay))

    @property
    def params(self) -> tuple[SDPParam, ...]:
        """All parameters, a first."""
        return self.a + self.b

    @property
    def start(self) -> int:
        """First index whose regressors and states need no history."""
        n, m, d = self.structure
        lags = [n, d + m - 1] + [p.state.lag for p in self.params if p.state is not None]
        return max(lags)

    @property
    def coeff_vector(self) -> FloatArray:
        """All coefficients stacked, parameter by parameter."""
        return np.array([c for p in self.params for c in p.coeffs])

    def with_coeffs(self, theta: ArrayLike) -> SDPModel:
        """Return the same structure and states with new coefficients."""
        th = np.asarray(theta, dtype=np.float64)
        out = []
        i = 0
        for p in self.params:
            k = len(p.coeffs)
            out.append(SDPParam(tuple(th[i : i + k]), p.powers, p.state))
            i += k
        if i != th.size:
            raise ModelError(f"expected {i} coefficients, got {th.size}")
        n = len(self.a)
        return SDPModel(tuple(out[:n]), tuple(out[n:]), self.delay, self.sample_time)

    def linearised(self, chi: float = 0.0) -> TransferFunction:
        """Return the frozen-parameter TF with every state at ``chi`` (default the constant terms)."""
        return TransferFunction(
            tuple(p.value(chi) for p in self.a),
            tuple(p.value(chi) for p in self.b),
            self.delay,
            self.sample_time,
        )

    def column_names(self) -> list[str]:
        """Names of the regressor columns, e.g. ``-u[k-1]^2*y[k-1]``."""
        d = self.structure[2]
        names = []
        for i, p in enumerate(self.a, 1):
            for r in p.powers:
                names.append(f"-y[k-{i}]" + (f"*{p.state}^{r}" if r else ""))
        for j, p in enumerate(self.b):
            lag = d + j
            for r in p.powers:
                names.append(f"u[k-{lag}]" + (f"*{p.state}^{r}" if r else ""))
        return names

    # ------------------------------------------------------------------ simulation
    def simulate(
        self, u: ArrayLike, y_hist: ArrayLike | None = None, u_hist: ArrayLike | None = None
    ) -> FloatArray:
        """Deterministic response to ``u`` (eq. 16 as a recursion) from chronological histories."""
        uu = np.asarray(u, dtype=np.float64).ravel()
        s = self.start
        hu = np.zeros(s)
        hy = np.zeros(s)
        if u_hist is not None and s:
            h = np.asarray(u_hist, dtype=np.float64).ravel()[-s:]
            hu[s - h.size :] = h
        if y_hist is not None and s:
            h = np.asarray(y_hist, dtype=np.float64).ravel()[-s:]
            hy[s - h.size :] = h
        ufull = np.concatenate([hu, uu])
        yfull = np.concatenate([hy, np.zeros(uu.size)])
        self._run(ufull, yfull, s)
        return yfull[s:]

    def _run(self, u: FloatArray, y: FloatArray, first: int) -> None:
        """In-place recursion over y[first:], u known everywhere."""
        n, m, d = self.structure
        N = y.size
        ul = u.tolist()
        yl = y.tolist()
        # Per parameter: (is_y_state, lag, coeffs, powers); u-states are evaluated vectorised.
        specs = []
        pre: list[list[float] | None] = []
        for p in self.params:
            if p.state is None:
                specs.append((0, 0, p.at_zero()))
                pre.append(None)
            elif p.state.signal == "u":
                chi = np.zeros(N)
                lag = p.state.lag
                chi[lag:] = u[: N - lag] if lag else u
                pre.append(p.values(chi).tolist())
                specs.append((1, 0, 0.0))
            else:
                specs.append((2, p.state.lag, 0.0))
                pre.append(None)
        ypolys = [(list(p.coeffs), list(p.powers)) for p in self.params]
        blags = [d + j for j in range(m)]
        for k in range(first, N):
            acc = 0.0
            for idx in range(n + m):
                kind, lag, const = specs[idx]
                if kind == 0:
                    val = const
                elif kind == 1:
                    val = pre[idx][k]  # type: ignore[index]
                else:
                    chi = yl[k - lag]
                    cs, ps = ypolys[idx]
                    val = 0.0
                    for c, pw in zip(cs, ps):
                        val += c * chi**pw
                if idx < n:
                    acc -= val * yl[k - idx - 1]
                else:
                    acc += val * ul[k - blags[idx - n]]
            if not math.isfinite(acc) or abs(acc) > 1e12:
                yl[k:] = [math.inf] * (N - k)
                break
            yl[k] = acc
        y[:] = yl

    def simulate_data(self, u: ArrayLike, y: ArrayLike, y_init: ArrayLike | None = None) -> FloatArray:
        """Simulate over a record; the first :attr:`start` samples come from the data.

        ``y_init`` optionally replaces the last n of those initial samples (fitted ICs).
        """
        uu = np.asarray(u, dtype=np.float64).ravel()
        yy = np.asarray(y, dtype=np.float64).ravel()
        s = self.start
        if yy.size <= s:
            raise DataError(f"record of {yy.size} samples is too short for this SDP model (start {s})")
        out = yy.copy()
        if y_init is not None:
            yi = np.asarray(y_init, dtype=np.float64).ravel()
            out[s - yi.size : s] = yi
        out[s:] = 0.0
        self._run(uu, out, s)
        return out


@dataclass(frozen=True)
class SDPTermSpec:
    """How one parameter depends on a state: ``state`` (None = constant) and its ``powers``."""

    state: State | None
    powers: tuple[int, ...]

    @classmethod
    def parse(cls, text: str) -> SDPTermSpec:
        """Parse ``"const"`` or ``"u[k-1]:0,2"`` (state, then the powers)."""
        t = str(text).strip()
        if t in ("const", "constant", ""):
            return cls(None, (0,))
        if ":" not in t:
            raise ModelError(
                f"SDP term: expected 'const' or '<state>:<powers>' like 'u[k-1]:0,2', got {text!r}"
            )
        st, pw = t.split(":", 1)
        try:
            powers = tuple(int(p) for p in pw.split(","))
        except ValueError:
            raise ModelError(f"SDP term {text!r}: powers must be integers like '0,2'") from None
        return cls(State.parse(st), powers)


def template(
    structure: Sequence[int],
    a_terms: Sequence[SDPTermSpec],
    b_terms: Sequence[SDPTermSpec],
    sample_time: float = 0.04,
) -> SDPModel:
    """Return an SDP model with zero coefficients for the given terms."""
    n, m, d = (int(v) for v in structure)
    if len(a_terms) != n or len(b_terms) != m:
        raise ModelError(
            f"structure {[n, m, d]} needs {n} a-terms and {m} b-terms, got {len(a_terms)} and {len(b_terms)}"
        )
    mk = [SDPParam(tuple(0.0 for _ in t.powers), t.powers, t.state) for t in list(a_terms) + list(b_terms)]
    return SDPModel(tuple(mk[:n]), tuple(mk[n:]), d, sample_time)
