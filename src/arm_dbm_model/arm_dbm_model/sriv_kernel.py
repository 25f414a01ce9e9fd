"""Compiled inner loops of the SRIV estimator (:func:`arm_dbm_model.sriv.sriv`), by numba.

The SRIV of section 5 is a fixed-point iteration on a few long signals: prefilter by 1/A-hat,
simulate the auxiliary model B-hat/A-hat, accumulate the IV normal equations, solve a system of
n + m (+ initial-condition) unknowns, repeat. In numpy every step is a separate call over the
record, and for a 2000-sample, three-parameter fit the call overheads, not the arithmetic, set
the time. Here each iteration is one pass of compiled loops (one numba call for the whole
estimate), and the deterministic simulation with least-squares initial outputs that the
statistics need (R_T^2, sigma^2) is another.

The algorithm is exactly that of :mod:`arm_dbm_model.sriv_reference` (the executable
specification; tests pin the two together):

* LS-ARX start from the Gram matrix of ``[y_k, -y_{k-i}, u_{k-d-j}]``;
* per iteration: ``den`` = A-hat with its roots moved inside ``radius`` (:func:`stabilise_den`,
  the same rule as :func:`arm_dbm_model.sriv.stabilise`); y*, u* = y/den, u/den from rest per
  experiment; x-hat* = B-hat/den u*; initial-condition modes g = impulse/den at lags
  ``start-n..start-1`` per experiment; one lag matrix ``Z`` with rows
  ``[y*, -y*_{k-i}, -x-hat*_{k-i}, u*_{k-d-j}, modes]`` and its Gram matrix ``Z Z^T``;
  IV equations ``[sum phi-hat* phi*^T] theta = sum phi-hat* y*``;
* stop when ``|theta_new - theta| / |theta| < tol``.

Numba is a required dependency (requirements.txt); if it cannot be imported :func:`available`
is False and :func:`arm_dbm_model.sriv.sriv` uses the reference implementation instead (same
results, slower). Compiled code is cached on disk next to this file (``cache=True``), so only
the first process after a change pays the compilation (a few seconds).

This module knows nothing of ROS.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
F = TypeVar("F", bound=Callable[..., Any])

try:
    import numba

    _NJIT: Callable[[F], F] | None = numba.njit(cache=True, nogil=True)  # type: ignore[assignment]
    # Only for sums of products (the Gram matrix): reassociation lets LLVM vectorise the
    # reductions (5x faster); no other fast-math flag, so inf/nan checks elsewhere stay exact.
    _NJIT_SUMS: Callable[[F], F] | None = numba.njit(  # type: ignore[assignment]
        cache=True, nogil=True, fastmath={"reassoc", "contract"}
    )
except ImportError:  # pragma: no cover - numba is in requirements.txt; see available()
    _NJIT = _NJIT_SUMS = None


def available() -> bool:
    """Return whether the compiled kernel can be used (numba imported)."""
    return _NJIT is not None


def _njit(fn: F) -> F:
    """Compile ``fn`` with numba when it is there; otherwise leave it as plain Python."""
    return _NJIT(fn) if _NJIT is not None else fn


def _njit_sums(fn: F) -> F:
    """Compile ``fn`` with reassociating sums (see :data:`_NJIT_SUMS`)."""
    return _NJIT_SUMS(fn) if _NJIT_SUMS is not None else fn


@_njit
def roots_inside(a: FloatArray, radius: float) -> bool:  # pragma: no cover - compiled
    """Whether every root of ``z^n + a1 z^(n-1) + ... + an`` lies strictly inside ``radius``.

    Schur-Cohn step-down test (as :func:`arm_dbm_model.sriv_common._roots_inside`).
    """
    c = np.empty(a.size)
    scale_r = 1.0
    for i in range(a.size):
        scale_r *= radius
        c[i] = a[i] / scale_r
    size = a.size
    tmp = np.empty(a.size)
    while size > 0:
        refl = c[size - 1]
        if not abs(refl) < 1.0:
            return False
        s = 1.0 - refl * refl
        for i in range(size - 1):
            tmp[i] = (c[i] - refl * c[size - 2 - i]) / s
        for i in range(size - 1):
            c[i] = tmp[i]
        size -= 1
    return True


@_njit
def stabilise_den(a: FloatArray, radius: float) -> tuple[FloatArray, bool]:  # pragma: no cover - compiled
    """Denominator ``[1, a1..an]`` with every root moved radially inside ``radius``, and ``ok``.

    Same rule as :func:`arm_dbm_model.sriv.stabilise`, closed form for n <= 2 (every model of the
    paper). For n >= 3 a Schur-Cohn test tells whether a root must move; if one must, the roots
    come from :func:`poly_roots` (Aberth iteration: no LAPACK, whose numba bindings add ~6 s to
    the first compilation) and ``ok`` is False only if that does not converge (the caller then
    runs the reference implementation).
    """
    n = a.size
    den = np.empty(n + 1)
    den[0] = 1.0
    for i in range(n):
        den[i + 1] = a[i]
    if n == 0:
        return den, True
    if n == 1:
        if abs(a[0]) > radius:
            den[1] = a[0] * (radius / abs(a[0]))
        return den, bool(np.isfinite(den[1]))
    if n == 2:
        a1, a2 = a[0], a[1]
        sq = np.sqrt(complex(a1 * a1 - 4.0 * a2))
        r1, r2 = (-a1 + sq) / 2.0, (-a1 - sq) / 2.0
        if max(abs(r1), abs(r2)) <= radius:
            return den, True
        if abs(r1) > radius:
            r1 = r1 * (radius / abs(r1))
        if abs(r2) > radius:
            r2 = r2 * (radius / abs(r2))
        den[1] = -(r1 + r2).real
        den[2] = (r1 * r2).real
        return den, bool(np.isfinite(den[1]) and np.isfinite(den[2]))
    if roots_inside(a, radius):
        return den, True
    r, ok = poly_roots(a)
    if not ok:
        return den, False
    poly = np.zeros(n + 1, dtype=np.complex128)
    poly[0] = 1.0
    for k in range(n):
        root = r[k]
        mag = abs(root)
        if mag > radius:
            root = root * (radius / mag)
        for i in range(k + 1, 0, -1):  # poly *= (1 - root z^-1)
            poly[i] = poly[i] - root * poly[i - 1]
    for i in range(n + 1):
        den[i] = poly[i].real
    return den, bool(np.all(np.isfinite(den)))


@_njit
def poly_roots(a: FloatArray) -> tuple[NDArray[np.complex128], bool]:  # pragma: no cover - compiled
    """Roots of ``z^n + a1 z^(n-1) + ... + an`` by the Aberth-Ehrlich iteration, and ``ok``.

    Simultaneous Newton steps with the other roots' repulsion, started on a circle of the Cauchy
    bound; stops when every step is below 1e-14 of the root's size. Cubic convergence for simple
    roots; (near-)multiple roots converge linearly, so after 500 iterations a last step below
    1e-6 still counts (roots to ~1e-6 or better, ample for a prefilter); ``ok`` is False
    otherwise or on non-finite values.
    """
    n = a.size
    c = np.empty(n + 1, dtype=np.complex128)
    c[0] = 1.0
    for i in range(n):
        c[i + 1] = a[i]
    bound = 0.0
    for i in range(n):
        bound = max(bound, abs(a[i]))
    bound = 1.0 + bound
    z = np.empty(n, dtype=np.complex128)
    for k in range(n):
        z[k] = 0.5 * bound * np.exp(1j * (2.0 * np.pi * k / n + 0.4))
    for _ in range(500):
        biggest = 0.0
        for k in range(n):
            p = c[0]
            dp = 0.0j
            for i in range(1, n + 1):  # Horner for p and p'
                dp = dp * z[k] + p
                p = p * z[k] + c[i]
            if p == 0.0:
                continue
            w = p / dp if dp != 0.0 else 1e-3 + 0.0j
            rep = 0.0j
            for j in range(n):
                if j != k:
                    rep += 1.0 / (z[k] - z[j])
            step = w / (1.0 - w * rep)
            z[k] -= step
            biggest = max(biggest, abs(step) / max(abs(z[k]), 1e-300))
        if not biggest < 1e300:  # nan or overflow
            return z, False
        if biggest < 1e-14:
            return z, True
    return z, biggest < 1e-6


@_njit
def prefilter(
    den: FloatArray,
    b: FloatArray,
    d: int,
    y: FloatArray,
    u: FloatArray,
    ys: FloatArray,
    us: FloatArray,
    xs: FloatArray,
    g: FloatArray,
) -> None:  # pragma: no cover - compiled
    """Run one SRIV prefiltering pass from rest, every output of length ``len(y)``.

    ``y* = y/den``, ``u* = u/den``, ``x* = (B z^-d / den) u*`` and the impulse response
    ``g = 1/den``.

    The four recursions share one loop, and for n = 1 and n = 2 (every model of the paper) the
    filter states live in scalars: with the states in the output arrays the compiler must assume
    the arrays alias and serialises the chains (3x slower).
    """
    na, m, N = den.size, b.size, y.size
    if na == 2:
        a1 = den[1]
        py = pu = pg = px = 0.0
        for k in range(N):
            py = y[k] - a1 * py
            pu = u[k] - a1 * pu
            pg = (1.0 if k == 0 else 0.0) - a1 * pg
            ys[k] = py
            us[k] = pu
            g[k] = pg
            acc = -a1 * px
            for j in range(min(m, k - d + 1)):
                acc += b[j] * us[k - d - j]
            px = acc
            xs[k] = acc
        return
    if na == 3:
        a1, a2 = den[1], den[2]
        py1 = py2 = pu1 = pu2 = pg1 = pg2 = px1 = px2 = 0.0
        for k in range(N):
            vy = y[k] - a1 * py1 - a2 * py2
            vu = u[k] - a1 * pu1 - a2 * pu2
            vg = (1.0 if k == 0 else 0.0) - a1 * pg1 - a2 * pg2
            ys[k] = vy
            us[k] = vu
            g[k] = vg
            py2, py1, pu2, pu1, pg2, pg1 = py1, vy, pu1, vu, pg1, vg
            acc = -a1 * px1 - a2 * px2
            for j in range(min(m, k - d + 1)):
                acc += b[j] * us[k - d - j]
            px2, px1 = px1, acc
            xs[k] = acc
        return
    for k in range(N):
        acc_y = y[k]
        acc_u = u[k]
        acc_g = 1.0 if k == 0 else 0.0
        for i in range(1, min(na, k + 1)):
            c = den[i]
            acc_y -= c * ys[k - i]
            acc_u -= c * us[k - i]
            acc_g -= c * g[k - i]
        ys[k] = acc_y
        us[k] = acc_u
        g[k] = acc_g
        acc_x = 0.0
        for j in range(min(m, k - d + 1)):
            acc_x += b[j] * us[k - d - j]
        for i in range(1, min(na, k + 1)):
            acc_x -= den[i] * xs[k - i]
        xs[k] = acc_x


@_njit
def forced(
    den: FloatArray, b: FloatArray, d: int, x: FloatArray, out: FloatArray
) -> None:  # pragma: no cover - compiled
    """``out = (B z^-d / den) x`` from rest; ``x`` shorter than ``out`` is zero-padded.

    Scalar filter states for n = 1 and n = 2, as in :func:`prefilter`.
    """
    na, m, N, nx = den.size, b.size, out.size, x.size
    if na <= 3:
        a1 = den[1] if na > 1 else 0.0
        a2 = den[2] if na > 2 else 0.0
        p1 = p2 = 0.0
        for k in range(N):
            acc = -a1 * p1 - a2 * p2
            for j in range(max(0, k - d - nx + 1), min(m, k - d + 1)):
                acc += b[j] * x[k - d - j]
            p2, p1 = p1, acc
            out[k] = acc
        return
    for k in range(N):
        acc = 0.0
        for j in range(max(0, k - d - nx + 1), min(m, k - d + 1)):
            acc += b[j] * x[k - d - j]
        for i in range(1, min(na, k + 1)):
            acc -= den[i] * out[k - i]
        out[k] = acc


@_njit_sums
def gram(Z: FloatArray, G: FloatArray) -> None:  # pragma: no cover - compiled
    """``G = Z Z^T`` (symmetric; sums reassociated for vectorisation)."""
    D, T = Z.shape
    for a in range(D):
        for b in range(a, D):
            acc = 0.0
            for k in range(T):
                acc += Z[a, k] * Z[b, k]
            G[a, b] = acc
            G[b, a] = acc


@_njit
def _solve(a: FloatArray, b: FloatArray) -> tuple[FloatArray, bool]:  # pragma: no cover - compiled
    """Solve the small system ``a x = b`` by Gaussian elimination with partial pivoting.

    Returns ``(x, ok)``; ``ok`` is False for an exactly singular or non-finite system (the caller
    then uses the reference implementation, which falls back to least squares).
    """
    n = b.size
    m = a.copy()
    x = b.copy()
    for c in range(n):
        p = c
        best = abs(m[c, c])
        for r in range(c + 1, n):
            if abs(m[r, c]) > best:
                best, p = abs(m[r, c]), r
        if not best > 0.0:  # also catches nan
            return x, False
        if p != c:
            for k in range(n):
                m[c, k], m[p, k] = m[p, k], m[c, k]
            x[c], x[p] = x[p], x[c]
        for r in range(c + 1, n):
            f = m[r, c] / m[c, c]
            if f != 0.0:
                for k in range(c, n):
                    m[r, k] -= f * m[c, k]
                x[r] -= f * x[c]
    for c in range(n - 1, -1, -1):
        acc = x[c]
        for k in range(c + 1, n):
            acc -= m[c, k] * x[k]
        x[c] = acc / m[c, c]
    for c in range(n):
        if not np.isfinite(x[c]):
            return x, False
    return x, True


@_njit
def iterate(
    y: FloatArray,
    u: FloatArray,
    lens: IntArray,
    n: int,
    m: int,
    d: int,
    n_ic: int,
    radius: float,
    tol: float,
    max_iter: int,
    X: FloatArray,
) -> tuple[FloatArray, FloatArray, int, bool, FloatArray, bool]:  # pragma: no cover - compiled
    """Run the SRIV iterations on concatenated records.

    ``y``/``u``: the experiments one after the other; ``lens``: their lengths. ``X`` (rows x
    total samples, 0 rows for none): exogenous regressors with coefficients c_r in
    ``A y_k = B u_{k-d} + sum_r c_r X_{r,k}`` (an operating-point offset per experiment, a
    state-dependent input offset); they are prefiltered like u, are their own instruments and
    enter the auxiliary model. Returns the estimate ``[a1..an, b1..bm, c1..]``; the information
    matrix ``sum phi-hat* phi-hat*^T`` of the last iteration with the initial-condition terms
    profiled out (Schur complement; for n = 0 the LS information); the iteration count; whether
    it converged (relative change of ``[a, b]`` below ``tol``); the history of estimates (rows);
    and ``ok``, False when a system was exactly singular or not finite (the caller then uses the
    reference implementation, which has least-squares fallbacks).
    """
    n_exp = lens.size
    start = max(n, d + m - 1)
    nx = X.shape[0]
    nab = n + m
    nth = n + m + nx
    total = 0
    max_len = 0
    for e in range(n_exp):
        total += lens[e] - start
        max_len = max(max_len, lens[e])
    history = np.empty((max_iter + 1, nth))
    # 1. LS-ARX start: Gram matrix of [y_k, -y_{k-i}, u_{k-d-j}].
    z0 = np.empty((1 + nth, total))
    col = 0
    off = 0
    for e in range(n_exp):
        L = lens[e] - start
        for k in range(L):
            z0[0, col + k] = y[off + start + k]
        for i in range(1, n + 1):
            for k in range(L):
                z0[i, col + k] = -y[off + start - i + k]
        for j in range(m):
            for k in range(L):
                z0[n + 1 + j, col + k] = u[off + start - d - j + k]
        for r in range(nx):
            for k in range(L):
                z0[n + 1 + m + r, col + k] = X[r, off + start + k]
        col += L
        off += lens[e]
    g0 = np.empty((1 + nth, 1 + nth))
    gram(z0, g0)
    theta, ok = _solve(g0[1:, 1:].copy(), g0[1:, 0].copy())
    history[0] = theta
    if n == 0 or not ok:
        return theta, g0[1:, 1:].copy(), 0, ok, history[:1].copy(), ok
    P = nth + n_ic * n_exp
    D = 2 * n + 1 + m + nx + n_ic * n_exp
    # Rows of Z: 0 y*, 1..n -y*_{k-i}, n+1..2n -x*_{k-i}, then u*_{k-d-j}, then X*, then the IC
    # modes. phi* = rows phi, instrument phi-hat* = rows ins.
    phi = np.empty(P, dtype=np.int64)
    ins = np.empty(P, dtype=np.int64)
    for i in range(n):
        phi[i] = 1 + i
        ins[i] = n + 1 + i
    for c in range(m + nx + n_ic * n_exp):
        phi[n + c] = ins[n + c] = 2 * n + 1 + c
    Z = np.zeros((D, total))
    G = np.empty((D, D))
    ys = np.empty(max_len)
    us = np.empty(max_len)
    xs = np.empty(max_len)
    g = np.empty(max_len)
    xf = np.empty((nx, max_len))
    wsum = np.empty(max_len)
    wf = np.empty(max_len)
    unit = np.ones(1)
    lhs = np.empty((P, P))
    rhs = np.empty(P)
    converged = False
    it = 0
    for it in range(1, max_iter + 1):
        den, ok = stabilise_den(theta[:n], radius)
        if not ok:
            return theta, G, it, False, history[:it].copy(), False
        b = theta[n:nab].copy()
        col = 0
        off = 0
        for e in range(n_exp):
            N = lens[e]
            L = N - start
            # x-hat* = 1/A (B/A u) = B/A (u/A): zero initial states commute.
            prefilter(den, b, d, y[off : off + N], u[off : off + N], ys[:N], us[:N], xs[:N], g[:N])
            if nx:
                # X* = X/A; the auxiliary model's share sum c_r X_r/A, prefiltered once more.
                for k in range(N):
                    wsum[k] = 0.0
                for r in range(nx):
                    forced(den, unit, 0, X[r, off : off + N], xf[r, :N])
                    c_r = theta[nab + r]
                    for k in range(N):
                        wsum[k] += c_r * xf[r, k]
                forced(den, unit, 0, wsum[:N], wf[:N])
                for k in range(N):
                    xs[k] += wf[k]
            for k in range(L):
                Z[0, col + k] = ys[start + k]
            for i in range(1, n + 1):
                for k in range(L):
                    Z[i, col + k] = -ys[start - i + k]
                    Z[n + i, col + k] = -xs[start - i + k]
            for j in range(m):
                for k in range(L):
                    Z[2 * n + 1 + j, col + k] = us[start - d - j + k]
            for r in range(nx):
                for k in range(L):
                    Z[2 * n + 1 + m + r, col + k] = xf[r, start + k]
            for c in range(n_ic):
                lag = start - n + c
                for k in range(L):
                    Z[2 * n + 1 + m + nx + e * n_ic + c, col + k] = g[start - lag + k]
            col += L
            off += N
        gram(Z, G)
        for r in range(P):
            rhs[r] = G[ins[r], 0]
            for c in range(P):
                lhs[r, c] = G[ins[r], phi[c]]
        sol, ok = _solve(lhs, rhs)
        if not ok:
            return theta, G, it, False, history[: it + 1].copy(), False
        step = 0.0
        norm = 0.0
        for i in range(nab):
            step += (sol[i] - theta[i]) ** 2
            norm += theta[i] ** 2
        theta = sol[:nth].copy()
        history[it] = theta
        if np.sqrt(step) / max(np.sqrt(norm), 1e-300) < tol:
            converged = True
            break
    info = np.empty((P, P))
    for r in range(P):
        for c in range(P):
            info[r, c] = G[ins[r], ins[c]]
    if n_ic:
        # Information of theta with the nuisance initial-condition terms profiled out:
        # Schur complement A - B D^-1 B^T of the (theta, ic) blocks.
        blk_d = info[nth:, nth:].copy()
        prof = info[:nth, :nth].copy()
        for j in range(nth):
            w, ok = _solve(blk_d, info[nth:, j].copy())
            if not ok:
                return theta, info, it, converged, history[: it + 1].copy(), False
            for i in range(nth):
                acc = 0.0
                for c in range(P - nth):
                    acc += info[i, nth + c] * w[c]
                prof[i, j] -= acc
        info = prof
    return theta, info, it, converged, history[: it + 1].copy(), True


@_njit
def response_error(
    y: FloatArray,
    u: FloatArray,
    lens: IntArray,
    a: FloatArray,
    b: FloatArray,
    d: int,
    basis_tol: float,
    wx: FloatArray,
) -> tuple[FloatArray, int]:  # pragma: no cover - compiled
    """Residuals ``y - x-hat`` (samples ``start..`` of every record, concatenated), x-hat simulated.

    x-hat is the deterministic response of ``B/A z^-d`` to u plus ``1/A`` of the exogenous
    term ``wx`` (``sum_r c_r X_r``; empty for none) with the n initial outputs chosen
    by least squares per record (``TransferFunction.simulate_data(ic="fit")``): forced response
    from rest plus the best combination of the n free responses ``g_{k+1+j}`` (g the impulse
    response of 1/A), by Gram-Schmidt with reorthogonalisation (``tf._project``). Status: 0 ok;
    1 the simulation diverges (magnitude beyond 1e150 or not finite); 2 a free-response column
    is numerically dependent on the others (relative norm below ``basis_tol``), where
    ``simulate_data`` uses ``lstsq``: the caller computes the statistics with numpy then.
    """
    n, m = a.size, b.size
    start = max(n, d + m - 1)
    total = 0
    max_len = 0
    for e in range(lens.size):
        total += lens[e] - start
        max_len = max(max_len, lens[e])
    r = np.empty(total)
    den = np.empty(n + 1)
    den[0] = 1.0
    den[1:] = a
    base = np.empty(max_len)
    extra = np.empty(max_len)
    g = np.empty(max_len + n + 1)
    q = np.empty((n, max_len))
    if n:
        forced(den, np.ones(1), 0, np.ones(1), g)  # impulse response of 1/A
        for k in range(g.size):
            if not abs(g[k]) < 1e150:
                return r, 1
    off = 0
    col = 0
    for e in range(lens.size):
        N = lens[e]
        L = N - start
        forced(den, b, d, u[off : off + N], base[:N])
        if wx.size:
            forced(den, np.ones(1), 0, wx[off : off + N], extra[:N])
            for k in range(N):
                base[k] += extra[k]
        t = r[col : col + L]
        for k in range(L):
            if not abs(base[start + k]) < 1e150:
                return r, 1
            t[k] = y[off + start + k] - base[start + k]
        for j in range(n):
            w = q[j, :L]
            w[:] = g[1 + j + start : 1 + j + N]
            norm_c = np.sqrt(_dot(w, w))
            for _ in range(2):
                for i in range(j):
                    w -= _dot(q[i, :L], w) * q[i, :L]
            norm_w = np.sqrt(_dot(w, w))
            if not (np.isfinite(norm_w) and norm_w > basis_tol * norm_c):
                return r, 2
            w /= norm_w
        for j in range(n):
            t -= _dot(q[j, :L], t) * q[j, :L]
        col += L
        off += N
    return r, 0


@_njit
def statistics(
    y: FloatArray,
    u: FloatArray,
    lens: IntArray,
    a: FloatArray,
    b: FloatArray,
    d: int,
    basis_tol: float,
    info: FloatArray,
    w: FloatArray,
) -> tuple[float, float, FloatArray, int]:  # pragma: no cover - compiled
    """Response-error variance sigma^2, output variance and ``P* = sigma^2 info^-1``, status.

    sigma^2 and var(y) are population variances over samples ``start..`` of every record (as
    ``numpy.var`` of the concatenation), the residuals from :func:`response_error`, whose status
    this returns (0 ok, 1 diverged, 2 dependent basis: not computed). A singular ``info`` gives
    an all-inf P*.
    """
    r, status = response_error(y, u, lens, a, b, d, basis_tol, w)
    p = info.shape[0]
    cov = np.full((p, p), np.inf)
    if status != 0:
        return np.inf, np.nan, cov, status
    for k in range(r.size):
        if not abs(r[k]) <= 1e150:
            return np.inf, np.nan, cov, 1
    start = max(a.size, d + b.size - 1)
    mean_r = 0.0
    mean_y = 0.0
    off = 0
    for e in range(lens.size):
        for k in range(start, lens[e]):
            mean_y += y[off + k]
        off += lens[e]
    for k in range(r.size):
        mean_r += r[k]
    mean_r /= r.size
    mean_y /= r.size
    var_r = 0.0
    var_y = 0.0
    off = 0
    for e in range(lens.size):
        for k in range(start, lens[e]):
            dy = y[off + k] - mean_y
            var_y += dy * dy
        off += lens[e]
    for k in range(r.size):
        dr = r[k] - mean_r
        var_r += dr * dr
    sigma2 = var_r / r.size
    var_y /= r.size
    unit = np.zeros(p)
    for j in range(p):
        unit[:] = 0.0
        unit[j] = 1.0
        col, solved = _solve(info, unit)
        if not solved:
            cov[:, :] = np.inf
            return sigma2, var_y, cov, 0
        cov[:, j] = sigma2 * col
    return sigma2, var_y, cov, 0


@_njit_sums
def _dot(x: FloatArray, y: FloatArray) -> float:  # pragma: no cover - compiled
    """Return the inner product (reassociated sum)."""
    acc = 0.0
    for k in range(x.size):
        acc += x[k] * y[k]
    return acc


@_njit
def fit(
    y: FloatArray,
    u: FloatArray,
    lens: IntArray,
    n: int,
    m: int,
    d: int,
    n_ic: int,
    radius: float,
    tol: float,
    max_iter: int,
    basis_tol: float,
    X: FloatArray,
) -> tuple[
    FloatArray, FloatArray, int, bool, FloatArray, bool, float, float, FloatArray, int
]:  # pragma: no cover - compiled
    """:func:`iterate` then :func:`statistics` of the estimate, in one call.

    Returns ``theta, info, iterations, converged, history, ok`` (as :func:`iterate`) and
    ``sigma2, var_y, P*, status`` (as :func:`statistics`; meaningful only when ``ok``).
    """
    theta, info, it, converged, history, ok = iterate(y, u, lens, n, m, d, n_ic, radius, tol, max_iter, X)
    if not ok:
        return theta, info, it, converged, history, False, np.inf, np.nan, info, 1
    nx = X.shape[0]
    w = np.zeros(y.size if nx else 0)
    for r in range(nx):
        c_r = theta[n + m + r]
        for k in range(y.size):
            w[k] += c_r * X[r, k]
    sigma2, var_y, cov, status = statistics(
        y, u, lens, theta[:n].copy(), theta[n : n + m].copy(), d, basis_tol, info, w
    )
    return theta, info, it, converged, history, True, sigma2, var_y, cov, status


@_njit
def all_finite(x: FloatArray) -> bool:  # pragma: no cover - compiled
    """Return whether every sample is finite (one pass, stops at the first bad one)."""
    for k in range(x.size):  # noqa: SIM110 (numba compiles loops, not generator expressions)
        if not np.isfinite(x[k]):
            return False
    return True


@_njit
def is_constant(x: FloatArray) -> bool:  # pragma: no cover - compiled
    """Return whether every sample equals the first (an empty record counts as constant)."""
    for k in range(1, x.size):  # noqa: SIM110 (numba compiles loops, not generator expressions)
        if x[k] != x[0]:
            return False
    return True


def warm_up() -> float:
    """Compile (or load from the on-disk cache) every kernel, by one small fit; return seconds.

    The first compilation takes ~20 s; ``make build`` runs this (``python -m
    arm_dbm_model.sriv_kernel``) so that the first ``dbm_identify`` does not pay it.
    """
    import time

    t0 = time.perf_counter()
    if _NJIT is None:  # pragma: no cover - numba is a requirement
        return 0.0
    rng = np.random.default_rng(0)
    u = np.sign(rng.standard_normal(200))
    y = np.cumsum(u) * 0.01 + 0.001 * rng.standard_normal(200)
    lens = np.array([200], dtype=np.int64)
    fit(y, u, lens, 2, 1, 1, 2, 0.999, 1e-7, 30, 1e-8, np.zeros((0, 200)))
    fit(y, u, lens, 2, 1, 1, 2, 0.999, 1e-7, 30, 1e-8, np.ones((1, 200)))
    all_finite(y)
    is_constant(u)
    return time.perf_counter() - t0


if __name__ == "__main__":  # pragma: no cover - run by make build
    print(f"armlab: SRIV kernels ready ({warm_up():.1f} s)")
