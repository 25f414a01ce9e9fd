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
from scipy.linalg import lapack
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
    form: str = "deviation"
    y0: tuple[float, ...] = ()  # operating point subtracted per experiment (deg); zeros if absolute

    @property
    def structure(self) -> tuple[int, int, int]:
        """Return the triad ``(n, m, d)``."""
        return self.model.structure

    @property
    def a_se(self) -> list[float]:
        """Return the standard errors of a1..an."""
        return [float(v) for v in self.se[: self.model.n]]

    @property
    def b_se(self) -> list[float]:
        """Return the standard errors of b1..bm."""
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


FORMS = ("deviation", "absolute")


def operating_point(u: ArrayLike, y: ArrayLike) -> float:
    """Return the operating point y0 of one record: y at the first sample whose input is non-zero.

    That is the angle at which the joint was released (the gearbox brake holds a joint whose
    drive is zero; the input of sample k first acts on y_{k+d}, so y at that sample is still the
    release angle). A record whose input is never zero-free at the start but non-zero from sample
    0 gives y[0]; a record with no non-zero input gives y[0] too.
    """
    uu = np.asarray(u, dtype=np.float64).ravel()
    yy = np.asarray(y, dtype=np.float64).ravel()
    if yy.size == 0:
        raise DataError("empty record: no operating point")
    nz = np.flatnonzero(uu != 0.0)
    return float(yy[int(nz[0])] if nz.size and int(nz[0]) < yy.size else yy[0])


def to_form(exps: Sequence[Experiment], form: str) -> tuple[list[Experiment], tuple[float, ...]]:
    """Experiments in the model's form and the operating points subtracted.

    ``deviation`` (default everywhere): y - y0 per experiment, y0 = :func:`operating_point`;
    ``absolute``: unchanged (y0 = 0). Table 2's models are deviation models (docs/DBM.md).
    """
    if form not in FORMS:
        raise DataError(f"form: expected one of {list(FORMS)}, got {form!r}")
    if form == "absolute":
        return list(exps), tuple(0.0 for _ in exps)
    y0 = tuple(operating_point(e.u, e.y) for e in exps)
    return [Experiment(e.u, e.y - c) for e, c in zip(exps, y0)], y0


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


def _roots_inside(a: list[float], radius: float) -> bool:
    """Whether every root of ``z^n + a1 z^(n-1) + ... + an`` lies strictly inside ``radius``.

    Schur-Cohn (step-down) test on the polynomial scaled to the unit circle: all roots are inside
    iff every reflection coefficient has magnitude < 1. Plain floats, so much cheaper than
    ``numpy.roots`` for the small orders here; :func:`stabilise` computes roots only when some
    root has to move.
    """
    c = [v / radius ** (k + 1) for k, v in enumerate(a)]
    while c:
        k = c[-1]
        if not abs(k) < 1.0:  # also False for nan
            return False
        scale = 1.0 - k * k
        c = [(c[i] - k * c[-2 - i]) / scale for i in range(len(c) - 1)]
    return True


def stabilise(a: ArrayLike, radius: float = PREFILTER_RADIUS) -> FloatArray:
    """Denominator ``[1, a1..an]`` with every root moved inside ``radius`` (angle kept)."""
    av = np.asarray(a, dtype=np.float64).ravel()
    if av.size == 0:
        return np.ones(1)
    if av.size == 1:
        a1 = float(av[0])
        if abs(a1) <= radius:
            return np.array([1.0, a1])
    if av.size == 2:  # quadratic: closed-form roots (the common case, and cheap)
        a1, a2 = float(av[0]), float(av[1])
        disc = complex(a1 * a1 - 4.0 * a2)
        sq = disc**0.5
        r1, r2 = (-a1 + sq) / 2.0, (-a1 - sq) / 2.0
        if max(abs(r1), abs(r2)) <= radius:
            return np.array([1.0, a1, a2])
        r1 = r1 * (radius / abs(r1)) if abs(r1) > radius else r1
        r2 = r2 * (radius / abs(r2)) if abs(r2) > radius else r2
        return np.array([1.0, -(r1 + r2).real, (r1 * r2).real])
    den = np.concatenate([[1.0], av])
    if _roots_inside([float(v) for v in av], radius):
        return den
    if np.all(np.isfinite(av)) and av[-1] != 0.0:
        # numpy.roots and numpy.poly without their overhead (same LAPACK call and the same
        # convolutions, so bit-for-bit the same result): eigenvalues of the companion matrix.
        comp = np.diag(np.ones(av.size - 1), -1)
        comp[0, :] = -av
        r = np.linalg.eigvals(comp)
    else:
        r = np.roots(den)
    mag = np.abs(r)
    if np.all(mag <= radius):
        return den
    r = np.where(mag > radius, r * (radius / np.maximum(mag, 1e-300)), r)
    poly = np.ones(1, dtype=r.dtype)
    for root in r:
        poly = np.convolve(poly, np.array([1, -root], dtype=r.dtype))
    return np.asarray(poly.real, dtype=np.float64)


def _regressors(y: FloatArray, u: FloatArray, n: int, m: int, d: int, start: int) -> FloatArray:
    """Rows k = start..N-1 of ``[-y_{k-1}..-y_{k-n}, u_{k-d}..u_{k-d-m+1}]``."""
    N = y.size
    cols = [-y[start - i : N - i] for i in range(1, n + 1)]
    cols += [u[start - d - j : N - d - j] for j in range(m)]
    return np.column_stack(cols) if cols else np.zeros((N - start, 0))


def _impulse(length: int) -> FloatArray:
    """Return a unit impulse at sample 0."""
    imp = np.zeros(length)
    imp[0] = 1.0
    return imp


def _variance(x: FloatArray) -> float:
    """Compute the population variance (as ``numpy.var``), with fewer temporaries."""
    xc = x - float(x.sum()) / x.size
    return float(xc @ xc) / x.size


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
    r = res[0] if len(res) == 1 else np.concatenate(res)
    yy = ys[0] if len(ys) == 1 else np.concatenate(ys)
    N = r.size
    with np.errstate(invalid="ignore"):
        bounded = float(r.max()) <= 1e150 and float(r.min()) >= -1e150  # False for nan
    if not bounded:
        # The simulated model diverges (a pole well outside the unit circle).
        inf = np.full(model.theta.size, math.inf)
        return math.inf, -math.inf, math.inf, math.inf, np.diag(inf), inf, N
    sigma2 = _variance(r)
    var_y = _variance(yy)
    rt2 = 1.0 - sigma2 / var_y if var_y > 0 else math.nan
    try:
        cov = sigma2 * np.linalg.inv(info)
    except np.linalg.LinAlgError:
        cov = np.full(info.shape, math.inf)
    diag = np.asarray(np.maximum(np.diag(cov), 0.0), dtype=np.float64)
    se = np.sqrt(diag)
    cov64: FloatArray = np.asarray(cov, dtype=np.float64)
    theta = model.theta
    with np.errstate(divide="ignore", invalid="ignore"):
        nevn = float((diag / theta**2).sum()) / theta.size
        yic = math.log(sigma2 / var_y) + math.log(nevn) if sigma2 > 0 and nevn > 0 else -math.inf
    aic = math.log(sigma2) + 2.0 * theta.size / N if sigma2 > 0 else -math.inf
    return sigma2, rt2, yic, aic, cov64, np.asarray(se, dtype=np.float64), N


def arx(
    u: ArrayLike | Sequence[ArrayLike],
    y: ArrayLike | Sequence[ArrayLike],
    structure: Sequence[int],
    sample_time: float = 0.04,
    form: str = "deviation",
) -> SrivResult:
    """Linear least-squares ARX estimate (equation error), with the same statistics as SRIV."""
    exps, y0 = to_form(as_experiments(u, y), form)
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
    return SrivResult(model, se, cov, sigma2, rt2, yic, aic, 0, True, N, method="arx", form=form, y0=y0)


def _check_structure(n: int, m: int, d: int) -> None:
    if n < 0 or m < 1 or d < 0:
        raise ModelError(f"structure [n, m, d] needs n >= 0, m >= 1, d >= 0; got {[n, m, d]}")


def _solve_small(a: FloatArray, b: FloatArray) -> FloatArray | None:
    """Solve ``a x = b`` by LAPACK ``dgesv`` (what ``numpy.linalg.solve`` calls, without its overhead).

    Returns ``None`` for an exactly singular ``a`` (where ``numpy.linalg.solve`` raises).
    """
    _, _, x, info = lapack.dgesv(a, b)
    return np.asarray(x, dtype=np.float64) if info == 0 else None


def _lag_rows(n: int, m: int, n_ic: int, n_exp: int) -> tuple[list[int], list[int], list[int]]:
    """Row indices of the lag matrix ``Z`` used by :func:`sriv` (see there): phi, instrument, all."""
    us = list(range(2 * n + 1, 2 * n + 1 + m))
    ic = list(range(2 * n + 1 + m, 2 * n + 1 + m + n_ic * n_exp))
    phi = list(range(1, n + 1)) + us + ic
    ins = list(range(n + 1, 2 * n + 1)) + us + ic
    return phi, ins, ic


def sriv(
    u: ArrayLike | Sequence[ArrayLike],
    y: ArrayLike | Sequence[ArrayLike],
    structure: Sequence[int],
    sample_time: float = 0.04,
    tol: float = 1e-7,
    max_iter: int = 30,
    radius: float = PREFILTER_RADIUS,
    estimate_ic: bool = True,
    form: str = "deviation",
) -> SrivResult:
    """SRIV estimate of ``y = B/A u_{k-d}`` from one or several experiments.

    ``u``/``y`` are arrays (one experiment) or equal-length lists of arrays (several).
    ``form='deviation'`` (default) fits y - y0 per experiment (:func:`to_form`); ``'absolute'``
    fits the angles as they are.
    Raises :class:`DataError` for unusable data and :class:`ModelError` for a bad structure.

    Implementation (the algorithm of the module docstring, arranged for speed; a test pins it to
    the straightforward form): all experiments are filtered together, zero-padded to the longest
    record (the filters are causal, so the padding changes nothing), by two ``lfilter`` calls per
    iteration (``[y, u, impulse] / A`` and ``B/A u*``). Every regressor is a lagged copy of one of
    the filtered signals, so one lag matrix ``Z`` with rows ``[y*, -y*_{k-i}, -x*_{k-i},
    u*_{k-d-j}, initial-condition modes]`` and its Gram matrix ``Z Z^T`` give the IV normal
    equations ``[sum phi-hat* phi*^T] theta = sum phi-hat* y*`` and the information matrix
    ``sum phi-hat* phi-hat*^T`` in one product.
    """
    exps, y0 = to_form(as_experiments(u, y), form)
    n, m, d = (int(v) for v in structure)
    _check_structure(n, m, d)
    check_data(exps, (n, m, d))
    start = max(n, d + m - 1)
    nth = n + m
    n_ic = n if estimate_ic else 0
    n_exp = len(exps)
    lens = [e.y.size for e in exps]
    max_len = max(lens)
    offs = np.concatenate([[0], np.cumsum([N - start for N in lens])]).astype(int)
    total = int(offs[-1])

    # 1. LS-ARX start (Gram matrix of [y, -y_{k-i}, u_{k-d-j}]).
    Z0 = np.empty((1 + nth, total))
    for ei, e in enumerate(exps):
        N, sl = lens[ei], slice(offs[ei], offs[ei + 1])
        Z0[0, sl] = e.y[start:]
        for i in range(1, n + 1):
            np.negative(e.y[start - i : N - i], out=Z0[i, sl])
        for j in range(m):
            Z0[n + 1 + j, sl] = e.u[start - d - j : N - d - j]
    G0 = Z0 @ Z0.T
    info = G0[1:, 1:]
    theta0 = _solve_small(info, G0[1:, 0])
    if theta0 is None:
        theta0 = np.asarray(np.linalg.lstsq(Z0[1:].T, Z0[0], rcond=None)[0], dtype=np.float64)
    theta: FloatArray = theta0
    history: list[FloatArray] = [theta.copy()]
    converged = n == 0  # FIR: no denominator, so IV = LS; the ARX estimate is already unbiased.
    it = 0
    if n > 0:
        phi_rows, ins_rows, ic_rows = _lag_rows(n, m, n_ic, n_exp)
        phi_ix = np.ix_(ins_rows, phi_rows)
        ins_ix = np.ix_(ins_rows, ins_rows)
        ins_arr = np.array(ins_rows)
        # Raw signals, one row each: y and u of every experiment, then the unit impulse.
        sig = np.zeros((2 * n_exp + (1 if n_ic else 0), max_len + 1))
        for ei, e in enumerate(exps):
            sig[2 * ei, : lens[ei]] = e.y
            sig[2 * ei + 1, : lens[ei]] = e.u
        if n_ic:
            sig[-1, 0] = 1.0
        Z = np.zeros((2 * n + 1 + m + n_ic * n_exp, total))
        gram: FloatArray | None = None
        num = np.zeros(d + m)
        for it in range(1, max_iter + 1):  # noqa: B007 (it is reported after the loop)
            den = stabilise(theta[:n], radius)
            num[d:] = theta[n:]
            filt = lfilter([1.0], den, sig, axis=1)
            us_all = filt[1 : 2 * n_exp : 2]
            # x-hat* = 1/A (B/A u) = B/A (u/A): zero initial states commute.
            xs_all = lfilter(num, den, us_all, axis=1)
            g = filt[-1]
            for ei in range(n_exp):
                N, sl = lens[ei], slice(offs[ei], offs[ei + 1])
                ys, us, xs = filt[2 * ei], us_all[ei], xs_all[ei]
                Z[0, sl] = ys[start:N]
                for i in range(1, n + 1):
                    np.negative(ys[start - i : N - i], out=Z[i, sl])
                    np.negative(xs[start - i : N - i], out=Z[n + i, sl])
                for j in range(m):
                    Z[2 * n + 1 + j, sl] = us[start - d - j : N - d - j]
                for c, i in enumerate(range(start - n, start)[:n_ic]):
                    Z[ic_rows[ei * n_ic + c], sl] = g[start - i : N - i]
            gram = Z @ Z.T
            sol = _solve_small(gram[phi_ix], gram[ins_arr, 0])
            if sol is None:
                sol = np.asarray(np.linalg.lstsq(gram[phi_ix], gram[ins_arr, 0], rcond=None)[0])
            new = np.asarray(sol[:nth], dtype=np.float64)
            step = new - theta
            change = math.sqrt(float(step @ step)) / max(math.sqrt(float(theta @ theta)), 1e-300)
            theta = new  # a fresh array each iteration: history needs no copy
            history.append(theta)
            if change < tol:
                converged = True
                break
        assert gram is not None
        info = gram[ins_ix]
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
    return SrivResult(
        model, se, cov, sigma2, rt2, yic, aic, it, converged, Nrows, history=history, form=form, y0=y0
    )
