"""The paper's question with numbers: how well the FEM and the DBM predict the applied input.

Section 6 of Sayed et al. (2018) computes, for one point-to-point move, the normalized input u each
model says the joints need (FEM: eq. 18-19 on the FE torques; DBM: the inverted transfer functions
of Table 2) and compares them with the inputs really applied (Fig. 10) by eye. Here the comparison
is computed. For each joint j and each model M in {FEM, DBM}, over the samples k of the window where
both the prediction p_k = u^M_k and the applied input a_k are finite (n samples):

* error e_k = p_k - a_k;
* RMSE = sqrt(mean(e_k^2)); max error = max |e_k|; bias = mean(e_k);
* R^2 = 1 - sum(e_k^2) / sum((a_k - mean(a))^2), the coefficient of determination of the prediction
  taken as a model of the applied input (1 is perfect, 0 is no better than the applied mean,
  negative is worse); None when the applied input is constant;
* correlation = Pearson r between p and a (shape agreement regardless of offset and scale); None when
  either is constant.

The window is the planned move (the paper's 81 samples, :meth:`runio.Run.move_window`) unless told
otherwise; the same metrics over the whole recorded run are reported too. The applied input is
``Run.applied_u`` (see :data:`runio.APPLIED_U_CONVENTION`).

Tracking error (reference vs measured joint angles, degrees): RMS and max |e| per joint; end effector
(eq. 1 via :func:`arm_description.kinematics.fk_batch`): RMS and max position error (mm) and, at the
last sample of the window and at the end of the run, the position (mm) and pitch (deg) error.

Two ways to predict the input (both are reported; docs/COMPARE.md):

* **the paper's method** (section 6, "Given the path in Fig. 9 ..."; :func:`measured_predictions`):
  each model's input along the path the arm really took. The recorded ``/joint_states`` angles are
  smoothed and differentiated by a Savitzky-Golay filter (:func:`smooth_path`, window
  :data:`SG_WINDOW` samples, order :data:`SG_POLYORDER`); the FEM (eq. 13-14 and 18-19, through
  arm_fem_model's shared feedforward) is evaluated on them half a sample later (:func:`half_sample`:
  applied u[k] is held over [t_k, t_k+1)), the DBM is inverted on the smoothed angles (through
  arm_dbm_model's ``feedforward_sequence``, the same inverse the DBM node uses, knowing the whole
  path: ``anticipate=True``). Metrics: ``input_prediction_measured``;
* **plan-based feedforward** (what the FEM and DBM nodes publish): each model's input for the
  *planned* trajectory. Its error against the applied input also holds the servo's tracking error.
  Metrics: ``input_prediction``.

:func:`recompute_fem` and :func:`recompute_dbm` recompute the plan-based predictions offline from the
bag's reference with other model files, so old runs can be re-compared. This module never imports
rclpy.
"""

from __future__ import annotations

import itertools
import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from arm_description.interfaces import JOINT_NAMES, U_LIMIT
from arm_description.kinematics import fk_batch
from arm_description.params import ArmParams

from .runio import APPLIED_U_CONVENTION, Run, display_path

FloatArray = NDArray[np.float64]
FORMAT = "armlab-compare/1"
MODELS: tuple[str, ...] = ("fem", "dbm")
#: RMSEs closer than this fraction of the larger one count as a tie in the verdict.
TIE_TOLERANCE = 0.05
#: Savitzky-Golay window (samples; 0.44 s at 25 Hz) and polynomial order of the measured-path
#: smoother (:func:`smooth_path`). Why these: docs/COMPARE.md "The paper's method".
SG_WINDOW = 11
SG_POLYORDER = 3
#: DBM model kind for a run that does not say which one its DBM node used (no graph.json beside
#: the bag): the node's default (``config/dbm_feedforward.yaml`` ``model: linear``), which every
#: bag recorded before ``graph --dbm-model`` existed used.
DEFAULT_DBM_KIND = "linear"


class CompareError(ValueError):
    """The run cannot be compared as asked; the message says why and what to do."""


def _num(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def input_metrics(predicted: FloatArray, applied: FloatArray) -> dict[str, float | int | None]:
    """RMSE, max error, bias, R^2 and correlation of one joint's prediction (module docstring)."""
    p = np.asarray(predicted, dtype=np.float64)
    a = np.asarray(applied, dtype=np.float64)
    if p.shape != a.shape:
        raise CompareError(f"predicted and applied differ in shape: {p.shape} vs {a.shape}")
    ok = np.isfinite(p) & np.isfinite(a)
    n = int(ok.sum())
    out: dict[str, float | int | None] = {
        "n": n, "rmse": None, "max_abs_error": None, "bias": None, "r2": None, "correlation": None}
    if n == 0:
        return out
    p, a = p[ok], a[ok]
    e = p - a
    out["rmse"] = float(np.sqrt(np.mean(e**2)))
    out["max_abs_error"] = float(np.max(np.abs(e)))
    out["bias"] = float(np.mean(e))
    ss_tot = float(np.sum((a - a.mean()) ** 2))
    # A constant applied input (up to rounding) has no variance to explain.
    scale = max(float(np.max(np.abs(a))), 1.0)
    if ss_tot > (1e-12 * scale) ** 2 * n:
        out["r2"] = _num(1.0 - float(np.sum(e**2)) / ss_tot)
    sp, sa = float(np.std(p)), float(np.std(a))
    if n >= 2 and sp > 1e-12 * max(float(np.max(np.abs(p))), 1.0) and sa > 1e-12 * scale:
        out["correlation"] = _num(float(np.mean((p - p.mean()) * (a - a.mean())) / (sp * sa)))
    return out


def tracking_metrics(reference: FloatArray, measured: FloatArray) -> dict[str, dict[str, float | int | None]]:
    """Per joint RMS and max |measured - reference| in degrees over the finite samples."""
    out: dict[str, dict[str, float | int | None]] = {}
    for j, name in enumerate(JOINT_NAMES):
        e = np.degrees(measured[:, j] - reference[:, j])
        e = e[np.isfinite(e)]
        out[name] = {
            "n": int(e.size),
            "rms_deg": float(np.sqrt(np.mean(e**2))) if e.size else None,
            "max_abs_deg": float(np.max(np.abs(e))) if e.size else None,
        }
    return out


def end_effector_metrics(reference: FloatArray, measured: FloatArray, arm: ArmParams) -> dict[str, Any]:
    """End-effector position (mm) and pitch (deg) errors of measured vs reference (eq. 1)."""
    ok = np.all(np.isfinite(reference), axis=1) & np.all(np.isfinite(measured), axis=1)
    if not ok.any():
        return {"n": 0}
    xr, pr = fk_batch(reference[ok], arm)
    xm, pm = fk_batch(measured[ok], arm)
    dist = np.linalg.norm(xm - xr, axis=1) * 1e3
    dpitch = np.degrees(pm - pr)
    return {
        "n": int(ok.sum()),
        "rms_position_error_mm": float(np.sqrt(np.mean(dist**2))),
        "max_position_error_mm": float(np.max(dist)),
        "final_position_error_mm": float(dist[-1]),
        "final_pitch_error_deg": float(dpitch[-1]),
        "final_reference_xyz_m": [float(v) for v in xr[-1]],
        "final_measured_xyz_m": [float(v) for v in xm[-1]],
    }


# ----------------------------------------------------------------------------- predictions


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
    dt = _dt(run)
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


def physics_models_file() -> Path:
    """Return the shipped models identified from the physics sim (``config/physics_models.yaml``).

    Looked up in the installed share directory first (``share/arm_supervisor/config``), then in
    the source tree (``src/arm_supervisor/config``).
    """
    rel = Path("config") / "physics_models.yaml"
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if prefix and (Path(prefix) / "share" / "arm_supervisor" / rel).is_file():
            return Path(prefix) / "share" / "arm_supervisor" / rel
    src = Path(__file__).resolve().parent.parent / rel
    if src.is_file():
        return src
    raise CompareError("the physics-sim models file config/physics_models.yaml of arm_supervisor was not "
                       "found; pass --models FILE (or run `identify --plant physics`)")


def default_models_file(run: Run) -> Path:
    """Return the models file matching the run's plant (Table 2 for ``table2``, else the physics models)."""
    plant = run.status.get("plant", "")
    if plant == "table2" or "table2" in run.status.get("backend", ""):
        from arm_dbm_model.models_io import default_models_path

        return Path(default_models_path())
    return physics_models_file()


def run_rig(run: Run, warnings: list[str]) -> dict[str, Any] | None:
    """Return the simulated rig the run's bridge ran (``rig.yaml`` beside the bag), None if none.

    The plant of a physics-sim run is a rig that differs from the nominal arm the FEM uses
    (arm_daq_bridge.rig); the report names it with its seed and deviations. An unreadable rig
    file is a warning, not a failure of the comparison.
    """
    from arm_daq_bridge.rig import RigError, load_run_rig

    try:
        data = load_run_rig(Path(run.path))
    except RigError as exc:
        warnings.append(f"the run's rig.yaml could not be read: {exc}")
        return None
    if data is None:
        return None
    keep = ("name", "seed", "spec", "spec_digest", "deviations")
    return {k: data[k] for k in keep if k in data}


def run_folder_file(run: Run, name: str) -> dict[str, Any]:
    """Return the JSON file ``name`` of the run folder (``<run>/bag`` -> ``<run>/name``), {} if absent.

    ``graph`` writes ``graph.json`` (what ran, the DBM models file and kind) and ``summary.json``
    (the move's outcome) beside the bag. A file that is not valid JSON raises :class:`CompareError`.
    """
    path = Path(run.path).parent / name
    if not path.is_file():
        return {}
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise CompareError(f"{path}: not readable as JSON ({exc})") from None
    return data if isinstance(data, dict) else {}


def dbm_choice(run: Run, models: str | Path | None = None, kind: str | None = None) -> tuple[Path, str, str]:
    """Return the DBM models file and kind to use for ``run``: (file, kind, where they come from).

    Each is, in order: given here (the CLI's ``--models`` / ``--dbm-model``); what the run's DBM node
    used (``graph.json`` beside the bag: ``dbm_models``, ``dbm_model``; a file that no longer exists
    is skipped with a note); the plant's default (:func:`default_models_file`,
    :data:`DEFAULT_DBM_KIND`).
    """
    info = run_folder_file(run, "graph.json")
    notes = []
    if models is not None:
        path, m_note = Path(models), "given"
    else:
        rec = info.get("dbm_models")
        if isinstance(rec, str) and rec and Path(rec).is_file():
            path, m_note = Path(rec), "the run's (graph.json)"
        else:
            path, m_note = default_models_file(run), "the plant's default"
            if isinstance(rec, str) and rec:
                notes.append(f"graph.json names {display_path(rec)}, which is not here")
    if kind is not None:
        k, k_note = kind, "given"
    elif info.get("dbm_model") in ("linear", "sdp"):
        k, k_note = str(info["dbm_model"]), "the run's (graph.json)"
    else:
        k, k_note = DEFAULT_DBM_KIND, "default (the run does not say)"
    note = f"models file {display_path(path)} ({m_note}), {k} models ({k_note})"
    if notes:
        note += "; " + "; ".join(notes)
    return path, k, note


# ----------------------------------------------------------------------------- the paper's method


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
    dt = _dt(run)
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


def _dt(run: Run) -> float:
    if run.n < 2:
        return 0.04
    return float(np.median(np.diff(run.stamp_ns))) * 1e-9


# ----------------------------------------------------------------------------- the comparison


def run_label(path: Path) -> str:
    """Name a run shortly: the bag directory's name, with its parent when it is just ``bag``."""
    p = Path(path)
    return f"{p.parent.name}/{p.name}" if p.name == "bag" and p.parent.name else p.name


def _window_metrics(run: Run, pred: Predictions, sl: slice, arm: ArmParams,
                    measured: MeasuredPredictions | None = None) -> dict[str, Any]:
    applied = run.applied_u[sl]
    out: dict[str, Any] = {"samples": len(range(*sl.indices(run.n)))}
    inputs: dict[str, Any] = {}
    for model, u in (("fem", pred.fem_u), ("dbm", pred.dbm_u)):
        inputs[model] = {name: input_metrics(u[sl, j], applied[:, j]) for j, name in enumerate(JOINT_NAMES)}
    out["input_prediction"] = inputs
    out["better_model"] = _verdict(inputs)
    nan = np.full_like(run.applied_u, np.nan)
    along: dict[str, Any] = {}
    for model, u in (("fem", measured.fem_u if measured is not None else nan),
                     ("dbm", measured.dbm_u if measured is not None else nan)):
        along[model] = {name: input_metrics(u[sl, j], applied[:, j]) for j, name in enumerate(JOINT_NAMES)}
    out["input_prediction_measured"] = along
    out["better_model_measured"] = _verdict(along)
    out["tracking"] = tracking_metrics(run.ref_q[sl], run.measured_q[sl])
    out["end_effector"] = end_effector_metrics(run.ref_q[sl], run.measured_q[sl], arm)
    sat: dict[str, Any] = {}
    for label, u in (("applied", applied), ("fem", pred.fem_u[sl]), ("dbm", pred.dbm_u[sl])):
        fin = np.isfinite(u)
        sat[label] = {name: (float(np.mean(np.abs(u[fin[:, j], j]) >= U_LIMIT - 1e-9)) if fin[:, j].any()
                             else None) for j, name in enumerate(JOINT_NAMES)}
    if measured is not None:
        for label, u in (("fem_measured", measured.fem_u[sl]), ("dbm_measured", measured.dbm_u[sl])):
            sat[label] = {name: float(np.mean(np.abs(u[:, j]) >= U_LIMIT - 1e-9)) for j, name in
                          enumerate(JOINT_NAMES)}
    out["saturated_fraction"] = sat
    ranges: dict[str, Any] = {}
    series = [("applied", applied), ("fem", pred.fem_u[sl]), ("dbm", pred.dbm_u[sl])]
    if measured is not None:
        series += [("fem_measured", measured.fem_u[sl]), ("dbm_measured", measured.dbm_u[sl])]
    for label, u in series:
        ranges[label] = {}
        for j, name in enumerate(JOINT_NAMES):
            col = u[:, j][np.isfinite(u[:, j])]
            ranges[label][name] = [float(col.min()), float(col.max())] if col.size else None
    out["u_range"] = ranges
    return out


def _verdict(inputs: dict[str, Any]) -> dict[str, Any]:
    """Per joint, the model with the lower RMSE against the applied input.

    ``"tie"`` when the two RMSEs differ by at most :data:`TIE_TOLERANCE` of the larger one (a few
    per cent is within what the run-to-run spread of a simulated run moves them), None when a
    prediction is missing.
    """
    out: dict[str, Any] = {}
    for name in JOINT_NAMES:
        f, d = inputs["fem"][name]["rmse"], inputs["dbm"][name]["rmse"]
        if f is None or d is None:
            out[name] = None
        elif abs(f - d) <= TIE_TOLERANCE * max(f, d, 1e-12):
            out[name] = "tie"
        else:
            out[name] = "dbm" if d < f else "fem"
    return out


def move_outcome(summary: dict[str, Any]) -> dict[str, Any]:
    """Return the move's outcome from its summary (``summary.json``): completed, goal reached, how far.

    ``goal_missed`` is True when the move completed outside its goal tolerance (the supervisor's
    exit status 3), ``failed`` when it did not complete (exit 1). {} for an empty summary.
    """
    if not summary:
        return {}
    keys = ("completed", "failure", "within_tolerance", "goal_position_error_mm", "goal_pitch_error_deg",
            "goal_tolerance_mm", "goal_tolerance_deg", "final_joint_error_deg")
    out = {k: summary[k] for k in keys if k in summary}
    out["failed"] = summary.get("completed") is False
    out["goal_missed"] = summary.get("completed") is True and summary.get("within_tolerance") is False
    return out


def compare(run: Run, arm: ArmParams, pred: Predictions | None = None,
            measured: MeasuredPredictions | None = None, outcome: dict[str, Any] | None = None,
            measured_problem: str = "") -> dict[str, Any]:
    """Metrics of a run (the content of metrics.json); see the module docstring.

    ``measured``: the predictions along the measured path; when None they are computed with the
    run's DBM models (:func:`dbm_choice`), and if that fails the reason goes into the warnings and
    the ``input_prediction_measured`` metrics are null (``measured_problem``: the caller already
    tried and says why; then nothing is recomputed). ``outcome``: :func:`move_outcome` of the run's
    summary (default: ``summary.json`` beside the bag, if there is one).
    """
    if run.n == 0:
        raise CompareError(f"{run.path}: the run has no reference samples")
    pred = pred if pred is not None else recorded_predictions(run)
    for name, arr in (("fem_u", pred.fem_u), ("dbm_u", pred.dbm_u)):
        if arr.shape != run.ref_q.shape:
            raise CompareError(f"{name}: shape {arr.shape} does not match the run {run.ref_q.shape}")
    if not np.isfinite(run.applied_u).any():
        raise CompareError(f"{run.path}: no applied input recorded (/joint_states effort is empty)")
    warnings = list(run.warnings)
    if measured is None and not measured_problem:
        try:
            models, kind, note = dbm_choice(run)
            measured = measured_predictions(run, arm, models, kind)
            measured.details["dbm_choice"] = note
        except CompareError as exc:
            measured_problem = str(exc)
    if measured is None:
        warnings.insert(0, f"no predictions along the measured path (the paper's method): {measured_problem}")
    if outcome is None:
        outcome = move_outcome(run_folder_file(run, "summary.json"))
    window_problem = run.move_window_problem()
    if window_problem:
        warnings.insert(0, window_problem)
    move = run.move_window()
    whole = slice(0, run.n)
    cmd_diff: dict[str, float | None] = {}
    for j, name in enumerate(JOINT_NAMES):
        d = run.applied_u[:, j] - run.command_u[:, j]
        d = d[np.isfinite(d)]
        cmd_diff[name] = float(np.max(np.abs(d))) if d.size else None
    t0 = int(run.stamp_ns[move.start])
    rig = run_rig(run, warnings)
    return {
        "format": FORMAT,
        "bag": run_label(run.path),
        "joint_names": list(JOINT_NAMES),
        "units": {"u": "normalized input, -100..100", "angles": "deg", "position": "mm"},
        "applied_u_convention": APPLIED_U_CONVENTION,
        "sources": dict(pred.sources),
        "source_details": dict(pred.details),
        "sources_measured": dict(measured.sources) if measured is not None else {},
        "source_details_measured": dict(measured.details) if measured is not None else {},
        "move_outcome": dict(outcome),
        "move_window_problem": window_problem or None,
        "plant": {k: v for k, v in run.status.items() if k in ("backend", "plant", "timing")},
        "bridge": {k: v for k, v in run.status.items()
                   if k in ("torque_constant", "supply_voltage", "limit_clamps", "watchdog_misses",
                            "bad_commands", "overruns", "state", "reason")},
        "rig": rig,
        "arm": {"file": display_path(arm.source), "torque_constant": arm.torque_constant,
                "supply_voltage": arm.supply_voltage, "payload_mass": arm.payload_mass},
        "run": {
            "reference_samples": run.n,
            "namespace": str(run.metadata.get("_namespace", "/")),  # the recorded arm's (runbag)
            "topic_counts": dict(sorted(run.topic_counts.items())),
            "move_window": [int(move.start), int(move.stop)],
            "move_start_stamp_ns": t0,
            "sample_time_s": _dt(run),
            "warnings": warnings,
        },
        "applied_minus_command_max_abs": cmd_diff,
        "move": _window_metrics(run, pred, move, arm, measured),
        "whole_run": _window_metrics(run, pred, whole, arm, measured),
    }
