"""Write a comparison report folder: report.md, metrics.json and the figures (PNG, Agg backend).

Figures (file names are stable; docs and tests refer to them):

* ``fig8_joint_angles.png``: reference vs measured joint angles per joint (the paper's Fig. 8);
* ``fig9_end_effector.png``: end-effector X, Y, Z from eq. (1), reference vs measured (Fig. 9);
* ``fig10_inputs_measured.png``: **the paper's method** (the Fig. 10 analogue): applied input and
  both models' inputs along the measured path
  (:func:`arm_supervisor.compare_predictions.measured_predictions`);
* ``fig_input_errors_measured.png``: its prediction minus applied input per joint, FEM and DBM;
* ``fig10_inputs.png``: applied input and the plan-based feedforward the FEM and DBM nodes published
  (each model's input for the *planned* trajectory; not the paper's method);
* ``fig_input_errors.png``: the plan-based prediction minus applied input per joint, FEM and DBM.

report.md states at its top when the move missed its goal or failed (from the run's summary) and
when the move window is not the whole planned move.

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

from .compare_predictions import MeasuredPredictions, Predictions
from .runio import Run

FIGURES: tuple[str, ...] = (
    "fig8_joint_angles.png", "fig9_end_effector.png", "fig10_inputs.png", "fig_input_errors.png",
    "fig10_inputs_measured.png", "fig_input_errors_measured.png")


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
    run: Run, pred: Predictions, metrics: dict[str, Any], arm: ArmParams, out: Path,
    measured: MeasuredPredictions | None = None,
) -> list[Path]:
    """Draw the figures of :data:`FIGURES` into ``out``; returns their paths."""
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

    nan = np.full_like(run.applied_u, np.nan)
    along = (measured.fem_u, measured.dbm_u) if measured is not None else (nan, nan)
    for (fem_u, dbm_u), key, what, files in (
            ((pred.fem_u, pred.dbm_u), "input_prediction", "plan-based feedforward (the nodes' inputs for "
             "the planned trajectory; not the paper's method)", FIGURES[2:4]),
            (along, "input_prediction_measured", "along the measured path (the paper's method, "
             "Fig. 10 analogue)", FIGURES[4:6])):
        mm = metrics["move"][key]
        fig, axes = plt.subplots(2, 2, figsize=(10, 6.5), sharex=True)
        for j, (ax, name) in enumerate(zip(axes.flat, JOINT_NAMES)):
            _shade(ax, t, win)
            ax.plot(t, run.applied_u[:, j], "k", lw=1.4, label="applied")
            ax.plot(t, fem_u[:, j], "C3--", lw=1.2, label=f"FEM (RMSE {_fmt(mm['fem'][name]['rmse'], 1)})")
            ax.plot(t, dbm_u[:, j], "C2-.", lw=1.2, label=f"DBM (RMSE {_fmt(mm['dbm'][name]['rmse'], 1)})")
            ax.set_title(f"joint {j + 1} {name}")
            ax.set_ylabel("u (normalized)")
            ax.grid(alpha=0.3)
            ax.legend(loc="best", fontsize=7)
        for ax in axes[-1]:
            ax.set_xlabel("t (s) from move start")
        fig.suptitle(f"Normalized input, applied vs FEM vs DBM, {what}:\n{title}", fontsize=9)
        fig.tight_layout()
        paths.append(out / files[0])
        fig.savefig(paths[-1], dpi=110)
        plt.close(fig)

        fig, axes = plt.subplots(2, 2, figsize=(10, 6.5), sharex=True)
        for j, (ax, name) in enumerate(zip(axes.flat, JOINT_NAMES)):
            _shade(ax, t, win)
            ax.axhline(0.0, color="k", lw=0.8)
            ax.plot(t, fem_u[:, j] - run.applied_u[:, j], "C3--", lw=1.2, label="FEM − applied")
            ax.plot(t, dbm_u[:, j] - run.applied_u[:, j], "C2-.", lw=1.2, label="DBM − applied")
            ax.set_title(f"joint {j + 1} {name}")
            ax.set_ylabel("Δu")
            ax.grid(alpha=0.3)
        for ax in axes[-1]:
            ax.set_xlabel("t (s) from move start")
        axes.flat[0].legend(loc="best", fontsize=8)
        fig.suptitle(f"Prediction error of the normalized input, {what}:\n{title}", fontsize=9)
        fig.tight_layout()
        paths.append(out / files[1])
        fig.savefig(paths[-1], dpi=110)
        plt.close(fig)
    return paths


def _input_table(block: dict[str, Any], key: str = "input_prediction",
                 verdict: str = "better_model") -> list[str]:
    lines = ["| joint | model | RMSE | max \\|e\\| | bias | R² | r | n | better |",
             "|---|---|---:|---:|---:|---:|---:|---:|---|"]
    for name in JOINT_NAMES:
        for model in ("fem", "dbm"):
            m = block[key][model][name]
            better = block[verdict][name]
            mark = "**✓**" if better == model else ("≈" if better == "tie" else "")
            lines.append(
                f"| {name} | {model.upper()} | {_fmt(m['rmse'], 2)} | {_fmt(m['max_abs_error'], 2)} | "
                f"{_fmt(m['bias'], 2)} | {_fmt(m['r2'], 3)} | {_fmt(m['correlation'], 3)} | {m['n']} | "
                f"{mark} |")
    return lines


def _verdict_text(block: dict[str, Any], key: str, verdict_key: str) -> str:
    """Which model is closer on which joints, with the RMSEs (one clause list)."""
    verdict = block[verdict_key]
    inputs = block[key]
    dbm = [n for n in JOINT_NAMES if verdict[n] == "dbm"]
    fem = [n for n in JOINT_NAMES if verdict[n] == "fem"]
    ties = [n for n in JOINT_NAMES if verdict[n] == "tie"]
    undecided = [n for n in JOINT_NAMES if verdict[n] is None]
    parts = []
    for model, joints in (("DBM", dbm), ("FEM", fem)):
        if joints:
            vals = ", ".join(
                f"{n} {_fmt(inputs[model.lower()][n]['rmse'], 1)} vs "
                f"{_fmt(inputs['fem' if model == 'DBM' else 'dbm'][n]['rmse'], 1)}"
                for n in joints)
            other = "FEM" if model == "DBM" else "DBM"
            parts.append(f"{model} predicts the applied input better on {len(joints)} joint(s) "
                         f"(RMSE {model} vs {other}: {vals})")
    if ties:
        parts.append("about equal (RMSE within 5 %) on " + ", ".join(
            f"{n} (FEM {_fmt(inputs['fem'][n]['rmse'], 1)}, DBM "
            f"{_fmt(inputs['dbm'][n]['rmse'], 1)})" for n in ties))
    if undecided:
        parts.append("undecided on " + ", ".join(undecided) + " (a prediction is missing)")
    return "; ".join(parts)


def rig_text(rig: Any) -> str:
    """One line on the run's simulated rig: name, seed and its largest deviations from the nominal arm."""
    if not rig:
        return "none recorded (a hardware run, the table2 plant, or a run from before rigs existed)"
    dev = rig.get("deviations") or {}

    def row(key: str, fmt: str) -> str:
        vals = [dev.get(f"{key}.{j}") for j in JOINT_NAMES]
        return " / ".join(format(v, fmt) if isinstance(v, (int, float)) else "—" for v in vals)

    parts = [f"`{rig.get('name')}`, seed {rig.get('seed')} ({rig.get('spec', '')})"]
    if dev:
        parts.append(f"link mass × {row('links.mass_factor', '.3f')}")
        if isinstance(dev.get("payload.mass"), (int, float)):
            parts.append(f"payload {dev['payload.mass']:.3f} kg")
        parts.append(f"Coulomb friction {row('transmission.coulomb', '.2f')} N m")
        parts.append(f"backlash {row('transmission.backlash_deg', '.2f')} deg")
    parts.append("every value in metrics.json `rig.deviations` and in rig.yaml beside the bag; "
                 "the FEM uses the nominal arm file")
    return "; ".join(parts)


def answer(metrics: dict[str, Any]) -> str:
    """One paragraph answering the paper's question from the move-window metrics.

    First by the paper's method (both models' inputs along the measured path), then by the
    plan-based feedforward the nodes published.
    """
    block = metrics["move"]
    plant = metrics.get("plant") or {}
    where = ", ".join(f"{k} {v}" for k, v in plant.items()) or "plant not recorded"
    head = f"On this run ({where}), over the {block['samples']} samples of the move: "
    text = head
    if "input_prediction_measured" in block:
        text += ("along the measured path (the paper's method): "
                 + _verdict_text(block, "input_prediction_measured", "better_model_measured")
                 + ". With the plan-based feedforward: ")
    return text + _verdict_text(block, "input_prediction", "better_model") + "."


def top_notices(metrics: dict[str, Any]) -> list[str]:
    """Return what a reader must know before the numbers: a missed goal, a failed move, a short window."""
    out: list[str] = []
    oc = metrics.get("move_outcome") or {}
    if oc.get("goal_missed"):
        joints = oc.get("final_joint_error_deg") or {}
        worst = max(joints.items(), key=lambda kv: abs(kv[1])) if joints else None
        out.append(
            f"**Goal missed.** The move completed outside its goal tolerance: the end effector ended "
            f"{_fmt(oc.get('goal_position_error_mm'), 2)} mm / {_fmt(oc.get('goal_pitch_error_deg'), 3)}° "
            f"from the goal (tolerance {_fmt(oc.get('goal_tolerance_mm'), 1)} mm / "
            f"{_fmt(oc.get('goal_tolerance_deg'), 2)}°)"
            + (f"; the largest joint error at the end is {worst[0]} {worst[1]:.2f}°" if worst else "")
            + ". The supervisor exited with status 3.")
    if oc.get("failed"):
        out.append(f"**The move did not complete**: {oc.get('failure') or 'see the run logs'}. The metrics "
                   "cover what was recorded.")
    if not metrics.get("sources_measured"):
        why = [w for w in metrics["run"]["warnings"]
               if w.startswith("no predictions along the measured path")]
        out.append("**No predictions along the measured path** (the paper's method): "
                   + (why[0].split(": ", 1)[-1] if why else "not computed") + ".")
    if metrics.get("move_window_problem"):
        out.append(f"**Move window shorter than the plan.** {metrics['move_window_problem']}.")
    return out


def write_markdown(metrics: dict[str, Any], out: Path, figures: bool = True) -> Path:
    """Write report.md from the metrics; ``figures``: link the figures (False: say they were not drawn)."""

    def img(*pairs: tuple[str, str]) -> list[str]:
        return [ln for alt, name in pairs for ln in (f"![{alt}]({name})", "")] if figures else []

    mv, wr = metrics["move"], metrics["whole_run"]
    along = metrics.get("sources_measured") or {}
    lines = [f"# Comparison report: {metrics['bag']}", ""]
    for notice in top_notices(metrics):
        lines += [f"> {notice}", ""]
    lines += [answer(metrics), ""]
    if not figures:
        lines += ["Figures: not drawn (`--no-figures`); `compare BAG --out DIR` draws them.", ""]
    lines += ["## Run", "",
              f"* reference samples: {metrics['run']['reference_samples']}; move window "
              f"{metrics['run']['move_window']} ({mv['samples']} samples); sample time "
              f"{_fmt(metrics['run']['sample_time_s'], 3)} s",
              f"* plant: {metrics.get('plant') or 'not recorded in /arm/status'}; bridge at the end: "
              + (", ".join(f"{k} {v}" for k, v in (metrics.get("bridge") or {}).items()) or "not recorded"),
              f"* FEM along the measured path: {along.get('fem', 'not computed')}",
              f"* DBM along the measured path: {along.get('dbm', 'not computed')}",
              f"* FEM plan-based feedforward: {metrics['sources'].get('fem')}",
              f"* DBM plan-based feedforward: {metrics['sources'].get('dbm')}",
              f"* simulated rig: {rig_text(metrics.get('rig'))}",
              f"* arm file: {metrics['arm']['file']}, K_m {metrics['arm']['torque_constant']}, "
              f"V_s {metrics['arm']['supply_voltage']} V, payload {metrics['arm']['payload_mass']} kg",
              f"* applied input: {metrics['applied_u_convention']}",
              f"* namespace of the arm: {metrics['run'].get('namespace', '/')}",
              "* topic counts: " + ", ".join(f"{k} {v}" for k, v in metrics["run"]["topic_counts"].items()),
              ""]
    if metrics["source_details"]:
        lines += ["Recompute details: `" + json.dumps(metrics["source_details"], sort_keys=True) + "`", ""]
    if metrics["run"]["warnings"]:
        lines += ["Warnings:", ""] + [f"* {w}" for w in metrics["run"]["warnings"]] + [""]
    sm = (metrics.get("source_details_measured") or {}).get("smoother") or {}
    lines += ["## The paper's method: both models' inputs along the measured path, move window "
              "(Fig. 10 analogue)", "",
              "As in the paper's section 6 (\"Given the path in Fig. 9 ...\"): the input each model says "
              "the joints needed to follow the path they really took. The recorded joint angles are "
              "smoothed and differentiated by a Savitzky–Golay filter (window "
              f"{sm.get('window_samples', '–')} samples = {_fmt(sm.get('window_s'), 2)} s, order "
              f"{sm.get('polyorder', '–')}); the FEM runs on "
              "them at t_k + dt/2 (the applied u[k] is held over [t_k, t_k+1)), the DBM is inverted on the "
              "smoothed angles. **This is the figure to compare with the paper's Fig. 10.**", ""]
    lines += [*_input_table(mv, "input_prediction_measured", "better_model_measured"), ""]
    lines += img(("Fig. 10 analogue, the paper's method", "fig10_inputs_measured.png"),
                 ("errors along the measured path", "fig_input_errors_measured.png"))
    lines += ["## Plan-based feedforward vs applied input, move window (not the paper's method)", "",
              "The inputs the FEM and DBM nodes published for the *planned* trajectory. Their error "
              "against the applied input also holds the servo's tracking error (the applied input is "
              "what the PI needed for the measured path).", ""]
    lines += [*_input_table(mv), ""]
    lines += ["RMSE, max |e| and bias in units of u (−100..100); e = predicted − applied; "
              "R² = 1 − Σe²/Σ(a − ā)²; r = Pearson correlation. Definitions: docs/COMPARE.md.", ""]
    lines += img(("plan-based feedforward", "fig10_inputs.png"), ("errors", "fig_input_errors.png"))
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
              *img(("Fig. 8", "fig8_joint_angles.png"), ("Fig. 9", "fig9_end_effector.png"))]
    lines += ["## Saturation and input ranges (move window)", "",
              "\"path\": along the measured path (the paper's method); \"plan\": plan-based feedforward.", "",
              "| joint | applied range | FEM path range | DBM path range | FEM plan range | DBM plan range "
              "| applied at ±100 | FEM path at ±100 | DBM path at ±100 | FEM plan at ±100 "
              "| DBM plan at ±100 |",
              "|---|---|---|---|---|---|---:|---:|---:|---:|---:|"]
    labels = ("applied", "fem_measured", "dbm_measured", "fem", "dbm")
    for name in JOINT_NAMES:
        r = [mv["u_range"].get(x, {}).get(name) for x in labels]
        s = [mv["saturated_fraction"].get(x, {}).get(name) for x in labels]
        rr = ["–" if x is None else f"{x[0]:.1f} .. {x[1]:.1f}" for x in r]
        ss = ["–" if x is None else f"{100 * x:.0f} %" for x in s]
        lines.append(f"| {name} | " + " | ".join(rr + ss) + " |")
    lines += ["", "Largest |applied − command| per joint over the run (bridge limits, watchdog, "
              "saturation): " + ", ".join(f"{k} {_fmt(v, 3)}" for k, v in
                                          metrics["applied_minus_command_max_abs"].items()), ""]
    lines += ["## Whole run", "", "Along the measured path (the paper's method):", "",
              *_input_table(wr, "input_prediction_measured", "better_model_measured"), "",
              "Plan-based feedforward:", "", *_input_table(wr), ""]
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


def write_report(run: Run, pred: Predictions, metrics: dict[str, Any], arm: ArmParams, out: Path,
                 measured: MeasuredPredictions | None = None, figures: bool = True) -> Path:
    """Write the whole report folder ``out`` (created if needed); returns report.md's path.

    ``figures=False`` (``--no-figures``): metrics.json and report.md only, no figure drawn (the figures
    are most of the report's time: 4.3 of 4.6 s for the shipped paper move, docs/COMPARE.md); figures an
    earlier report left in ``out`` are removed, so that none of them can pass for this run's.
    """
    out.mkdir(parents=True, exist_ok=True)
    (out / "metrics.json").write_text(json.dumps(_jsonable(metrics), indent=2, allow_nan=False) + "\n",
                                      encoding="utf-8")
    if figures:
        write_figures(run, pred, metrics, arm, out, measured)
    else:
        for name in FIGURES:
            (out / name).unlink(missing_ok=True)
    return write_markdown(metrics, out, figures)
