"""State-dependent-parameter (SDP) TF models, eq. (16)-(17) of the paper.

``y_k = -a1(chi) y_{k-1} - ... - an(chi) y_{k-n} + b1(chi) u_{k-d} + ... + bm(chi) u_{k-d-m+1}``

Each parameter is a polynomial in one chosen state, ``p(chi) = sum_r c_r chi^r`` over a set
of powers r, with the state a lagged input or output: ``u[k-1]``, ``y[k-1]`` ... (the paper's
Table 2 uses u_{k-1}, u_{k-2} and y_{k-1}). A parameter without a state is a constant.

Estimation (:func:`sdp_fit`), the robust alternative of docs/DESIGN.md section 5 to CAPTAIN's
smoothing-based SDP estimation:

1. identifiability check on the LS regressor matrix: the condition number of the
   column-normalised matrix. Above ``refuse_cond`` (1e8) :class:`SDPIdentifiabilityError` is
   raised, naming the collinear columns; above ``warn_cond`` (1e5) the result carries a warning.
   A binary PRBS makes u^2 constant, so ``u^2 y_{k-1}`` is a multiple of ``y_{k-1}``: the
   condition number is ~1e16 and the fit is refused; a multi-level input is needed;
2. linear least squares on the regressors ``-chi^r y_{k-i}`` and ``chi^r u_{k-d-j+1}``;
3. iterative IV: the instruments replace y (and y-states) by the output x-hat of the current
   SDP model simulated on u, until the relative change < 1e-6;
4. simulation-error refinement with ``scipy.optimize.least_squares`` over the coefficients and
   the n initial outputs (the integrating slew keeps any initial offset forever).

This module knows nothing of ROS.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .sriv import DataError, Experiment, as_experiments, check_data, to_form
from .tf import ModelError, TransferFunction

FloatArray = NDArray[np.float64]

_STATE_RE = re.compile(r"^\s*([uy])\s*\[\s*k\s*-\s*(\d+)\s*\]\s*$")
_STATE_RE0 = re.compile(r"^\s*([uy])\s*\[\s*k\s*\]\s*$")

WARN_COND = 1e5
REFUSE_COND = 1e8


class SDPIdentifiabilityError(DataError):
    """The input cannot identify the SDP terms (regressors collinear)."""

    def __init__(self, message: str, condition: float, columns: list[str]):
        """Keep the condition number and the offending column names."""
        super().__init__(message)
        self.condition = condition
        self.columns = columns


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


@dataclass(frozen=True)
class SDPResult:
    """An SDP estimate with statistics."""

    model: SDPModel
    se: FloatArray
    rt2: float
    sigma2: float
    condition: float
    warnings: list[str]
    stages: dict[str, SDPModel] = field(default_factory=dict, repr=False)
    n_samples: int = 0
    form: str = "deviation"
    y0: tuple[float, ...] = ()  # operating point subtracted per experiment (deg)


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


def _state_series(p: SDPParam, u: FloatArray, y: FloatArray) -> FloatArray:
    N = u.size
    chi = np.zeros(N)
    if p.state is None:
        return chi
    src = u if p.state.signal == "u" else y
    lag = p.state.lag
    chi[lag:] = src[: N - lag] if lag else src
    return chi


def regressors(
    model: SDPModel, u: FloatArray, y: FloatArray, y_state: FloatArray | None = None
) -> FloatArray:
    """Rows start..N-1 of the SDP regressors; ``y_state`` replaces y in the states (instruments)."""
    d = model.structure[2]
    s = model.start
    N = u.size
    ys = y if y_state is None else y_state
    cols = []
    for i, p in enumerate(model.a, 1):
        chi = _state_series(p, u, ys)
        ylag = np.zeros(N)
        ylag[i:] = y[: N - i]
        for r in p.powers:
            cols.append(-(chi**r if r else 1.0) * ylag)
    for j, p in enumerate(model.b):
        chi = _state_series(p, u, ys)
        lag = d + j
        ulag = np.zeros(N)
        ulag[lag:] = u[: N - lag] if lag else u
        for r in p.powers:
            cols.append((chi**r if r else 1.0) * ulag)
    return np.column_stack(cols)[s:]


def condition_number(Phi: FloatArray) -> tuple[float, FloatArray]:
    """Condition number of the column-normalised matrix and its weakest right singular vector."""
    norms = np.linalg.norm(Phi, axis=0)
    norms[norms == 0] = 1.0
    sv = np.linalg.svd(Phi / norms, full_matrices=False)
    s = sv[1]
    cond = float(s[0] / s[-1]) if s[-1] > 0 else math.inf
    return cond, sv[2][-1]


def check_identifiability(
    model: SDPModel,
    u: ArrayLike | Sequence[ArrayLike],
    y: ArrayLike | Sequence[ArrayLike],
    warn_cond: float = WARN_COND,
    refuse_cond: float = REFUSE_COND,
) -> tuple[float, list[str]]:
    """Condition number and warnings; raises :class:`SDPIdentifiabilityError` above ``refuse_cond``."""
    exps = as_experiments(u, y)
    Phi = np.vstack([regressors(model, e.u, e.y) for e in exps])
    cond, vec = condition_number(Phi)
    names = model.column_names()
    weak = [names[i] for i in np.argsort(-np.abs(vec)) if abs(vec[i]) > 0.1][:4]
    msg = (
        f"SDP regressors are nearly collinear: condition number {cond:.3g} "
        f"(columns {', '.join(weak)}). The input cannot identify these state dependencies; "
        "a binary PRBS makes u^2 constant. Use a multi-level input (prbs_multilevel) or fewer SDP terms."
    )
    if cond > refuse_cond:
        raise SDPIdentifiabilityError(msg, cond, weak)
    warnings = [msg.replace("nearly collinear", "poorly conditioned")] if cond > warn_cond else []
    return cond, warnings


def _sim_error(model: SDPModel, exps: Sequence[Experiment]) -> float:
    """Sum of squared simulation errors (inf when the simulation diverges)."""
    tot = 0.0
    for e in exps:
        with np.errstate(all="ignore"):
            r = (e.y - model.simulate_data(e.u, e.y))[model.start :]
        if not np.all(np.isfinite(r)):
            return math.inf
        tot += float(r @ r)
    return tot


def _linear_start(model: SDPModel, exps: Sequence[Experiment], sample_time: float) -> SDPModel | None:
    """``model`` with its constant terms from a linear SRIV fit and every state term zero."""
    from .sriv import sriv

    try:
        lin = sriv(  # the records are already in the model's form
            [e.u for e in exps],
            [e.y for e in exps],
            model.structure,
            sample_time=sample_time,
            form="absolute",
        )
    except (ValueError, np.linalg.LinAlgError):
        return None
    vals = list(lin.model.a) + list(lin.model.b)
    coeffs = []
    for p, v in zip(model.params, vals):
        coeffs += [v if pw == 0 else 0.0 for pw in p.powers]
    return model.with_coeffs(coeffs)


def sdp_fit(
    u: ArrayLike | Sequence[ArrayLike],
    y: ArrayLike | Sequence[ArrayLike],
    structure: Sequence[int],
    a_terms: Sequence[SDPTermSpec | str],
    b_terms: Sequence[SDPTermSpec | str],
    sample_time: float = 0.04,
    iv_iter: int = 10,
    refine: bool = True,
    warn_cond: float = WARN_COND,
    refuse_cond: float = REFUSE_COND,
    max_nfev: int = 200,
    form: str = "deviation",
) -> SDPResult:
    """Estimate an SDP model (LS, iterative IV, simulation-error refinement); see module docstring.

    ``form='deviation'`` (default) fits y - y0 per experiment, output states included (the
    y-states of the model are deviations too); ``'absolute'`` fits the angles as they are.
    """
    from scipy.optimize import least_squares

    exps, y0 = to_form(as_experiments(u, y), form)
    check_data(exps, structure)
    at = [t if isinstance(t, SDPTermSpec) else SDPTermSpec.parse(t) for t in a_terms]
    bt = [t if isinstance(t, SDPTermSpec) else SDPTermSpec.parse(t) for t in b_terms]
    model = template(structure, at, bt, sample_time)
    cond, warnings = check_identifiability(
        model, [e.u for e in exps], [e.y for e in exps], warn_cond, refuse_cond
    )
    s = model.start
    Phi = np.vstack([regressors(model, e.u, e.y) for e in exps])
    Y = np.concatenate([e.y[s:] for e in exps])
    norms = np.linalg.norm(Phi, axis=0)
    norms[norms == 0] = 1.0
    theta = np.linalg.lstsq(Phi / norms, Y, rcond=None)[0] / norms
    stages: dict[str, SDPModel] = {"ls": model.with_coeffs(theta)}
    # LS is biased by output noise (like LS-ARX); start the IV from whichever simulates better:
    # the LS estimate or the linear SRIV model at the same structure (state terms zero).
    start_lin = _linear_start(model, exps, sample_time)
    if start_lin is not None:
        theta_lin = start_lin.coeff_vector
        if _sim_error(model.with_coeffs(theta_lin), exps) < _sim_error(model.with_coeffs(theta), exps):
            theta = theta_lin
            stages["linear"] = start_lin
    # Iterative IV.
    for _ in range(iv_iter):
        cur = model.with_coeffs(theta)
        ins_rows = []
        ok = True
        for e in exps:
            with np.errstate(all="ignore"):
                xh = cur.simulate_data(e.u, e.y)
            if not np.all(np.isfinite(xh)):
                ok = False
                break
            ins_rows.append(regressors(model, e.u, xh, y_state=xh))
        if not ok:
            warnings.append("IV stage stopped: the LS model's simulation diverges")
            break
        Z = np.vstack(ins_rows)
        try:
            new = np.linalg.solve((Z / norms).T @ (Phi / norms), (Z / norms).T @ Y) / norms
        except np.linalg.LinAlgError:
            break
        change = float(np.linalg.norm(new - theta) / max(float(np.linalg.norm(theta)), 1e-300))
        theta = new
        if change < 1e-6:
            break
    stages["iv"] = model.with_coeffs(theta)
    n = structure[0]
    y_inits: list[FloatArray | None] = [e.y[s - n : s].copy() if n else None for e in exps]
    ntheta = theta.size

    def residual(x: FloatArray) -> FloatArray:
        mdl = model.with_coeffs(x[:ntheta])
        out = []
        for i, e in enumerate(exps):
            yi = x[ntheta + i * n : ntheta + (i + 1) * n] if n else None
            sim = mdl.simulate_data(e.u, e.y, yi)
            r = (e.y - sim)[s:]
            out.append(np.where(np.isfinite(r), r, 1e6))
        return np.concatenate(out)

    x0 = np.concatenate([theta] + [yi for yi in y_inits if yi is not None])
    jac_se = np.full(ntheta, math.nan)
    if refine:
        sol = least_squares(residual, x0, x_scale="jac", max_nfev=max_nfev, method="trf")
        x = sol.x
        r = sol.fun
        J = sol.jac
    else:
        x = x0
        r = residual(x0)
        J = None
    theta = x[:ntheta]
    final = model.with_coeffs(theta)
    sigma2 = float(np.var(r))
    var_y = float(np.var(Y))
    rt2 = 1.0 - sigma2 / var_y if var_y > 0 else math.nan
    if J is not None:
        try:
            cov = sigma2 * np.linalg.pinv(J.T @ J)
            jac_se = np.sqrt(np.clip(np.diag(cov)[:ntheta], 0, None))
        except np.linalg.LinAlgError:
            pass
    if not np.all(np.isfinite(final.simulate_data(exps[0].u, exps[0].y))):
        warnings.append("the estimated SDP model's simulation diverges on the estimation data")
    return SDPResult(final, jac_se, rt2, sigma2, cond, warnings, stages, int(r.size), form, y0)
