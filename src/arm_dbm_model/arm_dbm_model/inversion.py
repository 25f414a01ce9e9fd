"""Model inversion: the input u that makes a DBM model follow a planned output (section 6).

All functions take a target output ``target[k]`` (degrees) for k = 0..N-1 and the histories
before it (chronological, degrees). They return u[k] for k = 0..N-1; u_k acts on y_{k+d}, so
targets beyond the horizon are held at ``target[-1]``.

``form='deviation'`` (default; docs/DBM.md "Deviation form"): the model acts on the deviation
x = y - y_op from the operating point y_op = ``target[0]`` (the plan's first sample, where the
arm is released from rest): the target is x_k = target[k] - target[0], the default histories are
x = 0, u = 0 (at rest, no holding input needed), given histories are angles and are shifted by
y_op too. ``form='absolute'``: the model acts on the angles; the default histories are the
output held at ``target[0]`` with the steady input that holds it.

* :func:`invert_linear`: the exact inverse of docs/DESIGN.md section 5,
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
from numpy.typing import ArrayLike, NDArray

# scipy is imported here, not in the functions: the dbm_feedforward node must not pay its ~1 s
# import when the first plan arrives (it would drop the references meanwhile).
from scipy.linalg import toeplitz
from scipy.optimize import least_squares, lsq_linear
from scipy.signal import lfilter, lfiltic

from .sdp import SDPModel, SDPParam
from .tf import ModelError, TransferFunction

FloatArray = NDArray[np.float64]
U_LIMIT = 100.0
FORMS = ("deviation", "absolute")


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


def _histories(
    model: TransferFunction | SDPModel,
    yt: FloatArray,
    y_hist: ArrayLike | None,
    u_hist: ArrayLike | None,
    length: int,
    form: str,
) -> tuple[FloatArray, FloatArray, FloatArray, float]:
    """(target, y history, u history, y_op) in the model's coordinates (module docstring)."""
    if form not in FORMS:
        raise ModelError(f"form: expected one of {list(FORMS)}, got {form!r}")
    if form == "deviation":
        y_op = float(yt[0])
        zero = np.zeros(1)
        yh = _hist(None if y_hist is None else np.asarray(y_hist, dtype=np.float64) - y_op, zero, length)
        return yt - y_op, yh, _hist(u_hist, zero, length), y_op
    dy, du = _default_hist(model, float(yt[0]))
    return yt, _hist(y_hist, dy, length), _hist(u_hist, du, length), 0.0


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
    form: str = "deviation",
) -> FloatArray:
    """Exact linear inverse (module docstring); refuses a non-minimum-phase model when ``check``.

    Vectorised: r_k = A(q) y_{k+d} by one convolution, then B(q) u_k = r_k by one ``lfilter``
    (O(N); the inputs before the horizon are the initial conditions).
    """
    if model.b[0] == 0:
        raise ModelError("b1 = 0: the model cannot be inverted at its delay (raise the delay)")
    if check and not model.is_minimum_phase():
        raise NonMinimumPhaseError(
            f"model is non-minimum-phase (zeros {np.round(model.zeros(), 4).tolist()}): the exact inverse "
            "diverges; use bounded_inverse"
        )
    n, m, d = model.structure
    N = np.asarray(target).size
    L = max(n, m, 1)
    yt, yh, uh, _ = _histories(model, _extended_target(target, d), y_hist, u_hist, L, form)
    yfull = np.concatenate([yh, yt])  # index L + k is sample k
    r = yfull[L + d : L + d + N].copy()
    for i in range(1, n + 1):
        r += model.a[i - 1] * yfull[L + d - i : L + d - i + N]
    b = np.asarray(model.b, dtype=np.float64)
    if m == 1:
        return np.asarray(r / b[0], dtype=np.float64)
    zi = lfiltic([1.0], b, uh[::-1][: m - 1])
    u, _ = lfilter([1.0], b, r, zi=zi)
    return np.asarray(u, dtype=np.float64)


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
    # Polynomials in the unknown v = u_k as plain coefficient lists (lowest power first): numpy's
    # Polynomial objects cost ~2 ms per step here (profiled), these ~30 us.
    V = None  # marker: "the unknown itself"
    if steady:
        y0 = float(kk_target)

        def state_val(sig: str, lag: int) -> float | None:
            return V if sig == "u" else y0

        def yv(i: int) -> float:
            return y0

        def uv(j: int) -> float | None:
            return V
    else:
        kk = int(kk_target)
        t = kk + d  # index of the output this input first acts on

        def state_val(sig: str, lag: int) -> float | None:
            idx = t - lag
            if sig == "y":
                return float(yfull[idx])
            if idx > kk:
                raise ModelError(
                    f"SDP state u[k-{lag}] with delay {d} needs a future input: not invertible per step"
                )
            return V if idx == kk else float(ufull[idx])

        def yv(i: int) -> float:
            return float(yfull[t - i])

        def uv(j: int) -> float | None:
            idx = t - d - j
            return V if idx == kk else float(ufull[idx])

    def dense(p: SDPParam) -> list[float]:
        c = [0.0] * (max(p.powers) + 1)
        for coef, pw in zip(p.coeffs, p.powers):
            c[pw] += coef
        return c

    def add(r: list[float], c: list[float], scale: float, shift: int = 0) -> None:
        if len(r) < len(c) + shift:
            r.extend([0.0] * (len(c) + shift - len(r)))
        for i, ci in enumerate(c):
            r[i + shift] += scale * ci

    r: list[float] = [float(yv(0))]
    for i, p in enumerate(model.a, 1):
        chi = state_val(p.state.signal, p.state.lag) if p.state is not None else 0.0
        add(r, dense(p) if chi is V else [p.value(chi)], yv(i))
    for j, p in enumerate(model.b):
        chi = state_val(p.state.signal, p.state.lag) if p.state is not None else 0.0
        pv = dense(p) if chi is V else [p.value(chi)]
        uj = uv(j)
        if uj is V:
            add(r, pv, -1.0, 1)
        else:
            add(r, pv, -uj)
    while len(r) > 1 and r[-1] == 0.0:
        r.pop()

    def rval(z: float) -> float:
        acc = 0.0
        for c in reversed(r):
            acc = acc * z + c
        return acc

    lo, hi = bounds
    roots = np.roots(r[::-1]) if len(r) >= 2 else np.zeros(0)
    real = [float(z.real) for z in np.atleast_1d(roots) if abs(complex(z).imag) <= 1e-9 * max(1.0, abs(z))]
    inside = [z for z in real if lo <= z <= hi]
    if inside:
        return min(inside, key=lambda z: abs(z - prev)), False
    # No admissible root: the bound (or interior stationary point) with the smallest |r|.
    cands = [lo, hi]
    if len(r) >= 3:
        der = [i * c for i, c in enumerate(r)][1:]
        cands += [
            float(z.real)
            for z in np.atleast_1d(np.roots(der[::-1]))
            if lo <= z.real <= hi and abs(complex(z).imag) < 1e-9
        ]
    best = min(cands, key=lambda z: abs(rval(z)))
    return best, True


def invert_sdp(
    model: SDPModel,
    target: ArrayLike,
    y_hist: ArrayLike | None = None,
    u_hist: ArrayLike | None = None,
    bounds: tuple[float, float] = (-U_LIMIT, U_LIMIT),
    form: str = "deviation",
) -> InverseResult:
    """Invert an SDP model exactly, step by step (see the module docstring).

    In deviation form the output states of the parameters are deviations too.
    """
    _, m, d = model.structure
    if model.b[0].value(0.0) == 0 and all(c == 0 for c in model.b[0].coeffs):
        raise ModelError("b1 = 0: the SDP model cannot be inverted at its delay")
    N = np.asarray(target).size
    L = max(model.start, m + d, 1)
    yt, yh, uh, _ = _histories(model, _extended_target(target, d), y_hist, u_hist, L, form)
    yfull = np.concatenate([yh, yt])
    ufull = np.concatenate([uh, np.zeros(N)])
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
    bounds: tuple[float, float] | tuple[ArrayLike, ArrayLike] = (-U_LIMIT, U_LIMIT),
    smooth: float = 1e-6,
    max_nfev: int = 10,
    form: str = "deviation",
    rest: int = 0,
) -> InverseResult:
    """Bounded least-squares inverse over the horizon (module docstring).

    ``bounds``: scalars, or (linear models only) per-sample arrays of length N, e.g. ±100 minus the
    input operating point that is added to the result (:mod:`arm_dbm_model.opinput`).

    ``rest``: the first ``rest`` inputs are fixed at 0 (the arm at rest there: the feedforward's
    start hold; the exact inverse gives 0 there by itself, a least-squares fit need not).

    For an SDP model ``max_nfev`` caps the residual evaluations of ``least_squares`` (each
    finite-difference Jacobian costs N + 1 simulations): the cost is ~``max_nfev`` x N simulations.
    """
    n, m, d = model.structure
    N = np.asarray(target).size
    L = max(model.start, n, m + d, 1)
    yt, yh, uh, _ = _histories(model, _extended_target(target, d), y_hist, u_hist, L, form)
    lo_in, hi_in = bounds
    per_sample = np.ndim(lo_in) > 0 or np.ndim(hi_in) > 0
    if per_sample and not isinstance(model, TransferFunction):
        raise ModelError("bounds: per-sample bounds are supported for linear models only")
    lo_v = np.broadcast_to(np.asarray(lo_in, dtype=np.float64), (N,))
    hi_v = np.broadcast_to(np.asarray(hi_in, dtype=np.float64), (N,))
    lo: float = float(np.min(lo_v))
    hi: float = float(np.max(hi_v))
    M = N + d
    # Rows: outputs 0..M-1; the input after the horizon is held at u_{N-1} (the arm is left at rest
    # with the last input, which for an integrator is ~0).
    hold = np.zeros((M, N))
    hold[:N, :N] = np.eye(N)
    hold[N:, N - 1] = 1.0
    rest = min(max(int(rest), 0), N - 1)
    hold = hold[:, rest:]  # free inputs u_rest..u_{N-1}; the first ``rest`` are 0
    Nf = N - rest
    D = np.diff(np.eye(Nf), axis=0) * math.sqrt(smooth) if Nf > 1 else np.zeros((0, Nf))
    if isinstance(model, TransferFunction):
        free = model.simulate(np.zeros(M), y_hist=yh, u_hist=uh)
        imp = np.zeros(M)
        imp[0] = 1.0
        h = model.simulate(imp)
        G = toeplitz(h, np.zeros(M)) @ hold
        A = np.vstack([G[d:], D])
        rhs = np.concatenate([yt[d:M] - free[d:], np.zeros(D.shape[0])])
        if per_sample and np.any(lo_v[rest:] >= hi_v[rest:]):
            raise ModelError("bounds: lower bound not below the upper bound at some sample")
        b_lo, b_hi = (lo_v[rest:], hi_v[rest:]) if per_sample else (lo, hi)
        sol = lsq_linear(A, rhs, bounds=(b_lo, b_hi), method="bvls" if N <= 200 else "trf")
        u = np.concatenate([np.zeros(rest), np.asarray(sol.x, dtype=np.float64)])
        method = "bounded-ls-linear"
    else:
        start = invert_sdp(model, yt[:N], yh, uh, (lo, hi), form="absolute").u  # yt, yh: model coordinates
        x0 = np.clip(start[rest:], lo + 1e-9, hi - 1e-9)

        def res(x: FloatArray) -> FloatArray:
            y = model.simulate(hold @ x, y_hist=yh, u_hist=uh)
            r = np.where(np.isfinite(y[d:]), y[d:] - yt[d:M], 1e6)
            return np.concatenate([r, D @ x])

        sol = least_squares(res, x0, bounds=(lo, hi), x_scale=1.0, max_nfev=max_nfev)
        u = np.concatenate([np.zeros(rest), np.asarray(sol.x, dtype=np.float64)])
        method = "bounded-ls-sdp"
    sat = (u <= lo_v + 1e-6) | (u >= hi_v - 1e-6)
    return InverseResult(u, sat, method)


def simulate_inputs(
    model: TransferFunction | SDPModel,
    u: ArrayLike,
    target0: float,
    y_hist: ArrayLike | None = None,
    u_hist: ArrayLike | None = None,
    form: str = "deviation",
) -> FloatArray:
    """Simulate ``u`` from the same default histories the inverses use (for checks); angles out.

    In deviation form the model runs on x from rest (x = 0, u = 0 before) and the result is
    ``target0 + x``.
    """
    L = max(model.start, model.structure[0], model.structure[1] + model.structure[2], 1)
    _, yh, uh, y_op = _histories(model, np.array([float(target0)]), y_hist, u_hist, L, form)
    return y_op + model.simulate(np.asarray(u, dtype=np.float64), y_hist=yh, u_hist=uh)
