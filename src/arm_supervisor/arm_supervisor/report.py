"""Write a comparison report folder: report.md, metrics.json and the figures (PNG, Agg backend).

Figures (file names are stable; docs and tests refer to them):

* ``fig8_joint_angles.png``: reference vs measured joint angles per joint (the paper's Fig. 8);
* ``fig9_end_effector.png``: end-effector X, Y, Z from eq. (1), reference vs measured (Fig. 9);
* ``fig10_inputs.png``: applied, FEM-predicted and DBM-predicted normalized input per joint (Fig. 10);
* ``fig_input_errors.png``: prediction minus applied input per joint, FEM and DBM.

The time axis is seconds from the first sample of the planned move (t = 0 .. 3.2 s for the paper's
move); the move window is shaded. This module never imports rclpy.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from arm_description.interfaces import JOINT_NAMES
from arm_description.kinematics import fk_batch
from arm_description.params import ArmParams

from .compare import Predictions
from .runio import Run

FIGURES: tuple[str, ...] = (
    "fig8_joint_angles.png", "fig9_end_effector.png", "fig10_inputs.png", "fig_input_errors.png")


def _fmt(x: Any, digits: int = 3) -> str:
    if x is None:
        return "–"
    if isinstance(x, float):
        if not math.isfinite(x):
            return "–"
        return f"{x:.{digits}f}"
    return str(x)


def _time(run: Run, metrics: dict[str, Any]) -> np.ndarray:
    t0 = int(metrics["run"]["move_start_stamp_ns"])
    return (run.stamp_ns - t0).astype(np.float64) * 1e-9


def _shade(ax: Any, t: np.ndarray, window: list[int]) -> None:
    a, b = window
    if 0 <= a < b <= t.size:
        ax.axvspan(t[a], t[b - 1], color="0.92", zorder=0)


def write_figures(
    run: Run, pred: Predictions, metrics: dict[str, Any], arm: ArmParams, out: Path
) -> list[Path]:
    """Draw the four figures into ``out``; returns their paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = _time(run, metrics)
    win = metrics["run"]["move_window"]
    title = str(metrics["bag"])
    plant = metrics.get("plant") or {}
    if plant:
        title += " (" + ", ".join(f"{k}={v}" for k, v in plant.items()) + ")"
    paths: list[Path] = []

    # Fig. 8: joint angles.
    fig, axes = plt.subplots(2, 2, figsize=(10, 6.5), sharex=True)
    for j, (ax, name) in enumerate(zip(axes.flat, JOINT_NAMES)):
        _shade(ax, t, win)
        ax.plot(t, np.degrees(run.ref_q[:, j]), "k--", lw=1.2, label="reference")
        ax.plot(t, np.degrees(run.measured_q[:, j]), "C0", lw=1.2, label="measured")
        ax.set_title(f"θ{j + 1} {name}")
        ax.set_ylabel("deg")
        ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("t (s) from move start")
    axes.flat[0].legend(loc="best", fontsize=8)
    fig.suptitle("Joint angles (cf. paper Fig. 8): " + title, fontsize=10)
    fig.tight_layout()
    paths.append(out / FIGURES[0])
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    # Fig. 9: end effector.
    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    ok_r = np.all(np.isfinite(run.ref_q), axis=1)
    ok_m = np.all(np.isfinite(run.measured_q), axis=1)
    xr = np.full((run.n, 3), np.nan)
    xm = np.full((run.n, 3), np.nan)
    if ok_r.any():
        xr[ok_r] = fk_batch(run.ref_q[ok_r], arm)[0]
    if ok_m.any():
        xm[ok_m] = fk_batch(run.measured_q[ok_m], arm)[0]
    for i, (ax, label) in enumerate(zip(axes, "XYZ")):
        _shade(ax, t, win)
        ax.plot(t, xr[:, i], "k--", lw=1.2, label="reference")
        ax.plot(t, xm[:, i], "C0", lw=1.2, label="measured")
        ax.set_ylabel(f"{label} (m)")
        ax.grid(alpha=0.3)
    axes[0].legend(loc="best", fontsize=8)
    axes[-1].set_xlabel("t (s) from move start")
    fig.suptitle("End-effector position, eq. (1) (cf. paper Fig. 9): " + title, fontsize=10)
    fig.tight_layout()
    paths.append(out / FIGURES[1])
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    # Fig. 10: inputs.
    mm = metrics["move"]["input_prediction"]
    fig, axes = plt.subplots(2, 2, figsize=(10, 6.5), sharex=True)
    for j, (ax, name) in enumerate(zip(axes.flat, JOINT_NAMES)):
        _shade(ax, t, win)
        ax.plot(t, run.applied_u[:, j], "k", lw=1.4, label="applied")
        ax.plot(t, pred.fem_u[:, j], "C3--", lw=1.2, label=f"FEM (RMSE {_fmt(mm['fem'][name]['rmse'], 1)})")
        ax.plot(t, pred.dbm_u[:, j], "C2-.", lw=1.2, label=f"DBM (RMSE {_fmt(mm['dbm'][name]['rmse'], 1)})")
        ax.set_title(f"joint {j + 1} {name}")
        ax.set_ylabel("u (normalized)")
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize=7)
    for ax in axes[-1]:
        ax.set_xlabel("t (s) from move start")
    fig.suptitle("Normalized input: applied vs FEM vs DBM (cf. paper Fig. 10): " + title, fontsize=10)
    fig.tight_layout()
    paths.append(out / FIGURES[2])
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    # Prediction errors.
    fig, axes = plt.subplots(2, 2, figsize=(10, 6.5), sharex=True)
    for j, (ax, name) in enumerate(zip(axes.flat, JOINT_NAMES)):
        _shade(ax, t, win)
        ax.axhline(0.0, color="k", lw=0.8)
        ax.plot(t, pred.fem_u[:, j] - run.applied_u[:, j], "C3--", lw=1.2, label="FEM − applied")
        ax.plot(t, pred.dbm_u[:, j] - run.applied_u[:, j], "C2-.", lw=1.2, label="DBM − applied")
        ax.set_title(f"joint {j + 1} {name}")
        ax.set_ylabel("Δu")
        ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("t (s) from move start")
    axes.flat[0].legend(loc="best", fontsize=8)
    fig.suptitle("Prediction error of the normalized input: " + title, fontsize=10)
    fig.tight_layout()
    paths.append(out / FIGURES[3])
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)
    return paths


def _input_table(block: dict[str, Any]) -> list[str]:
    lines = ["| joint | model | RMSE | max \\|e\\| | bias | R² | r | n | better |",
             "|---|---|---:|---:|---:|---:|---:|---:|---|"]
    for name in JOINT_NAMES:
        for model in ("fem", "dbm"):
            m = block["input_prediction"][model][name]
            better = block["better_model"][name]
            mark = "**✓**" if better == model else ("≈" if better == "tie" else "")
            lines.append(
                f"| {name} | {model.upper()} | {_fmt(m['rmse'], 2)} | {_fmt(m['max_abs_error'], 2)} | "
                f"{_fmt(m['bias'], 2)} | {_fmt(m['r2'], 3)} | {_fmt(m['correlation'], 3)} | {m['n']} | "
                f"{mark} |")
    return lines


def answer(metrics: dict[str, Any]) -> str:
    """One paragraph answering the paper's question from the move-window metrics."""
    block = metrics["move"]
    verdict = block["better_model"]
    dbm = [n for n in JOINT_NAMES if verdict[n] == "dbm"]
    fem = [n for n in JOINT_NAMES if verdict[n] == "fem"]
    ties = [n for n in JOINT_NAMES if verdict[n] == "tie"]
    undecided = [n for n in JOINT_NAMES if verdict[n] is None]
    parts = []
    for model, joints in (("DBM", dbm), ("FEM", fem)):
        if joints:
            vals = ", ".join(
                f"{n} {_fmt(block['input_prediction'][model.lower()][n]['rmse'], 1)} vs "
                f"{_fmt(block['input_prediction']['fem' if model == 'DBM' else 'dbm'][n]['rmse'], 1)}"
                for n in joints)
            other = "FEM" if model == "DBM" else "DBM"
            parts.append(f"{model} predicts the applied input better on {len(joints)} joint(s) "
                         f"(RMSE {model} vs {other}: {vals})")
    if ties:
        parts.append("about equal (RMSE within 5 %) on " + ", ".join(
            f"{n} (FEM {_fmt(block['input_prediction']['fem'][n]['rmse'], 1)}, DBM "
            f"{_fmt(block['input_prediction']['dbm'][n]['rmse'], 1)})" for n in ties))
    if undecided:
        parts.append("undecided on " + ", ".join(undecided) + " (a prediction is missing)")
    plant = metrics.get("plant") or {}
    where = ", ".join(f"{k} {v}" for k, v in plant.items()) or "plant not recorded"
    head = f"On this run ({where}), over the {block['samples']} samples of the move: "
    return head + "; ".join(parts) + "."


def write_markdown(metrics: dict[str, Any], out: Path) -> Path:
    """Write report.md from the metrics."""
    mv, wr = metrics["move"], metrics["whole_run"]
    lines = [f"# Comparison report: {metrics['bag']}", ""]
    lines += [answer(metrics), ""]
    lines += ["## Run", "",
              f"* reference samples: {metrics['run']['reference_samples']}; move window "
              f"{metrics['run']['move_window']} ({mv['samples']} samples); sample time "
              f"{_fmt(metrics['run']['sample_time_s'], 3)} s",
              f"* plant: {metrics.get('plant') or 'not recorded in /arm/status'}; bridge at the end: "
              + (", ".join(f"{k} {v}" for k, v in (metrics.get("bridge") or {}).items()) or "not recorded"),
              f"* FEM prediction: {metrics['sources'].get('fem')}",
              f"* DBM prediction: {metrics['sources'].get('dbm')}",
              f"* arm file: {metrics['arm']['file']}, K_m {metrics['arm']['torque_constant']}, "
              f"V_s {metrics['arm']['supply_voltage']} V, payload {metrics['arm']['payload_mass']} kg",
              f"* applied input: {metrics['applied_u_convention']}",
              "* topic counts: " + ", ".join(f"{k} {v}" for k, v in metrics["run"]["topic_counts"].items()),
              ""]
    if metrics["source_details"]:
        lines += ["Recompute details: `" + json.dumps(metrics["source_details"], sort_keys=True) + "`", ""]
    if metrics["run"]["warnings"]:
        lines += ["Warnings:", ""] + [f"* {w}" for w in metrics["run"]["warnings"]] + [""]
    lines += ["## Predicted vs applied normalized input, move window (paper Fig. 10)", ""]
    lines += [*_input_table(mv), ""]
    lines += ["RMSE, max |e| and bias in units of u (−100..100); e = predicted − applied; "
              "R² = 1 − Σe²/Σ(a − ā)²; r = Pearson correlation. Definitions: docs/COMPARE.md.", ""]
    lines += ["![Fig. 10](fig10_inputs.png)", "", "![errors](fig_input_errors.png)", ""]
    lines += ["## Tracking (reference vs measured)", "",
              "| joint | RMS (deg) move | max (deg) move | RMS (deg) whole run | max (deg) whole run |",
              "|---|---:|---:|---:|---:|"]
    for name in JOINT_NAMES:
        a, b = mv["tracking"][name], wr["tracking"][name]
        lines.append(f"| {name} | {_fmt(a['rms_deg'])} | {_fmt(a['max_abs_deg'])} | "
                     f"{_fmt(b['rms_deg'])} | {_fmt(b['max_abs_deg'])} |")
    ee_m, ee_w = mv["end_effector"], wr["end_effector"]
    lines += ["", "End effector (eq. 1): "
              f"RMS position error {_fmt(ee_m.get('rms_position_error_mm'), 2)} mm over the move, "
              f"max {_fmt(ee_m.get('max_position_error_mm'), 2)} mm; at the end of the move "
              f"{_fmt(ee_m.get('final_position_error_mm'), 2)} mm / pitch "
              f"{_fmt(ee_m.get('final_pitch_error_deg'), 3)}°; at the end of the run "
              f"{_fmt(ee_w.get('final_position_error_mm'), 2)} mm / pitch "
              f"{_fmt(ee_w.get('final_pitch_error_deg'), 3)}°.", "",
              "![Fig. 8](fig8_joint_angles.png)", "", "![Fig. 9](fig9_end_effector.png)", ""]
    lines += ["## Saturation and input ranges (move window)", "",
              "| joint | applied range | FEM range | DBM range | applied at ±100 | FEM at ±100 "
              "| DBM at ±100 |",
              "|---|---|---|---|---:|---:|---:|"]
    for name in JOINT_NAMES:
        r = [mv["u_range"][s][name] for s in ("applied", "fem", "dbm")]
        s = [mv["saturated_fraction"][x][name] for x in ("applied", "fem", "dbm")]
        rr = ["–" if x is None else f"{x[0]:.1f} .. {x[1]:.1f}" for x in r]
        ss = ["–" if x is None else f"{100 * x:.0f} %" for x in s]
        lines.append(f"| {name} | " + " | ".join(rr + ss) + " |")
    lines += ["", "Largest |applied − command| per joint over the run (bridge limits, watchdog, "
              "saturation): " + ", ".join(f"{k} {_fmt(v, 3)}" for k, v in
                                          metrics["applied_minus_command_max_abs"].items()), ""]
    lines += ["## Whole run", "", *_input_table(wr), ""]
    p = out / "report.md"
    p.write_text("\n".join(lines), encoding="utf-8")
    return p


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, np.generic):
        return _jsonable(x.item())
    return x


def write_report(run: Run, pred: Predictions, metrics: dict[str, Any], arm: ArmParams, out: Path) -> Path:
    """Write the whole report folder ``out`` (created if needed); returns report.md's path."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "metrics.json").write_text(json.dumps(_jsonable(metrics), indent=2, allow_nan=False) + "\n",
                                      encoding="utf-8")
    write_figures(run, pred, metrics, arm, out)
    return write_markdown(metrics, out)
