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

:func:`recompute_fem` and :func:`recompute_dbm` recompute both predictions offline from the bag's
reference with other model files, so old runs can be re-compared. This module never imports rclpy.
"""

from __future__ import annotations

import math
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
    u, details = feedforward_sequence(np.degrees(run.ref_q), models_file, dt=_dt(run), model=model,
                                      joints=JOINT_NAMES)
    out = dict(details)
    out["models_file"] = display_path(models_file)
    return np.asarray(u, dtype=np.float64), out


def _dt(run: Run) -> float:
    if run.n < 2:
        return 0.04
    return float(np.median(np.diff(run.stamp_ns))) * 1e-9


# ----------------------------------------------------------------------------- the comparison


def run_label(path: Path) -> str:
    """Name a run shortly: the bag directory's name, with its parent when it is just ``bag``."""
    p = Path(path)
    return f"{p.parent.name}/{p.name}" if p.name == "bag" and p.parent.name else p.name


def _window_metrics(run: Run, pred: Predictions, sl: slice, arm: ArmParams) -> dict[str, Any]:
    applied = run.applied_u[sl]
    out: dict[str, Any] = {"samples": len(range(*sl.indices(run.n)))}
    inputs: dict[str, Any] = {}
    for model, u in (("fem", pred.fem_u), ("dbm", pred.dbm_u)):
        inputs[model] = {name: input_metrics(u[sl, j], applied[:, j]) for j, name in enumerate(JOINT_NAMES)}
    out["input_prediction"] = inputs
    out["better_model"] = _verdict(inputs)
    out["tracking"] = tracking_metrics(run.ref_q[sl], run.measured_q[sl])
    out["end_effector"] = end_effector_metrics(run.ref_q[sl], run.measured_q[sl], arm)
    sat: dict[str, Any] = {}
    for label, u in (("applied", applied), ("fem", pred.fem_u[sl]), ("dbm", pred.dbm_u[sl])):
        fin = np.isfinite(u)
        sat[label] = {name: (float(np.mean(np.abs(u[fin[:, j], j]) >= U_LIMIT - 1e-9)) if fin[:, j].any()
                             else None) for j, name in enumerate(JOINT_NAMES)}
    out["saturated_fraction"] = sat
    ranges: dict[str, Any] = {}
    for label, u in (("applied", applied), ("fem", pred.fem_u[sl]), ("dbm", pred.dbm_u[sl])):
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


def compare(run: Run, arm: ArmParams, pred: Predictions | None = None) -> dict[str, Any]:
    """Metrics of a run (the content of metrics.json); see the module docstring."""
    if run.n == 0:
        raise CompareError(f"{run.path}: the run has no reference samples")
    pred = pred if pred is not None else recorded_predictions(run)
    for name, arr in (("fem_u", pred.fem_u), ("dbm_u", pred.dbm_u)):
        if arr.shape != run.ref_q.shape:
            raise CompareError(f"{name}: shape {arr.shape} does not match the run {run.ref_q.shape}")
    if not np.isfinite(run.applied_u).any():
        raise CompareError(f"{run.path}: no applied input recorded (/joint_states effort is empty)")
    move = run.move_window()
    whole = slice(0, run.n)
    cmd_diff: dict[str, float | None] = {}
    for j, name in enumerate(JOINT_NAMES):
        d = run.applied_u[:, j] - run.command_u[:, j]
        d = d[np.isfinite(d)]
        cmd_diff[name] = float(np.max(np.abs(d))) if d.size else None
    t0 = int(run.stamp_ns[move.start])
    return {
        "format": FORMAT,
        "bag": run_label(run.path),
        "joint_names": list(JOINT_NAMES),
        "units": {"u": "normalized input, -100..100", "angles": "deg", "position": "mm"},
        "applied_u_convention": APPLIED_U_CONVENTION,
        "sources": dict(pred.sources),
        "source_details": dict(pred.details),
        "plant": {k: v for k, v in run.status.items() if k in ("backend", "plant", "timing")},
        "bridge": {k: v for k, v in run.status.items()
                   if k in ("torque_constant", "supply_voltage", "limit_clamps", "watchdog_misses",
                            "bad_commands", "overruns", "state", "reason")},
        "arm": {"file": display_path(arm.source), "torque_constant": arm.torque_constant,
                "supply_voltage": arm.supply_voltage, "payload_mass": arm.payload_mass},
        "run": {
            "reference_samples": run.n,
            "topic_counts": dict(sorted(run.topic_counts.items())),
            "move_window": [int(move.start), int(move.stop)],
            "move_start_stamp_ns": t0,
            "sample_time_s": _dt(run),
            "warnings": list(run.warnings),
        },
        "applied_minus_command_max_abs": cmd_diff,
        "move": _window_metrics(run, pred, move, arm),
        "whole_run": _window_metrics(run, pred, whole, arm),
    }
