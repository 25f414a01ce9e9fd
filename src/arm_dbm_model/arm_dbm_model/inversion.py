"""Model inversion: the input u that makes a DBM model follow a planned output (section 6).

All functions take a target output ``target[k]`` (degrees) for k = 0..N-1 and the histories
before it (chronological; default: the output held at ``target[0]`` with the steady input that
holds it, i.e. the arm at rest at the start). They return u[k] for k = 0..N-1; u_k acts on
y_{k+d}, so targets beyond the horizon are held at ``target[-1]``.

* :func:`invert_linear`: the exact inverse of DESIGN.md section 5,
  ``u_k = [y_{k+d} + sum_i a_i y_{k+d-i} - sum_{j>=2} b_j u_{k-j+1}] / b1`` on the planned
  trajectory. A non-minimum-phase B (a zero outside the unit circle) makes this recursion
  diverge, so it is refused (:class:`NonMinimumPhaseError`) unless ``check=False``.
* :func:`invert_sdp`: the per-step exact inverse of an SDP model (eq. 16): at each step the
  equation for y_{k+d} is a polynomial in the unknown u_k (for Table 2's slew a cubic); the real
  root inside the bounds closest to the previous input is taken; when there is none, the bound
  with the smaller residual, and the step is reported as saturated.
* :func:`bounded_inverse`: least squares over the whole horizon, ``min ||y(u) - target||^2 +
  smooth ||diff u||^2`` with ``|u| <= 100`` (``scipy.optimize.lsq_linear`` for a linear model,
  ``least_squares`` for an SDP model). Where the move needs more than the input can give it
  spreads the effort in time instead of clipping, and it copes with non-minimum-phase zeros.

This module knows nothing of ROS.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.polynomial import Polynomial as P
from numpy.typing import ArrayLike, NDArray

from .sdp import SDPModel
from .tf import ModelError, TransferFunction

FloatArray = NDArray[np.float64]
U_LIMIT = 100.0


class NonMinimumPhaseError(ModelError):
    """Exact inversion refused: B has zeros outside the unit circle."""


@dataclass(frozen=True)
class InverseResult:
    """Inputs and diagnostics of an inversion."""

    u: FloatArray
    saturated: NDArray[np.bool_]
    method: str


def _extended_target(target: ArrayLike, d: int) -> FloatArray:
    t = np.asarray(target, dtype=np.float64).ravel()
    if t.size < 1:
        raise ModelError("target: empty trajectory")
    if not np.all(np.isfinite(t)):
        bad = int(np.flatnonzero(~np.isfinite(t))[0])
        raise ModelError(f"target: not finite at sample {bad}")
    return np.concatenate([t, np.full(d, t[-1])])


def _default_hist(model: TransferFunction | SDPModel, y0: float) -> tuple[FloatArray, FloatArray]:
    """At rest at y0: output history y0, input history the steady input that holds y0."""
    s = model.start if isinstance(model, SDPModel) else max(model.start, model.n)
    lin = model.linearised() if isinstance(model, SDPModel) else model
    try:
        u_ss = lin.steady_input(y0)
    except ModelError:
        u_ss = 0.0
    if isinstance(model, SDPModel):
        u_ss = _sdp_steady_input(model, y0, u_ss)
    return np.full(max(s, 1), y0), np.full(max(s, 1), u_ss)


def _sdp_steady_input(model: SDPModel, y0: float, guess: float) -> float:
    """Constant u that holds the SDP model at y0 (solved per step like the inverse)."""
    s = model.start
    hy = np.full(s + 1, y0)
    hu = np.full(s + 1, guess)
    try:
        v, _ = _sdp_step(model, hy, hu, y0, guess, (-U_LIMIT, U_LIMIT), steady=True)
    except ModelError:
        return guess
    return v


def _hist(h: ArrayLike | None, default: FloatArray, length: int) -> FloatArray:
    arr = default if h is None else np.asarray(h, dtype=np.float64).ravel()
    out = np.full(length, arr[0] if arr.size else 0.0)
    if arr.size:
        take = arr[-length:]
        out[length - take.size :] = take
    return out


def invert_linear(
    model: TransferFunction,
    target: ArrayLike,
    y_hist: ArrayLike | None = None,
    u_hist: ArrayLike | None = None,
    check: bool = True,
) -> FloatArray:
    """Exact linear inverse (module docstring); refuses a non-minimum-phase model when ``check``."""
    if model.b[0] == 0:
        raise ModelError("b1 = 0: the model cannot be inverted at its delay (raise the delay)")
    if check and not model.is_minimum_phase():
        raise NonMinimumPhaseError(
            f"model is non-minimum-phase (zeros {np.round(model.zeros(), 4).tolist()}): the exact inverse "
            "diverges; use bounded_inverse"
        )
    n, m, d = model.structure
    N = np.asarray(target).size
    yt = _extended_target(target, d)
    dy, du = _default_hist(model, float(yt[0]))
    L = max(n, m, 1)
    yh = _hist(y_hist, dy, L)
    uh = _hist(u_hist, du, L)
    yfull = np.concatenate([yh, yt])  # index L + k is sample k
    ufull = np.concatenate([uh, np.zeros(N)])
    a = model.a
    b = model.b
    for k in range(N):
        kk = L + k
        acc = yfull[kk + d]
        for i in range(1, n + 1):
            acc += a[i - 1] * yfull[kk + d - i]
        for j in range(2, m + 1):
            acc -= b[j - 1] * ufull[kk - j + 1]
        ufull[kk] = acc / b[0]
    return ufull[L:]


def _sdp_step(
    model: SDPModel,
    yfull: FloatArray,
    ufull: FloatArray,
    kk_target: float | int,
    prev: float,
    bounds: tuple[float, float],
    steady: bool = False,
) -> tuple[float, bool]:
    """Solve one step of the SDP inverse; returns (u, saturated).

    In normal mode ``kk_target`` is the full-array index of the input u_k (y_{k+d} is the
    target). In ``steady`` mode every signal equals the constant it holds and the unknown is the
    constant input itself.
    """
    d = model.structure[2]
    v = P([0.0, 1.0])
    if steady:
        y0 = float(kk_target)

        def state_val(sig: str, lag: int) -> P | float:
            return v if sig == "u" else y0

        def yv(i: int) -> float:
            return y0

        def uv(j: int) -> P | float:
            return v
    else:
        kk = int(kk_target)
        t = kk + d  # index of the output this input first acts on

        def state_val(sig: str, lag: int) -> P | float:
            idx = t - lag
            if sig == "y":
                return float(yfull[idx])
            if idx > kk:
                raise ModelError(
                    f"SDP state u[k-{lag}] with delay {d} needs a future input: not invertible per step"
                )
            return v if idx == kk else float(ufull[idx])

        def yv(i: int) -> float:
            return float(yfull[t - i])

        def uv(j: int) -> P | float:
            idx = t - d - j
            return v if idx == kk else float(ufull[idx])

    r: P = P([float(yv(0)) if not steady else y0])
    for i, p in enumerate(model.a, 1):
        chi = state_val(p.state.signal, p.state.lag) if p.state is not None else 0.0
        r = r + p.poly()(chi) * yv(i) if isinstance(chi, P) else r + p.value(chi) * yv(i)
    for j, p in enumerate(model.b):
        chi = state_val(p.state.signal, p.state.lag) if p.state is not None else 0.0
        pv = p.poly()(chi) if isinstance(chi, P) else P([p.value(chi)])
        r = r - pv * uv(j)
    lo, hi = bounds
    roots = r.roots() if r.degree() >= 1 else np.zeros(0)
    real = [float(z.real) for z in np.atleast_1d(roots) if abs(complex(z).imag) <= 1e-9 * max(1.0, abs(z))]
    inside = [z for z in real if lo <= z <= hi]
    if inside:
        return min(inside, key=lambda z: abs(z - prev)), False
    # No admissible root: the bound (or interior stationary point) with the smallest |r|.
    cands = (
        [lo, hi]
        + [
            float(z.real)
            for z in np.atleast_1d(r.deriv().roots())
            if lo <= z.real <= hi and abs(complex(z).imag) < 1e-9
        ]
        if r.degree() >= 2
        else [lo, hi]
    )
    best = min(cands, key=lambda z: abs(r(z)))
    return best, True


def invert_sdp(
    model: SDPModel,
    target: ArrayLike,
    y_hist: ArrayLike | None = None,
    u_hist: ArrayLike | None = None,
    bounds: tuple[float, float] = (-U_LIMIT, U_LIMIT),
) -> InverseResult:
    """Per-step exact inverse of an SDP model (module docstring)."""
    _, m, d = model.structure
    if model.b[0].value(0.0) == 0 and all(c == 0 for c in model.b[0].coeffs):
        raise ModelError("b1 = 0: the SDP model cannot be inverted at its delay")
    N = np.asarray(target).size
    yt = _extended_target(target, d)
    dy, du = _default_hist(model, float(yt[0]))
    L = max(model.start, m + d, 1)
    yfull = np.concatenate([_hist(y_hist, dy, L), yt])
    ufull = np.concatenate([_hist(u_hist, du, L), np.zeros(N)])
    sat = np.zeros(N, dtype=bool)
    prev = float(ufull[L - 1])
    for k in range(N):
        val, s = _sdp_step(model, yfull, ufull, L + k, prev, bounds)
        ufull[L + k] = val
        sat[k] = s
        prev = val
    return InverseResult(ufull[L:], sat, "sdp-exact")


def bounded_inverse(
    model: TransferFunction | SDPModel,
    target: ArrayLike,
    y_hist: ArrayLike | None = None,
    u_hist: ArrayLike | None = None,
    bounds: tuple[float, float] = (-U_LIMIT, U_LIMIT),
    smooth: float = 1e-6,
    max_nfev: int = 10,
) -> InverseResult:
    """Bounded least-squares inverse over the horizon (module docstring)."""
    from scipy.linalg import toeplitz
    from scipy.optimize import least_squares, lsq_linear

    n, m, d = model.structure
    N = np.asarray(target).size
    yt = _extended_target(target, d)
    dy, du = _default_hist(model, float(yt[0]))
    L = max(model.start, n, m + d, 1)
    yh = _hist(y_hist, dy, L)
    uh = _hist(u_hist, du, L)
    lo, hi = bounds
    M = N + d
    # Rows: outputs 0..M-1; the input after the horizon is held at u_{N-1} (the arm is left at rest
    # with the last input, which for an integrator is ~0).
    hold = np.zeros((M, N))
    hold[:N, :N] = np.eye(N)
    hold[N:, N - 1] = 1.0
    D = np.diff(np.eye(N), axis=0) * math.sqrt(smooth) if N > 1 else np.zeros((0, N))
    if isinstance(model, TransferFunction):
        free = model.simulate(np.zeros(M), y_hist=yh, u_hist=uh)
        imp = np.zeros(M)
        imp[0] = 1.0
        h = model.simulate(imp)
        G = toeplitz(h, np.zeros(M)) @ hold
        A = np.vstack([G[d:], D])
        rhs = np.concatenate([yt[d:M] - free[d:], np.zeros(D.shape[0])])
        sol = lsq_linear(A, rhs, bounds=(lo, hi), method="bvls" if N <= 200 else "trf")
        u = np.asarray(sol.x, dtype=np.float64)
        method = "bounded-ls-linear"
    else:
        start = invert_sdp(model, target, yh, uh, bounds).u
        x0 = np.clip(start, lo + 1e-9, hi - 1e-9)

        def res(x: FloatArray) -> FloatArray:
            y = model.simulate(hold @ x, y_hist=yh, u_hist=uh)
            r = np.where(np.isfinite(y[d:]), y[d:] - yt[d:M], 1e6)
            return np.concatenate([r, D @ x])

        sol = least_squares(res, x0, bounds=(lo, hi), x_scale=1.0, max_nfev=max_nfev)
        u = np.asarray(sol.x, dtype=np.float64)
        method = "bounded-ls-sdp"
    sat = (u <= lo + 1e-6) | (u >= hi - 1e-6)
    return InverseResult(u, sat, method)


def simulate_inputs(
    model: TransferFunction | SDPModel,
    u: ArrayLike,
    target0: float,
    y_hist: ArrayLike | None = None,
    u_hist: ArrayLike | None = None,
) -> FloatArray:
    """Simulate ``u`` from the same default histories the inverses use (for checks)."""
    dy, du = _default_hist(model, float(target0))
    L = max(model.start, model.structure[0], model.structure[1] + model.structure[2], 1)
    return model.simulate(
        np.asarray(u, dtype=np.float64), y_hist=_hist(y_hist, dy, L), u_hist=_hist(u_hist, du, L)
    )
