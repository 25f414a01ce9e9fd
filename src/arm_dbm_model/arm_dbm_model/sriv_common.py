"""What both SRIV implementations share: the data types, the data checks and the small helpers.

:mod:`arm_dbm_model.sriv` (the production estimator, compiled loops) and
:mod:`arm_dbm_model.sriv_reference` (the straightforward one: the executable specification the tests
pin the fast path to, and the fallback the fast path hands exactly singular or non-finite systems
to) both build on this module and import nothing from each other but ``sriv`` -> ``sriv_reference``
(the fallback). The estimator is described in :mod:`arm_dbm_model.sriv` (section 5 of the paper).

Here: :class:`Experiment` (one record) and :class:`SrivResult` (an estimate and its statistics,
R_T^2, YIC, AIC), :class:`DataError`; the deviation form (:func:`operating_point`, :func:`to_form`),
the offset and exogenous regressor rows (:func:`exo_matrix`), the data checks (:func:`check_data`,
:func:`check_structure`), the prefilter's root clipping (:func:`stabilise`), the lag regressors
(:func:`regressors`) and the assembly of a result (:func:`assemble_result`); :func:`kernel` loads
:mod:`arm_dbm_model.sriv_kernel` on first use.

This module knows nothing of ROS.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from types import ModuleType

import numpy as np
from numpy.typing import ArrayLike, NDArray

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
    #: Estimated offset c_e per experiment (``A y = B u + c_e``), empty when not estimated.
    offset: tuple[float, ...] = ()
    #: Coefficients and standard errors of the exogenous regressors (``exo``), empty for none.
    exo_coef: tuple[float, ...] = ()
    exo_se: tuple[float, ...] = ()

    @property
    def u0(self) -> tuple[float, ...]:
        """Input operating point per experiment: ``u0_e = -c_e / B(1)`` (empty without offsets).

        With the offset the model reads ``A (y - y0) = B (u - u0)`` (plus the exogenous terms):
        u0 is the constant input that holds y at y0 (for an integrator: the input without drift).
        """
        b1 = self.model.b_at_one()
        if not self.offset or b1 == 0.0:
            return ()
        return tuple(-c / b1 for c in self.offset)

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
            if _all_finite(arr):
                continue
            bad = np.flatnonzero(~np.isfinite(arr))
            if bad.size:
                raise DataError(
                    f"experiment {i}: {name} is not finite at sample {int(bad[0])} ({bad.size} bad samples)"
                )
        out.append(Experiment(uu, yy))
    if not out:
        raise DataError("no data")
    return out


_kernel_module: ModuleType | bool | None = None


def kernel() -> ModuleType | None:
    """Return :mod:`arm_dbm_model.sriv_kernel`, or None when numba is missing.

    Imported on first use: importing numba takes ~0.4 s, which nodes that only load models
    should not pay.
    """
    global _kernel_module
    if _kernel_module is None:
        from . import sriv_kernel

        _kernel_module = sriv_kernel if sriv_kernel.available() else False
    return _kernel_module if isinstance(_kernel_module, ModuleType) else None


def _all_finite(x: FloatArray) -> bool:
    """Return whether every sample of ``x`` is finite."""
    kern = kernel()
    if kern is not None:
        return bool(kern.all_finite(x))
    return bool(np.isfinite(x).all())  # pragma: no cover - numba is a requirement


def _is_constant(x: FloatArray) -> bool:
    """Return whether every sample of ``x`` equals the first."""
    kern = kernel()
    if kern is not None:
        return bool(kern.is_constant(x))
    return bool(x.size == 0 or float(np.ptp(x)) == 0.0)  # pragma: no cover - numba is a requirement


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
    first = int(np.argmax(uu != 0.0)) if uu.size else 0  # 0 also when every input is zero
    return float(yy[first] if first < yy.size else yy[0])


def default_offset(form: str, offset: bool | None) -> bool:
    """Whether an offset is estimated: ``offset`` if given, else yes in deviation form only."""
    return (form == "deviation") if offset is None else bool(offset)


def exo_matrix(
    exps: Sequence[Experiment], offset: bool, exo: Sequence[ArrayLike] | None
) -> FloatArray:
    """Exogenous regressor rows over the concatenated records (rows x total samples).

    First one indicator row per experiment when ``offset`` (the constant c_e of that experiment),
    then the rows of ``exo`` (per experiment an array ``(rows, N_e)``, the same rows in every
    experiment, sharing one coefficient each).
    """
    lens = [e.y.size for e in exps]
    total = sum(lens)
    rows: list[FloatArray] = []
    if offset:
        off = 0
        for n_e in lens:
            r = np.zeros(total)
            r[off : off + n_e] = 1.0
            rows.append(r)
            off += n_e
    if exo is not None:
        if len(exo) != len(exps):
            raise DataError(f"exo: need one regressor block per experiment ({len(exps)}), got {len(exo)}")
        blocks = [np.atleast_2d(np.asarray(x, dtype=np.float64)) for x in exo]
        nr = blocks[0].shape[0]
        for i, (blk, n_e) in enumerate(zip(blocks, lens)):
            if blk.shape != (nr, n_e):
                raise DataError(f"exo: experiment {i} needs shape ({nr}, {n_e}), got {blk.shape}")
            if not np.all(np.isfinite(blk)):
                raise DataError(f"exo: experiment {i} has non-finite regressors")
        rows.extend(np.concatenate([blk[r] for blk in blocks]) for r in range(nr))
    return np.array(rows, dtype=np.float64).reshape(len(rows), total)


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
    if all(_is_constant(e.u) for e in exps):
        raise DataError(f"constant input (u = {exps[0].u[0]:g} throughout): it excites no dynamics")
    # The inputs that reach y_start..y_N-1 through the delay: u_{start-d-m+1} .. u_{N-1-d}.
    acting = [e.u[max(0, start - d - m + 1) : max(0, e.y.size - d)] for e in exps]
    if all(not np.any(a) for a in acting):
        raise DataError(
            f"the input never acts within the record: u is zero at every sample that reaches y "
            f"through the delay d = {d} (non-zero only in the last {d} samples of each record)"
        )
    if all(_is_constant(e.y) for e in exps):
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


def regressors(y: FloatArray, u: FloatArray, n: int, m: int, d: int, start: int) -> FloatArray:
    """Rows k = start..N-1 of ``[-y_{k-1}..-y_{k-n}, u_{k-d}..u_{k-d-m+1}]``."""
    N = y.size
    cols = [-y[start - i : N - i] for i in range(1, n + 1)]
    cols += [u[start - d - j : N - d - j] for j in range(m)]
    return np.column_stack(cols) if cols else np.zeros((N - start, 0))


def impulse(length: int) -> FloatArray:
    """Return a unit impulse at sample 0."""
    imp = np.zeros(length)
    imp[0] = 1.0
    return imp


def check_structure(n: int, m: int, d: int) -> None:
    """Raise :class:`ModelError` for a triad that is no structure (n >= 0, m >= 1, d >= 0)."""
    if n < 0 or m < 1 or d < 0:
        raise ModelError(f"structure [n, m, d] needs n >= 0, m >= 1, d >= 0; got {[n, m, d]}")


def assemble_result(
    model: TransferFunction, theta: FloatArray, cov: FloatArray, se: FloatArray, sigma2: float, rt2: float,
    yic: float, aic: float, it: int, converged: bool, N: int, hist: list[FloatArray], form: str,
    y0: tuple[float, ...], use_offset: bool, n_exp: int,
) -> SrivResult:
    """Assemble a :class:`SrivResult`, splitting ``theta`` into [a, b], offsets and exo coefficients."""
    nab = model.n + model.m
    extra = [float(v) for v in theta[nab:]]
    k = n_exp if use_offset else 0
    diag = np.diag(cov)
    extra_se = ([float(np.sqrt(max(float(v), 0.0))) for v in diag[nab:]] if diag.size > nab
                else [math.inf] * len(extra))
    return SrivResult(
        model, np.asarray(se[:nab], dtype=np.float64), np.asarray(cov[:nab, :nab], dtype=np.float64),
        sigma2, rt2, yic, aic, it, converged, N,
        history=hist, form=form, y0=y0, offset=tuple(extra[:k]), exo_coef=tuple(extra[k:]),
        exo_se=tuple(extra_se[k:]),
    )
