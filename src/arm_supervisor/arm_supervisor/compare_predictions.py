"""The model predictions a comparison checks: recorded, recomputed from the plan, or along the measured path.

Two ways to predict the input (both are reported; docs/COMPARE.md):

* **the paper's method** (section 6, "Given the path in Fig. 9 ..."; :func:`measured_predictions`):
  each model's input along the path the arm really took. The recorded ``/joint_states`` angles are
  smoothed and differentiated by a Savitzky-Golay filter (:func:`smooth_path`, window
  :data:`SG_WINDOW` samples, order :data:`SG_POLYORDER`); the FEM (eq. 13-14 and 18-19, through
  arm_fem_model's shared feedforward) is evaluated on them half a sample later (:func:`half_sample`:
  applied u[k] is held over [t_k, t_k+1)), the DBM is inverted on the smoothed angles (through
  arm_dbm_model's ``feedforward_sequence``, the same inverse the DBM node uses, knowing the whole
  path: ``anticipate=True``);
* **plan-based feedforward** (what the FEM and DBM nodes publish, :func:`recorded_predictions`):
  each model's input for the *planned* trajectory. :func:`recompute_fem` and :func:`recompute_dbm`
  recompute them offline from the bag's reference with other model files, so old runs can be
  re-compared.

This module never imports rclpy.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from arm_description.interfaces import JOINT_NAMES
from arm_description.params import ArmParams

from .compare_context import DEFAULT_DBM_KIND
from .compare_metrics import CompareError
from .runio import Run, display_path

FloatArray = NDArray[np.float64]
#: Savitzky-Golay window (samples; 0.44 s at 25 Hz) and polynomial order of the measured-path
#: smoother (:func:`smooth_path`). Why these: docs/COMPARE.md "The paper's method".
SG_WINDOW = 11
SG_POLYORDER = 3


@dataclass
class Predictions:
    """The model predictions used for a comparison and where they come from."""

    fem_u: FloatArray
    dbm_u: FloatArray
    fem_torque: FloatArray
    sources: dict[str, str] = field(default_factory=dict)
    details: dict[str, Any] = field(default_factory=dict)


def recorded_predictions(run: Run) -> Predictions:
    """Return the predictions the FEM and DBM nodes published during the run."""
    return Predictions(
        fem_u=run.fem_u, dbm_u=run.dbm_u, fem_torque=run.fem_torque,
        sources={
            "fem": "recorded (/arm/fem/feedforward)" if run.has("fem_u") else "not recorded",
            "dbm": "recorded (/arm/dbm/feedforward)" if run.has("dbm_u") else "not recorded",
        },
    )


def recompute_fem(run: Run, arm: ArmParams) -> tuple[FloatArray, FloatArray, dict[str, Any]]:
    """FEM prediction (u, T_q) for every reference sample, offline, with ``arm``'s constants.

    Uses arm_fem_model's shared feedforward (:class:`arm_fem_model.feedforward.FemFeedforward`, the
    one the FEM node runs), so the result equals what the node publishes with the same arm file,
    K_m choice, V_s and payload. Samples whose reference is not finite stay NaN.
    """
    try:
        from arm_fem_model.feedforward import FemFeedforward
    except ImportError as exc:  # pragma: no cover - the package is part of the workspace
        raise CompareError(f"arm_fem_model is not available for --recompute: {exc}") from None
    n = run.n
    u = np.full((n, len(JOINT_NAMES)), np.nan)
    tq = np.full((n, len(JOINT_NAMES)), np.nan)
    ok = np.all(np.isfinite(run.ref_q) & np.isfinite(run.ref_qd) & np.isfinite(run.ref_qdd), axis=1)
    ff = FemFeedforward(arm)
    if ok.any():
        res = ff.batch(run.ref_q[ok], run.ref_qd[ok], run.ref_qdd[ok])
        tq[ok] = res.torque_q
        u[ok] = res.u
        saturated = res.saturation_report(JOINT_NAMES)
    else:
        saturated = {name: 0 for name in JOINT_NAMES}
    details: dict[str, Any] = dict(ff.describe())
    details["arm_file"] = display_path(str(details.get("arm_file", arm.source)))
    details["saturated_samples"] = saturated
    return u, tq, details


def recompute_dbm(
    run: Run, models_file: str | Path, model: str = "linear"
) -> tuple[FloatArray, dict[str, Any]]:
    """DBM prediction for every reference sample, offline, by inverting the models of ``models_file``.

    ``model`` is ``linear`` or ``sdp`` (which part of the models file). The inversion runs on the
    reference sequence in degrees (the planned, not the measured, trajectory), through
    :func:`arm_dbm_model.feedforward.feedforward_sequence`, which reproduces the DBM node's timing.
    """
    try:
        from arm_dbm_model.feedforward import feedforward_sequence
    except ImportError as exc:  # pragma: no cover - the package is part of the workspace
        raise CompareError(f"arm_dbm_model is not available for --recompute: {exc}") from None
    ok = np.all(np.isfinite(run.ref_q), axis=1)
    if not ok.all():
        raise CompareError(f"{run.path}: {int((~ok).sum())} reference samples are not finite; the DBM "
                           "inversion needs the whole sequence")
    # The inversion runs on contiguous samples: the references are streamed ahead, so the models'
    # probe (a past sample, before activation) is separated from the run by a gap; each contiguous
    # stretch is inverted on its own, as the node inverts the plan independently of what came before.
    dt = sample_time(run)
    period = round(dt * 1e9)
    cuts = [0, *(int(i) + 1 for i in np.flatnonzero(np.diff(run.stamp_ns) != period)), run.n]
    parts: list[FloatArray] = []
    details: dict[str, Any] = {}
    try:
        for a, b in itertools.pairwise(cuts):
            u_part, details = feedforward_sequence(np.degrees(run.ref_q[a:b]), models_file, dt=dt,
                                                   model=model, joints=JOINT_NAMES)
            parts.append(np.asarray(u_part, dtype=np.float64).reshape(b - a, len(JOINT_NAMES)))
    except KeyError as exc:  # a joint or model kind the file lacks (ModelError/ModelFileError pass as is)
        raise CompareError(f"{display_path(models_file)}: {exc.args[0] if exc.args else exc}") from None
    u = np.concatenate(parts) if parts else np.zeros((0, len(JOINT_NAMES)))
    out = dict(details)
    out["models_file"] = display_path(models_file)
    return np.asarray(u, dtype=np.float64), out


def _fill_gaps(q: FloatArray) -> tuple[FloatArray, int]:
    """Columns of ``q`` with NaN samples linearly interpolated (held at the ends); (filled, count)."""
    out = np.array(q, dtype=np.float64, copy=True)
    bad = ~np.isfinite(out)
    idx = np.arange(out.shape[0])
    for j in range(out.shape[1]):
        ok = ~bad[:, j]
        if ok.sum() < 2:
            raise CompareError(f"measured angles of joint {JOINT_NAMES[j] if j < len(JOINT_NAMES) else j}: "
                               f"{int(ok.sum())} finite samples; the measured path cannot be smoothed")
        if bad[:, j].any():
            out[bad[:, j], j] = np.interp(idx[bad[:, j]], idx[ok], out[ok, j])
    return out, int(bad.any(axis=1).sum())


def smooth_path(
    q: FloatArray, dt: float, window: int = SG_WINDOW, polyorder: int = SG_POLYORDER
) -> tuple[FloatArray, FloatArray, FloatArray, int]:
    """Savitzky-Golay smoothing of measured angles: (q, q dot, q double dot, samples filled).

    ``q`` [N, J] (rad) sampled every ``dt`` s. Each column is fitted, in a sliding window of
    ``window`` samples, by a polynomial of degree ``polyorder`` in least squares
    (``scipy.signal.savgol_filter``, ``mode="interp"``: the first and last half-windows use the
    polynomial fitted to the first and last whole window), and the fit and its first two
    derivatives are taken at the window's centre. Exact for polynomials up to ``polyorder``
    (tested). NaN samples are linearly interpolated first (their count is returned). A record
    shorter than ``window`` uses the longest odd window it has (at least ``polyorder + 2``).
    """
    from scipy.signal import savgol_filter

    arr = np.asarray(q, dtype=np.float64)
    if arr.ndim != 2:
        raise CompareError(f"measured angles: expected [N, joints], got shape {arr.shape}")
    if not (math.isfinite(dt) and dt > 0):
        raise CompareError(f"sample time: must be > 0, got {dt!r}")
    if window < polyorder + 2 or window % 2 == 0:
        raise CompareError(f"Savitzky-Golay window {window}: must be odd and >= polyorder + 2 = "
                           f"{polyorder + 2}")
    n = arr.shape[0]
    w = min(window, n if n % 2 else n - 1)
    if w < polyorder + 2:
        raise CompareError(f"measured angles: {n} samples, too few for a Savitzky-Golay fit of order "
                           f"{polyorder}")
    filled, count = _fill_gaps(arr)
    out = [np.asarray(savgol_filter(filled, w, polyorder, deriv=d, delta=dt, axis=0, mode="interp"),
                      dtype=np.float64) for d in (0, 1, 2)]
    return out[0], out[1], out[2], count


def half_sample(x: FloatArray) -> FloatArray:
    """Rows at t_k + dt/2: the mean of rows k and k+1 (the last row kept).

    The applied input u[k] is held over [t_k, t_k+1) (:data:`runio.APPLIED_U_CONVENTION`); the
    state at the middle of that interval is the one it acts on, to second order in dt.
    """
    arr = np.asarray(x, dtype=np.float64)
    if arr.shape[0] < 2:
        return arr.copy()
    return np.vstack([0.5 * (arr[:-1] + arr[1:]), arr[-1:]])


@dataclass
class MeasuredPredictions:
    """Both models' inputs along the measured path (the paper's method) and the path itself."""

    fem_u: FloatArray
    dbm_u: FloatArray
    q: FloatArray  # smoothed measured angles (rad)
    qd: FloatArray  # their rate (rad/s)
    qdd: FloatArray  # their acceleration (rad/s^2)
    sources: dict[str, str] = field(default_factory=dict)
    details: dict[str, Any] = field(default_factory=dict)


def measured_predictions(
    run: Run, arm: ArmParams, models_file: str | Path, kind: str = DEFAULT_DBM_KIND,
    window: int = SG_WINDOW, polyorder: int = SG_POLYORDER,
) -> MeasuredPredictions:
    """Both models' inputs along the run's measured path (the paper's method, module docstring).

    FEM: :class:`arm_fem_model.feedforward.FemFeedforward` (the FEM node's function, ``arm``'s
    constants) on the smoothed angles, rates and accelerations at t_k + dt/2. DBM:
    :func:`arm_dbm_model.feedforward.feedforward_sequence` (the DBM node's inverse, any model type the
    models file holds) of ``models_file``'s ``kind`` models on the smoothed angles of the whole run,
    from rest at its first sample, with the whole path known (``anticipate=True``).
    """
    try:
        from arm_dbm_model.feedforward import feedforward_sequence
        from arm_fem_model.feedforward import FemFeedforward
    except ImportError as exc:  # pragma: no cover - the packages are part of the workspace
        raise CompareError(f"the model packages are not available: {exc}") from None
    dt = sample_time(run)
    q, qd, qdd, filled = smooth_path(run.measured_q, dt, window, polyorder)
    ff = FemFeedforward(arm)
    fem = ff.batch(half_sample(q), half_sample(qd), half_sample(qdd))
    try:
        dbm_u, dbm_details = feedforward_sequence(np.degrees(q), models_file, dt=dt, model=kind,
                                                  joints=JOINT_NAMES, anticipate=True)
    except (ValueError, KeyError) as exc:  # ModelError, ModelFileError; KeyError: a kind the file lacks
        msg = exc.args[0] if isinstance(exc, KeyError) and exc.args else exc
        raise CompareError(f"DBM along the measured path ({display_path(models_file)}): {msg}") from None
    w = min(window, run.n if run.n % 2 else run.n - 1)
    smoother = {"method": "savgol", "window_samples": int(w), "window_s": float(w * dt),
                "polyorder": int(polyorder), "filled_samples": filled}
    fem_details: dict[str, Any] = dict(ff.describe())
    fem_details["arm_file"] = display_path(str(fem_details.get("arm_file", arm.source)))
    fem_details["saturated_samples"] = fem.saturation_report(JOINT_NAMES)
    fem_details["evaluated_at"] = "t_k + dt/2"
    dbm_out = dict(dbm_details)
    dbm_out["models_file"] = display_path(models_file)
    return MeasuredPredictions(
        fem_u=np.asarray(fem.u, dtype=np.float64), dbm_u=np.asarray(dbm_u, dtype=np.float64),
        q=q, qd=qd, qdd=qdd,
        sources={
            "fem": f"FEM inverse dynamics + motor model on the measured path (arm file "
                   f"{display_path(arm.source)}, K_m {arm.torque_constant}, V_s {arm.supply_voltage:g} V, "
                   f"payload {arm.payload_mass:g} kg)",
            "dbm": f"inverse of the DBM on the measured path ({display_path(models_file)}, {kind} models)",
        },
        details={"smoother": smoother, "fem": fem_details, "dbm": dbm_out})


def sample_time(run: Run) -> float:
    """Return the run's sample time (s): the median interval of its reference stamps (0.04 s below two)."""
    if run.n < 2:
        return 0.04
    return float(np.median(np.diff(run.stamp_ns))) * 1e-9
