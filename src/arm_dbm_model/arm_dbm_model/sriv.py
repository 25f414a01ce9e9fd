"""Simplified refined instrumental variable (SRIV) estimation of discrete TF models (section 5).

Young's SRIV for ``y_k = B/A u_{k-d} + e_k`` (docs/DESIGN.md section 5), written from the algorithm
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

This is the production estimator (:func:`sriv`, :func:`arx`): every fit of ``dbm_identify`` and
:func:`arm_dbm_model.identification.identify` runs here. The data types and checks it shares
with :mod:`arm_dbm_model.sriv_reference` live in :mod:`arm_dbm_model.sriv_common` (re-exported
here); the reference is imported only as the fallback (see :func:`sriv`), never the other way round.

This module knows nothing of ROS.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .sriv_common import (
    FORMS,
    PREFILTER_RADIUS,
    DataError,
    Experiment,
    FloatArray,
    SrivResult,
    as_experiments,
    assemble_result,
    check_data,
    check_structure,
    default_offset,
    exo_matrix,
    kernel,
    operating_point,
    regressors,
    stabilise,
    to_form,
)
from .tf import BASIS_RANK_TOL, TransferFunction

#: Re-exported: the names the rest of arm_dbm_model and its users import from here.
__all__ = [
    "FORMS", "PREFILTER_RADIUS", "DataError", "Experiment", "SrivResult", "arx", "as_experiments",
    "check_data", "default_offset", "exo_matrix", "operating_point", "sriv", "stabilise", "to_form",
]


def _variance(x: FloatArray) -> float:
    """Compute the population variance (as ``numpy.var``), with fewer temporaries."""
    xc = x - float(x.sum()) / x.size
    return float(xc @ xc) / x.size


def _stats(
    model: TransferFunction,
    exps: Sequence[Experiment],
    info: FloatArray,
    ic: str = "fit",
    compiled: bool = True,
    w: FloatArray | None = None,
) -> tuple[float, float, float, float, FloatArray, FloatArray, int]:
    """sigma2, R_T^2, YIC, AIC, P*, se and sample count of a model on the records.

    The response error is ``y - x-hat`` with x-hat the deterministic simulation of ``model``
    (initial outputs fitted by least squares for ``ic='fit'``, from the data for ``'data'``)
    plus ``w/A`` (``w`` = the exogenous terms ``sum_r c_r X_r`` over the concatenated records).
    ``compiled=False`` skips the kernel (the caller knows it cannot do this case).
    """
    s = model.start
    N = sum(e.y.size - s for e in exps)
    kern = kernel() if compiled else None
    status = 2
    wv = np.zeros(0) if w is None else np.asarray(w, dtype=np.float64)
    if wv.size:
        from scipy.signal import lfilter

        den = np.concatenate([[1.0], np.asarray(model.a)])
        adj, off = [], 0
        for e in exps:
            with np.errstate(all="ignore"):
                part = lfilter([1.0], den, wv[off : off + e.y.size])
            adj.append(Experiment(e.u, e.y - part))
            off += e.y.size
        exps_sim = adj
    else:
        exps_sim = list(exps)
    if ic == "fit" and kern is not None:
        lens = np.array([e.y.size for e in exps], dtype=np.int64)
        sigma2, var_y, cov, status = kern.statistics(
            exps[0].y if len(exps) == 1 else np.concatenate([e.y for e in exps]),
            exps[0].u if len(exps) == 1 else np.concatenate([e.u for e in exps]),
            lens,
            np.array(model.a),
            np.array(model.b),
            model.delay,
            BASIS_RANK_TOL,
            np.ascontiguousarray(info, dtype=np.float64),
            wv,
        )
        bounded = status == 0
    if status == 2:  # no kernel, ic="data", or a dependent free-response basis (lstsq)
        res = []
        for e in exps_sim:
            with np.errstate(all="ignore"):
                try:
                    xh = model.simulate_data(e.u, e.y, ic=ic)  # type: ignore[arg-type]
                except (np.linalg.LinAlgError, ValueError):
                    xh = np.full(e.y.size, math.inf)
            res.append((e.y - xh)[s:])
        r = res[0] if len(res) == 1 else np.concatenate(res)
        with np.errstate(invalid="ignore"):
            bounded = float(r.max()) <= 1e150 and float(r.min()) >= -1e150  # False for nan
        sigma2, var_y, cov = math.inf, math.nan, np.full(info.shape, math.inf)
        if bounded:
            sigma2 = _variance(r)
            var_y = _variance(exps[0].y[s:] if len(exps) == 1 else np.concatenate([e.y[s:] for e in exps]))
            try:
                cov = sigma2 * np.linalg.inv(info)
            except np.linalg.LinAlgError:
                cov = np.full(info.shape, math.inf)
    return _finish_stats(model, sigma2, var_y, cov, bool(bounded), N)


def _finish_stats(
    model: TransferFunction, sigma2: float, var_y: float, cov: FloatArray, bounded: bool, N: int
) -> tuple[float, float, float, float, FloatArray, FloatArray, int]:
    """Compute the statistics of :func:`_stats` from the variances and P* (module docstring)."""
    p = len(model.a) + len(model.b)
    if not bounded:
        # The simulated model diverges (a pole well outside the unit circle).
        inf = np.full(p, math.inf)
        return math.inf, -math.inf, math.inf, math.inf, np.diag(inf), inf, N
    rt2 = 1.0 - sigma2 / var_y if var_y > 0 else math.nan
    diag = [max(float(cov[i, i]), 0.0) for i in range(p)]
    se = np.sqrt(diag)
    theta = model.a + model.b
    # numpy's semantics for a zero parameter: v/0 = inf (v > 0) or nan (v = 0)
    ratios = [v / (t * t) if t != 0.0 else (math.inf if v > 0 else math.nan) for v, t in zip(diag, theta)]
    nevn = sum(ratios) / p
    yic = math.log(sigma2 / var_y) + math.log(nevn) if sigma2 > 0 and nevn > 0 else -math.inf
    aic = math.log(sigma2) + 2.0 * p / N if sigma2 > 0 else -math.inf
    cov64 = np.asarray(cov, dtype=np.float64)
    return float(sigma2), rt2, yic, aic, cov64, np.asarray(se, dtype=np.float64), N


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
    check_structure(n, m, d)
    check_data(exps, (n, m, d))
    start = max(n, d + m - 1)
    Phi = np.vstack([regressors(e.y, e.u, n, m, d, start) for e in exps])
    Y = np.concatenate([e.y[start:] for e in exps])
    theta, *_ = np.linalg.lstsq(Phi, Y, rcond=None)
    model = TransferFunction.from_structure((n, m, d), theta, sample_time)
    sigma2, rt2, yic, aic, cov, se, N = _stats(model, exps, Phi.T @ Phi)
    # ARX's own covariance uses the equation-error variance; keep P* comparable instead.
    return SrivResult(model, se, cov, sigma2, rt2, yic, aic, 0, True, N, method="arx", form=form, y0=y0)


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
    offset: bool | None = None,
    exo: Sequence[ArrayLike] | None = None,
) -> SrivResult:
    """SRIV estimate of ``y = B/A u_{k-d}`` from one or several experiments.

    ``u``/``y`` are arrays (one experiment) or equal-length lists of arrays (several).
    ``form='deviation'`` (default) fits y - y0 per experiment (:func:`to_form`); ``'absolute'``
    fits the angles as they are.

    ``offset`` (default: on in deviation form, off in absolute form) estimates a constant c_e per
    experiment, ``A (y - y0) = B u + c_e``: the operating point as a nuisance parameter of the
    fit, for the output (y0 is one noisy sample; the offset absorbs its error) and the input
    (an input that holds the joint, e.g. against gravity: :attr:`SrivResult.u0`).
    ``exo``: further known regressors (per experiment an array ``(rows, N_e)``) with one
    coefficient each, ``A y_k = B u_{k-d} + c_e + sum_r c_r X_{r,k}`` (the state-dependent input
    offset of :mod:`arm_dbm_model.opinput`); they are prefiltered like u and are their own
    instruments.
    Raises :class:`DataError` for unusable data and :class:`ModelError` for a bad structure.

    Implementation: the iterations run in compiled loops (:mod:`arm_dbm_model.sriv_kernel`,
    one lag matrix ``Z`` per iteration whose Gram matrix holds both the IV normal equations and
    the information matrix); tests pin the result to the straightforward
    :func:`arm_dbm_model.sriv_reference.sriv_reference`. That one also runs in production, as
    the fallback: when numba is missing, and when the kernel reports an exactly singular or
    non-finite system (or n >= 3 with a prefilter root to move).
    """
    exps, y0 = to_form(as_experiments(u, y), form)
    n, m, d = (int(v) for v in structure)
    check_structure(n, m, d)
    check_data(exps, (n, m, d))
    use_offset = default_offset(form, offset)
    X = exo_matrix(exps, use_offset, exo)
    ref_args = (u, y, structure, sample_time, tol, max_iter, radius, estimate_ic, form, use_offset, exo)
    kern = kernel()
    if kern is None:
        return _sriv_by_reference(*ref_args)
    n_ic = n if estimate_ic else 0
    n_exp = len(exps)
    lens = np.array([e.y.size for e in exps], dtype=np.int64)
    ycat = exps[0].y if n_exp == 1 else np.concatenate([e.y for e in exps])
    ucat = exps[0].u if n_exp == 1 else np.concatenate([e.u for e in exps])
    theta, info, it, converged, hist, ok, sigma2, var_y, cov, status = kern.fit(
        ycat, ucat, lens, n, m, d, n_ic, float(radius), float(tol), int(max_iter), BASIS_RANK_TOL, X
    )
    if not ok:
        # An exactly singular or non-finite system (e.g. an input that is zero where the
        # regressors need it), or n >= 3 with a root to move: the reference handles those.
        return _sriv_by_reference(*ref_args)
    nab = n + m
    model = TransferFunction(tuple(theta[:n].tolist()), tuple(theta[n:nab].tolist()), d, sample_time)
    N = int(lens.sum()) - n_exp * model.start
    if status == 2:  # a dependent free-response basis: numpy's lstsq path
        w = theta[nab:] @ X if X.shape[0] else None
        sigma2, rt2, yic, aic, cov, se, N = _stats(model, exps, info, compiled=False, w=w)
    else:
        sigma2, rt2, yic, aic, cov, se, N = _finish_stats(model, sigma2, var_y, cov, status == 0, N)
    return assemble_result(model, theta, cov, se, sigma2, rt2, yic, aic, int(it), bool(converged), N,
                           [np.asarray(h[:nab]) for h in hist], form, y0, use_offset, n_exp)


def _sriv_by_reference(*args: Any) -> SrivResult:
    """Run :func:`arm_dbm_model.sriv_reference.sriv_reference` (same arguments as :func:`sriv`).

    Imported on first use (it is rarely needed, and scipy.signal costs import time).
    """
    from .sriv_reference import sriv_reference

    return sriv_reference(*args)
