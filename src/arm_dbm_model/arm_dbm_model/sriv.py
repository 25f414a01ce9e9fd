"""Simplified refined instrumental variable (SRIV) estimation of discrete TF models (section 5).

Young's SRIV for ``y_k = B/A u_{k-d} + e_k`` (DESIGN.md section 5), written from the algorithm
(there is no Python package for it; CAPTAIN's ``rivid``/``riv`` and hydromad's
``armax.sriv.fit`` are the references):

1. LS-ARX start: regress y_k on ``[-y_{k-1}..-y_{k-n}, u_{k-d}..u_{k-d-m+1}]``.
2. Iterate: take A-hat from the last estimate and move its roots inside radius
   :data:`PREFILTER_RADIUS` (Table 2's slew is an exact integrator; an unclipped 1/A-hat would
   not decay); auxiliary model x-hat = B-hat/A-hat u (the instrument); prefilter y, u and x-hat by
   1/A-hat; solve the IV normal equations ``[sum phi-hat* phi*^T] theta = sum phi-hat* y*``.
   Stop at relative change < ``tol`` (1e-7).
3. Covariance ``P* = sigma2 [sum phi-hat* phi-hat*^T]^-1`` with sigma2 the variance of the
   response error ``y - x-hat`` (deterministic simulation of the final model).

Initial conditions. The prefilter is started from rest, so the first samples of each record
leave a transient of the filter's n states in the prefiltered equation (with a pole at 0.999
it decays over ~1000 samples and biases the estimate when the record starts away from 0). With
``estimate_ic=True`` (default) the n free-response modes of 1/A-hat are added as nuisance
regressors per experiment, which removes that transient exactly. Several experiments are
stacked row-wise, each filtered on its own.

Statistics (:class:`SrivResult`): R_T^2 = 1 - var(y - x-hat)/var(y) over all experiments,
x-hat simulated with least-squares initial outputs (:meth:`TransferFunction.simulate_data`);
YIC = ln(sigma2/sigma_y^2) + ln(NEVN), NEVN = mean_i(P*_ii / theta_i^2);
AIC = ln(sigma2) + 2 p / N (CAPTAIN's per-sample form).

This module knows nothing of ROS.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.signal import lfilter

from .tf import ModelError, TransferFunction

FloatArray = NDArray[np.float64]

#: Roots of the prefilter / auxiliary-model denominator are kept inside this radius.
PREFILTER_RADIUS = 0.999


class DataError(ValueError):
    """Identification data are unusable (too short, NaN, constant input, mismatched lengths)."""


@dataclass(frozen=True)
class Experiment:
    """One record of input u and output y (same length, equally sampled)."""

    u: FloatArray
    y: FloatArray


@dataclass(frozen=True)
class SrivResult:
    """An SRIV estimate and its statistics."""

    model: TransferFunction
    se: FloatArray  # standard errors of [a1..an, b1..bm]
    covariance: FloatArray  # P*
    sigma2: float  # response-error variance
    rt2: float  # R_T^2 (simulation)
    yic: float
    aic: float
    iterations: int
    converged: bool
    n_samples: int
    method: str = "sriv"
    history: list[FloatArray] = field(default_factory=list, repr=False)

    @property
    def structure(self) -> tuple[int, int, int]:
        """The triad ``(n, m, d)``."""
        return self.model.structure

    @property
    def a_se(self) -> list[float]:
        """Standard errors of a1..an."""
        return [float(v) for v in self.se[: self.model.n]]

    @property
    def b_se(self) -> list[float]:
        """Standard errors of b1..bm."""
        return [float(v) for v in self.se[self.model.n :]]


def as_experiments(
    u: ArrayLike | Sequence[ArrayLike], y: ArrayLike | Sequence[ArrayLike]
) -> list[Experiment]:
    """Normalise one record or a list of records into checked :class:`Experiment` objects."""
    u_arr = u if isinstance(u, (list, tuple)) else [u]
    y_arr = y if isinstance(y, (list, tuple)) else [y]
    if len(u_arr) and np.ndim(np.asarray(u_arr[0])) == 0:  # a flat list of numbers is one record
        u_arr, y_arr = [u], [y]
    if len(u_arr) != len(y_arr):
        raise DataError(f"got {len(u_arr)} input records but {len(y_arr)} output records")
    out = []
    for i, (ui, yi) in enumerate(zip(u_arr, y_arr)):
        uu = np.asarray(ui, dtype=np.float64).ravel()
        yy = np.asarray(yi, dtype=np.float64).ravel()
        if uu.size != yy.size:
            raise DataError(f"experiment {i}: u has {uu.size} samples but y has {yy.size}")
        for name, arr in (("u", uu), ("y", yy)):
            bad = np.flatnonzero(~np.isfinite(arr))
            if bad.size:
                raise DataError(
                    f"experiment {i}: {name} is not finite at sample {int(bad[0])} ({bad.size} bad samples)"
                )
        out.append(Experiment(uu, yy))
    if not out:
        raise DataError("no data")
    return out


def check_data(exps: Sequence[Experiment], structure: Sequence[int], min_rows: int = 20) -> None:
    """Raise :class:`DataError` when the records cannot identify ``structure``."""
    n, m, d = (int(v) for v in structure)
    start = max(n, d + m - 1)
    rows = sum(max(0, e.y.size - start) for e in exps)
    if rows < max(min_rows, 3 * (n + m)):
        raise DataError(
            f"too short: {rows} usable samples for structure {[n, m, d]} "
            f"(need at least {max(min_rows, 3 * (n + m))})"
        )
    if all(np.ptp(e.u) == 0 for e in exps):
        raise DataError(f"constant input (u = {exps[0].u[0]:g} throughout): it excites no dynamics")
    if all(np.ptp(e.y) == 0 for e in exps):
        raise DataError(f"constant output (y = {exps[0].y[0]:g} throughout): nothing to identify")


def stabilise(a: ArrayLike, radius: float = PREFILTER_RADIUS) -> FloatArray:
    """Denominator ``[1, a1..an]`` with every root moved inside ``radius`` (angle kept)."""
    den = np.concatenate([[1.0], np.asarray(a, dtype=np.float64)])
    if den.size == 1:
        return den
    if den.size == 2 and abs(den[1]) <= radius:
        return den
    if den.size == 3:  # quadratic: closed-form roots (the common case, and cheap)
        disc = complex(den[1] * den[1] - 4.0 * den[2])
        sq = disc**0.5
        r1, r2 = (-den[1] + sq) / 2.0, (-den[1] - sq) / 2.0
        if max(abs(r1), abs(r2)) <= radius:
            return den
        r1 = r1 * (radius / abs(r1)) if abs(r1) > radius else r1
        r2 = r2 * (radius / abs(r2)) if abs(r2) > radius else r2
        return np.array([1.0, -(r1 + r2).real, (r1 * r2).real])
    r = np.roots(den)
    mag = np.abs(r)
    if np.all(mag <= radius):
        return den
    r = np.where(mag > radius, r * (radius / np.maximum(mag, 1e-300)), r)
    return np.real(np.poly(r))


def _regressors(y: FloatArray, u: FloatArray, n: int, m: int, d: int, start: int) -> FloatArray:
    """Rows k = start..N-1 of ``[-y_{k-1}..-y_{k-n}, u_{k-d}..u_{k-d-m+1}]``."""
    N = y.size
    cols = [-y[start - i : N - i] for i in range(1, n + 1)]
    cols += [u[start - d - j : N - d - j] for j in range(m)]
    return np.column_stack(cols) if cols else np.zeros((N - start, 0))


def _impulse(length: int) -> FloatArray:
    """Unit impulse at sample 0."""
    imp = np.zeros(length)
    imp[0] = 1.0
    return imp


def _stats(
    model: TransferFunction, exps: Sequence[Experiment], info: FloatArray, ic: str = "fit"
) -> tuple[float, float, float, float, FloatArray, FloatArray, int]:
    """sigma2, R_T^2, YIC, AIC, P*, se and sample count of a model on the records."""
    res = []
    ys = []
    for e in exps:
        with np.errstate(all="ignore"):
            try:
                xh = model.simulate_data(e.u, e.y, ic=ic)  # type: ignore[arg-type]
            except (np.linalg.LinAlgError, ValueError):
                xh = np.full(e.y.size, math.inf)
        res.append((e.y - xh)[model.start :])
        ys.append(e.y[model.start :])
    r = np.concatenate(res)
    yy = np.concatenate(ys)
    N = r.size
    if not np.all(np.isfinite(r)) or float(np.max(np.abs(r))) > 1e150:
        # The simulated model diverges (a pole well outside the unit circle).
        inf = np.full(model.theta.size, math.inf)
        return math.inf, -math.inf, math.inf, math.inf, np.diag(inf), inf, N
    sigma2 = float(np.var(r))
    var_y = float(np.var(yy))
    rt2 = 1.0 - sigma2 / var_y if var_y > 0 else math.nan
    try:
        cov = sigma2 * np.linalg.inv(info)
    except np.linalg.LinAlgError:
        cov = np.full(info.shape, math.inf)
    diag = np.asarray(np.clip(np.diag(cov), 0.0, None), dtype=np.float64)
    se = np.sqrt(diag)
    cov64: FloatArray = np.asarray(cov, dtype=np.float64)
    theta = model.theta
    with np.errstate(divide="ignore", invalid="ignore"):
        nevn = float(np.mean(diag / theta**2))
        yic = math.log(sigma2 / var_y) + math.log(nevn) if sigma2 > 0 and nevn > 0 else -math.inf
    aic = math.log(sigma2) + 2.0 * theta.size / N if sigma2 > 0 else -math.inf
    return sigma2, rt2, yic, aic, cov64, np.asarray(se, dtype=np.float64), N


def arx(
    u: ArrayLike | Sequence[ArrayLike],
    y: ArrayLike | Sequence[ArrayLike],
    structure: Sequence[int],
    sample_time: float = 0.04,
) -> SrivResult:
    """Linear least-squares ARX estimate (equation error), with the same statistics as SRIV."""
    exps = as_experiments(u, y)
    n, m, d = (int(v) for v in structure)
    _check_structure(n, m, d)
    check_data(exps, (n, m, d))
    start = max(n, d + m - 1)
    Phi = np.vstack([_regressors(e.y, e.u, n, m, d, start) for e in exps])
    Y = np.concatenate([e.y[start:] for e in exps])
    theta, *_ = np.linalg.lstsq(Phi, Y, rcond=None)
    model = TransferFunction.from_structure((n, m, d), theta, sample_time)
    sigma2, rt2, yic, aic, cov, se, N = _stats(model, exps, Phi.T @ Phi)
    # ARX's own covariance uses the equation-error variance; keep P* comparable instead.
    return SrivResult(model, se, cov, sigma2, rt2, yic, aic, 0, True, N, method="arx")


def _check_structure(n: int, m: int, d: int) -> None:
    if n < 0 or m < 1 or d < 0:
        raise ModelError(f"structure [n, m, d] needs n >= 0, m >= 1, d >= 0; got {[n, m, d]}")


def sriv(
    u: ArrayLike | Sequence[ArrayLike],
    y: ArrayLike | Sequence[ArrayLike],
    structure: Sequence[int],
    sample_time: float = 0.04,
    tol: float = 1e-7,
    max_iter: int = 30,
    radius: float = PREFILTER_RADIUS,
    estimate_ic: bool = True,
) -> SrivResult:
    """SRIV estimate of ``y = B/A u_{k-d}`` from one or several experiments.

    ``u``/``y`` are arrays (one experiment) or equal-length lists of arrays (several).
    Raises :class:`DataError` for unusable data and :class:`ModelError` for a bad structure.
    """
    exps = as_experiments(u, y)
    n, m, d = (int(v) for v in structure)
    _check_structure(n, m, d)
    check_data(exps, (n, m, d))
    start = max(n, d + m - 1)
    nth = n + m
    n_ic = n if estimate_ic else 0

    # 1. LS-ARX start.
    Phi0 = np.vstack([_regressors(e.y, e.u, n, m, d, start) for e in exps])
    Y0 = np.concatenate([e.y[start:] for e in exps])
    try:
        theta = np.linalg.solve(Phi0.T @ Phi0, Phi0.T @ Y0)
    except np.linalg.LinAlgError:
        theta = np.linalg.lstsq(Phi0, Y0, rcond=None)[0]
    history = [theta.copy()]
    converged = n == 0
    it = 0
    info = Phi0.T @ Phi0
    last_ins: FloatArray | None = None
    max_len = max(e.y.size for e in exps)
    if n == 0:
        # FIR: no denominator, so IV = LS; the ARX estimate is already unbiased.
        converged = True
    for it in range(1, max_iter + 1):  # noqa: B007 (it is reported after the loop)
        if n == 0:
            break
        den = stabilise(theta[:n], radius)
        num = np.concatenate([np.zeros(d), theta[n:]])
        rows_phi, rows_ins, rows_y = [], [], []
        n_exp = len(exps)
        g = lfilter([1.0], den, _impulse(max_len + 1)) if n_ic else None
        for ei, e in enumerate(exps):
            N = e.y.size
            ys, us = lfilter([1.0], den, np.vstack([e.y, e.u]), axis=1)
            # x-hat* = 1/A (B/A u) = B/A (u/A): zero initial states commute.
            xs = lfilter(num, den, us)
            phi = _regressors(ys, us, n, m, d, start)
            ins = _regressors(xs, us, n, m, d, start)
            if n_ic:
                assert g is not None
                blk = np.zeros((N - start, n_ic * n_exp))
                for c, i in enumerate(range(start - n, start)):
                    blk[:, ei * n_ic + c] = g[start - i : N - i]
                phi = np.hstack([phi, blk])
                ins = np.hstack([ins, blk])
            rows_phi.append(phi)
            rows_ins.append(ins)
            rows_y.append(ys[start:])
        Phi = np.vstack(rows_phi)
        Ins = np.vstack(rows_ins)
        Ys = np.concatenate(rows_y)
        try:
            sol = np.linalg.solve(Ins.T @ Phi, Ins.T @ Ys)
        except np.linalg.LinAlgError:
            sol = np.linalg.lstsq(Ins.T @ Phi, Ins.T @ Ys, rcond=None)[0]
        new = sol[:nth]
        last_ins = Ins
        change = float(np.linalg.norm(new - theta) / max(float(np.linalg.norm(theta)), 1e-300))
        theta = new
        history.append(theta.copy())
        if change < tol:
            converged = True
            break
    if last_ins is not None:
        info = last_ins.T @ last_ins
        if n_ic:
            # Information of theta with the nuisance initial-condition terms profiled out.
            # Schur complement A - B D^-1 B^T of the (theta, ic) blocks.
            blk_b = info[:nth, nth:]
            try:
                info = info[:nth, :nth] - blk_b @ np.linalg.solve(info[nth:, nth:], blk_b.T)
            except np.linalg.LinAlgError:
                info = np.linalg.pinv(np.linalg.pinv(info)[:nth, :nth])
    model = TransferFunction.from_structure((n, m, d), theta, sample_time)
    sigma2, rt2, yic, aic, cov, se, Nrows = _stats(model, exps, info)
    return SrivResult(model, se, cov, sigma2, rt2, yic, aic, it, converged, Nrows, history=history)
