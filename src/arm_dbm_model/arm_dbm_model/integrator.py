"""Integrating joints with a gravity term: SRIV on the velocity, a pole fixed at z = 1.

A motor-driven joint integrates its motor speed: ``A(z) = (1 - z^-1) A'(z)``. With the
state-dependent input offset u_g(q) of :mod:`arm_dbm_model.opinput` the model of an angle y
reads ``A y = B u_{k-d} + c + sum_r c_r f_r(q_{k-d})`` (eq. 17 with the gravity term as an
input). Left free, A and u_g are confounded: over the band the linear part of sin(q) is q itself,
so a pole of A can trade against the sin coefficient. On the default simulated rig (seed 1,
issue 13) this made every gravity-aware shoulder candidate either diverge (complex poles of
modulus 1.95) or settle on a stable first-order "joint" with u_g = -367 sin q + 368 cos q and a
step-test speed 0.2 % of eq. 19's; the elbow got a real pole of 1.0105 (the linearised gravity
put into A).

Fixing the integrator removes the confounding: ``A' v = B u_{k-d} + c + sum_r c_r f_r(q_{k-d})``
with the velocity ``v_k = y_k - y_{k-1}``. The regressors f_r(q) are functions of the angle, which
no finite combination of lags of v reproduces, and the constant c, the B polynomial and thus
u0 = -c/B(1) and the u_g coefficients -c_r/B(1) have the same meaning as in the angle model
(the equation is the same one: A y = A' v). The search runs over n' = n - 1 (``n' = 0``:
v = B u, a pure speed gain) and :func:`integrate` turns the velocity model back into the angle
model the tools use (A = A' (1 - z^-1), the same B and d). R_T^2, YIC and the standard errors
are those of the velocity fit; the models file's ``rt2`` is the angle model's on the angle
record (:func:`angle_rt2`, the R_T^2 every other joint reports), ``rt2_velocity`` the velocity
fit's (lower for the same model: the velocity is the noisier signal), ``integrator: true``.

This module knows nothing of ROS.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .search import SearchResult, candidates, structure_search
from .sriv import SrivResult
from .tf import TransferFunction

FloatArray = NDArray[np.float64]


def integrate(model: TransferFunction) -> TransferFunction:
    """Return the angle model ``B / (A' (1 - z^-1))`` of the velocity model ``B / A'``."""
    a_vel = np.concatenate([[1.0], np.asarray(model.a, dtype=float)])
    a_ang = np.convolve(a_vel, [1.0, -1.0])
    return TransferFunction(tuple(float(v) for v in a_ang[1:]), model.b, model.delay, model.sample_time)


def integrate_result(res: SrivResult) -> SrivResult:
    """Return the velocity fit ``res`` with its model replaced by the angle model (statistics kept)."""
    return replace(res, model=integrate(res.model))


def velocity_data(u: ArrayLike, y: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """``(u_k, v_k = y_k - y_{k-1})`` for k = 1..N-1 (sample k of the result is sample k + 1 of y)."""
    uu = np.asarray(u, dtype=np.float64)
    yy = np.asarray(y, dtype=np.float64)
    return uu[1:], np.diff(yy)


def velocity_search(
    u: ArrayLike,
    y: ArrayLike,
    n_max: int = 3,
    m_range: Sequence[int] = (1, 2, 3),
    d_range: Sequence[int] = (1, 2, 3, 4, 5, 6),
    exo_for: Callable[[int], Sequence[ArrayLike] | None] | None = None,
    sample_time: float = 0.04,
    kappa: float = 0.02,
) -> SearchResult:
    """Structure search of the angle model with a pole fixed at 1 (module docstring).

    ``exo_for(d)``: the regressors f_r(q_{k-d}) aligned with the angle record (length N, as for
    :func:`arm_dbm_model.sriv.sriv` on y); they are cut to the velocity record here. The result's
    ``ranked`` and ``best`` hold the angle models (n = n' + 1); the table's parameters are the
    velocity model's. Raises :class:`arm_dbm_model.search.NoAdmissibleError` like the search.
    """
    uv, v = velocity_data(u, y)

    def exo_v(d: int) -> Sequence[ArrayLike] | None:
        if exo_for is None:
            return None
        rows = exo_for(d)
        return None if rows is None else [np.asarray(r, dtype=np.float64)[..., 1:] for r in rows]

    sr = structure_search(uv, v, candidates(range(0, n_max), m_range, d_range), sample_time=sample_time,
                          kappa=kappa, form="absolute", offset=True, exo=exo_v if exo_for else None)
    return sr


def angle_result(sr: SearchResult) -> SrivResult:
    """Return the chosen velocity fit of :func:`velocity_search` as the angle model."""
    return integrate_result(sr.best)


def angle_rt2(res: SrivResult, u: ArrayLike, y: ArrayLike, y0: float,
              exo: Sequence[ArrayLike] | None = None) -> float:
    """R_T^2 of the angle model of the velocity fit ``res`` on the angle record (docs/DESIGN.md §5).

    The model ``A (y - y0) = B u + c + sum_r c_r f_r(q)`` (A with the pole at 1, c and c_r of the
    fit, f_r(q) the measured regressors ``exo`` at the model's lag, as for :func:`sriv` on y) is
    simulated with least-squares initial outputs (:meth:`TransferFunction.simulate_data`):
    the known terms are filtered by 1/A into the output and the rest is B/A u. The same R_T^2 the
    angle fits report, so that the models file's ``rt2`` means one thing for every joint.
    """
    from scipy.signal import lfilter

    model = res.model  # the angle model (integrate_result)
    uu = np.asarray(u, dtype=np.float64)
    yy = np.asarray(y, dtype=np.float64) - float(y0)
    w = np.full(uu.size, float(res.offset[0]) if res.offset else 0.0)
    if exo is not None and res.exo_coef:
        X = np.vstack([np.atleast_2d(np.asarray(r, dtype=np.float64)) for r in exo])
        w = w + np.asarray(res.exo_coef, dtype=np.float64) @ X
    y_eff = yy - np.asarray(lfilter([1.0], np.r_[1.0, np.asarray(model.a)], w), dtype=np.float64)
    xh = model.simulate_data(uu, y_eff)
    start = max(model.n, model.delay + len(model.b) - 1)
    return float(1.0 - np.var(y_eff[start:] - xh[start:]) / np.var(yy[start:]))
