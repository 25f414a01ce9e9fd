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

The per-joint numbers are :mod:`arm_supervisor.compare_metrics`; the predictions (recorded,
recomputed, along the measured path) :mod:`arm_supervisor.compare_predictions`; what the run's
folder says (DBM models, outcome, rig) :mod:`arm_supervisor.compare_context`; this module puts
them together into ``metrics.json`` (:func:`compare`).

The window is the planned move (the paper's 81 samples, :meth:`runio.Run.move_window`) unless told
otherwise; the same metrics over the whole recorded run are reported too. The applied input is
``Run.applied_u`` (see :data:`runio.APPLIED_U_CONVENTION`).

Tracking error (reference vs measured joint angles, degrees): RMS and max |e| per joint; end effector
(eq. 1 via :func:`arm_description.kinematics.fk_batch`): RMS and max position error (mm) and, at the
last sample of the window and at the end of the run, the position (mm) and pitch (deg) error.

Two ways to predict the input are reported (docs/COMPARE.md; :mod:`arm_supervisor.compare_predictions`):
**the paper's method** (section 6, "Given the path in Fig. 9 ..."), each model's input along the
path the arm really took (metrics ``input_prediction_measured``), and **plan-based feedforward**,
what the FEM and DBM nodes publish for the *planned* trajectory, whose error against the applied
input also holds the servo's tracking error (metrics ``input_prediction``). This module never imports
rclpy.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from arm_description.interfaces import JOINT_NAMES, U_LIMIT
from arm_description.params import ArmParams

from .compare_context import dbm_choice, move_outcome, run_folder_file, run_rig
from .compare_metrics import CompareError, end_effector_metrics, input_metrics, tracking_metrics, verdict
from .compare_predictions import (
    MeasuredPredictions,
    Predictions,
    measured_predictions,
    recorded_predictions,
    sample_time,
)
from .runio import APPLIED_U_CONVENTION, Run, display_path

FORMAT = "armlab-compare/1"
MODELS: tuple[str, ...] = ("fem", "dbm")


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
    out["better_model"] = verdict(inputs)
    nan = np.full_like(run.applied_u, np.nan)
    along: dict[str, Any] = {}
    for model, u in (("fem", measured.fem_u if measured is not None else nan),
                     ("dbm", measured.dbm_u if measured is not None else nan)):
        along[model] = {name: input_metrics(u[sl, j], applied[:, j]) for j, name in enumerate(JOINT_NAMES)}
    out["input_prediction_measured"] = along
    out["better_model_measured"] = verdict(along)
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
            "sample_time_s": sample_time(run),
            "warnings": warnings,
        },
        "applied_minus_command_max_abs": cmd_diff,
        "move": _window_metrics(run, pred, move, arm, measured),
        "whole_run": _window_metrics(run, pred, whole, arm, measured),
    }
