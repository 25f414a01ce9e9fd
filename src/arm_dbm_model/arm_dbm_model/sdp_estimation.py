"""Estimation of state-dependent-parameter (SDP) models, eq. (16)-(17) of the paper, from data.

:func:`sdp_fit`, the robust alternative of docs/DESIGN.md section 5 to CAPTAIN's smoothing-based
SDP estimation (the model itself, its terms and its simulation are in :mod:`arm_dbm_model.sdp`):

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
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .sdp import SDPModel, SDPParam, SDPTermSpec, template
from .sriv import DataError, Experiment, as_experiments, check_data, to_form

FloatArray = NDArray[np.float64]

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
