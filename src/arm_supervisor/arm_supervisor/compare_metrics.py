"""The comparison's numbers: how close a prediction is to the applied input, the tracking errors.

For one joint j and one model M, over the samples k where both the prediction p_k = u^M_k and the
applied input a_k are finite (n samples) (:func:`input_metrics`):

* error e_k = p_k - a_k;
* RMSE = sqrt(mean(e_k^2)); max error = max |e_k|; bias = mean(e_k);
* R^2 = 1 - sum(e_k^2) / sum((a_k - mean(a))^2), the coefficient of determination of the prediction
  taken as a model of the applied input (1 is perfect, 0 is no better than the applied mean,
  negative is worse); None when the applied input is constant;
* correlation = Pearson r between p and a (shape agreement regardless of offset and scale); None when
  either is constant.

:func:`verdict` names the model with the lower RMSE per joint. Tracking error (reference vs measured
joint angles, degrees, :func:`tracking_metrics`): RMS and max |e| per joint; end effector (eq. 1 via
:func:`arm_description.kinematics.fk_batch`, :func:`end_effector_metrics`): RMS and max position
error (mm) and, at the last sample, the position (mm) and pitch (deg) error. This module never
imports rclpy.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from arm_description.interfaces import JOINT_NAMES
from arm_description.kinematics import fk_batch
from arm_description.params import ArmParams

FloatArray = NDArray[np.float64]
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


def verdict(inputs: dict[str, Any]) -> dict[str, Any]:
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
