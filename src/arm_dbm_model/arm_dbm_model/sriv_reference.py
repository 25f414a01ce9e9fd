"""The straightforward SRIV: the executable specification of the fast one, and its fallback.

:func:`sriv_reference` is the implementation of :func:`arm_dbm_model.sriv.sriv` as first written
(regressor matrices built column by column, one ``lfilter`` per signal and experiment, ``lstsq``
for the initial outputs of the simulation; the algorithm is described in :mod:`arm_dbm_model.sriv`,
section 5 of the paper). It is slower (see docs/DBM.md). It serves three purposes:

* production fallback: :func:`arm_dbm_model.sriv.sriv` hands it the cases its compiled kernel
  does not take (numba missing; an exactly singular or non-finite IV system, e.g. an input that
  is zero wherever the regressors need it; n >= 3 with a prefilter root to move), so its results
  can end up in a models file;
* specification: the tests pin the fast path to it;
* benchmark baseline: bench/bench_dbm.py times both.

It shares the data types and checks with the fast path through :mod:`arm_dbm_model.sriv_common`
and imports nothing from :mod:`arm_dbm_model.sriv`.

This module knows nothing of ROS.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike
from scipy.signal import lfilter

from .sriv_common import (
    PREFILTER_RADIUS,
    Experiment,
    FloatArray,
    SrivResult,
    as_experiments,
    assemble_result,
    check_data,
    check_structure,
    default_offset,
    exo_matrix,
    impulse,
    regressors,
    stabilise,
    to_form,
)
from .tf import ModelError, TransferFunction


def simulate_fit_reference(model: TransferFunction, u: FloatArray, y: FloatArray) -> FloatArray:
    """Simulate deterministically with least-squares initial outputs.

    This is the ``ic="fit"`` branch of :meth:`TransferFunction.simulate_data` as first written:
    lstsq on the N x n basis.
    """
    s = model.start
    if model.n == 0:
        return model.simulate_data(u, y)
    uu, yy = u, y
    out = yy.copy()
    with np.errstate(all="ignore"):
        num = np.concatenate([np.zeros(model.delay), np.asarray(model.b)])
        den = np.concatenate([[1.0], np.asarray(model.a)])
        N = yy.size
        imp = np.zeros(N + model.n + 1)
        imp[0] = 1.0
        both = lfilter([1.0], den, np.vstack([np.convolve(uu, num)[:N], imp[:N]]), axis=1)
        g = lfilter([1.0], den, imp)
    base = both[0]
    basis = np.column_stack([g[1 + j : 1 + j + N] for j in range(model.n)])
    if not (
        np.all(np.isfinite(basis))
        and np.all(np.isfinite(base))
        and float(np.max(np.abs(basis))) < 1e150
        and float(np.max(np.abs(base))) < 1e150
    ):
        raise ModelError(f"simulation of structure {list(model.structure)} diverges")
    coef, *_ = np.linalg.lstsq(basis[s:], yy[s:] - base[s:], rcond=None)
    out[s:] = base[s:] + basis[s:] @ coef
    return np.asarray(out, dtype=np.float64)


def _stats_reference(
    model: TransferFunction, exps: Sequence[Experiment], info: FloatArray, w: FloatArray | None = None
) -> tuple[float, float, float, float, FloatArray, FloatArray, int]:
    """sigma2, R_T^2, YIC, AIC, P*, se and sample count of a model on the records.

    ``w``: the exogenous terms over the concatenated records; x-hat gets ``w/A`` added.
    """
    res = []
    ys = []
    den = np.concatenate([[1.0], np.asarray(model.a)])
    off = 0
    for e in exps:
        with np.errstate(all="ignore"):
            extra = lfilter([1.0], den, w[off : off + e.y.size]) if w is not None else 0.0
            off += e.y.size
            try:
                xh = simulate_fit_reference(model, e.u, e.y - extra) + extra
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
    diag = diag[: theta.size]
    with np.errstate(divide="ignore", invalid="ignore"):
        nevn = float(np.mean(diag / theta**2))
        yic = math.log(sigma2 / var_y) + math.log(nevn) if sigma2 > 0 and nevn > 0 else -math.inf
    aic = math.log(sigma2) + 2.0 * theta.size / N if sigma2 > 0 else -math.inf
    return sigma2, rt2, yic, aic, cov64, np.asarray(se, dtype=np.float64), N


def sriv_reference(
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
    """Run the straightforward SRIV (same arguments and result as :func:`arm_dbm_model.sriv.sriv`)."""
    exps, y0 = to_form(as_experiments(u, y), form)
    n, m, d = (int(v) for v in structure)
    check_structure(n, m, d)
    check_data(exps, (n, m, d))
    use_offset = default_offset(form, offset)
    X = exo_matrix(exps, use_offset, exo)
    nx = X.shape[0]
    starts = np.cumsum([0] + [e.y.size for e in exps])
    Xe = [X[:, starts[i] : starts[i + 1]] for i in range(len(exps))]
    start = max(n, d + m - 1)
    nab = n + m
    nth = n + m + nx
    n_ic = n if estimate_ic else 0

    # 1. LS-ARX start.
    Phi0 = np.vstack([np.hstack([regressors(e.y, e.u, n, m, d, start), Xe[i][:, start:].T])
                      for i, e in enumerate(exps)])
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
        num = np.concatenate([np.zeros(d), theta[n:nab]])
        rows_phi, rows_ins, rows_y = [], [], []
        n_exp = len(exps)
        g = lfilter([1.0], den, impulse(max_len + 1)) if n_ic else None
        for ei, e in enumerate(exps):
            N = e.y.size
            ys, us = lfilter([1.0], den, np.vstack([e.y, e.u]), axis=1)
            # x-hat* = 1/A (B/A u) = B/A (u/A): zero initial states commute.
            xs = lfilter(num, den, us)
            if nx:
                xf = lfilter([1.0], den, Xe[ei], axis=1)
                xs = xs + lfilter([1.0], den, theta[nab:] @ xf)
            phi = regressors(ys, us, n, m, d, start)
            ins = regressors(xs, us, n, m, d, start)
            if nx:
                phi = np.hstack([phi, xf[:, start:].T])
                ins = np.hstack([ins, xf[:, start:].T])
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
        norm = max(float(np.linalg.norm(theta[:nab])), 1e-300)
        change = float(np.linalg.norm(new[:nab] - theta[:nab]) / norm)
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
    model = TransferFunction.from_structure((n, m, d), theta[:nab], sample_time)
    sigma2, rt2, yic, aic, cov, se, Nrows = _stats_reference(
        model, exps, info, theta[nab:] @ X if nx else None)
    return assemble_result(model, theta, cov, np.asarray(se), sigma2, rt2, yic, aic, it, converged, Nrows,
                           [np.asarray(h[:nab]) for h in history], form, y0, use_offset, len(exps))
