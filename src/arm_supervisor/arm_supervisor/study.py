"""The FEM-vs-DBM study across seeds: the paper's question asked K times, answered with intervals.

Per seed s the study (``ros2 run arm_supervisor study``, shell in :mod:`arm_supervisor.study_cli`)
runs, each through the real executables and the whole ROS graph:

1. ``identify`` on the simulated rig of seed s (rig seed s, PRBS seed s): the section-5 PRBS
   experiment and the SRIV fit, giving that seed's DBM models file;
2. ``graph`` with that rig and those models, the paper's move (section 6) three times: feedforward
   ``none`` (the applied input is the PI's alone, model-free), ``fem`` and ``dbm``.

This module is the ROS-free part: the run plan, reading each run's ``report/metrics.json``, the
statistics (mean and a 95 % Student-t interval per joint over the seeds) and the report. The
question of Fig. 10 — which model predicts the inputs really applied — is answered with the input
prediction RMSE of the ``none`` run, by the paper's method (both models evaluated along the path
the arm actually took, ``move.input_prediction_measured``) and beside it the plan-based
feedforward (``move.input_prediction``). A winner is claimed for a joint only where the two
models' 95 % intervals do not overlap; otherwise the study says the difference is not resolved.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from scipy import stats

from arm_description.interfaces import JOINT_NAMES

FEEDFORWARDS = ("none", "fem", "dbm")
MODELS = ("fem", "dbm")
#: metrics.json key of each input-prediction method, and how the report names it
METHODS: dict[str, tuple[str, str]] = {
    "measured": ("input_prediction_measured", "along the measured trajectory (the paper's method)"),
    "plan": ("input_prediction", "plan-based feedforward (for the planned trajectory)"),
}
CONFIDENCE = 0.95


class StudyError(ValueError):
    """A run of the study cannot be read, or the study's options are wrong."""


@dataclass(frozen=True)
class Interval:
    """Mean and two-sided Student-t confidence interval of a sample (NaN-free)."""

    n: int
    mean: float
    low: float
    high: float
    std: float

    def overlaps(self, other: Interval) -> bool:
        """Return True if the two intervals share any point."""
        return not (self.high < other.low or other.high < self.low)

    def as_dict(self) -> dict[str, float | int]:
        return {"n": self.n, "mean": self.mean, "ci_low": self.low, "ci_high": self.high, "std": self.std}


def interval(values: Sequence[float], confidence: float = CONFIDENCE) -> Interval:
    """Mean and ``confidence`` Student-t interval of ``values`` (at least one finite value).

    With one value the interval is that point widened to ±inf (nothing can be concluded from it).
    """
    xs = [float(v) for v in values if v is not None and math.isfinite(float(v))]
    if not xs:
        raise StudyError("no finite values to summarise")
    n = len(xs)
    mean = sum(xs) / n
    if n == 1:
        return Interval(1, mean, -math.inf, math.inf, math.nan)
    std = math.sqrt(sum((x - mean) ** 2 for x in xs) / (n - 1))
    half = float(stats.t.ppf(0.5 + confidence / 2.0, n - 1)) * std / math.sqrt(n)
    return Interval(n, mean, mean - half, mean + half, std)


@dataclass(frozen=True)
class SeedResult:
    """What one seed's runs measured (values per joint; None where a run gave none)."""

    seed: int
    #: method -> model -> joint -> RMSE (u), from the feedforward-none run
    input_rmse: dict[str, dict[str, dict[str, float | None]]]
    #: feedforward -> joint -> tracking RMS (deg) over the move
    tracking_rms: dict[str, dict[str, float | None]]
    #: feedforward -> exit status of its graph run
    exit_codes: dict[str, int]
    #: model -> joint -> fraction of the move's samples with the prediction at ±100 (none run)
    saturation: dict[str, dict[str, float | None]] = field(default_factory=dict)
    notes: tuple[str, ...] = ()


def _get(d: Mapping[str, Any], *path: str) -> Any:
    cur: Any = d
    for key in path:
        if not isinstance(cur, Mapping) or key not in cur:
            return None
        cur = cur[key]
    return cur


def _finite(x: Any) -> float | None:
    return float(x) if isinstance(x, (int, float)) and math.isfinite(float(x)) else None


def read_metrics(path: Path) -> dict[str, Any]:
    """Load a run's ``metrics.json`` with a specific error when it is missing or not JSON."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise StudyError(f"{path}: no such file (the run wrote no report)") from None
    except (OSError, ValueError) as exc:
        raise StudyError(f"{path}: unreadable metrics ({exc})") from None
    if not isinstance(data, dict) or not isinstance(data.get("move"), dict):
        raise StudyError(f"{path}: not a compare report (no 'move' section)")
    return data


def input_rmse(metrics: Mapping[str, Any]) -> dict[str, dict[str, dict[str, float | None]]]:
    """Return method -> model -> joint -> RMSE of the predicted input against the applied one."""
    out: dict[str, dict[str, dict[str, float | None]]] = {}
    for method, (key, _) in METHODS.items():
        out[method] = {m: {j: _finite(_get(metrics, "move", key, m, j, "rmse")) for j in JOINT_NAMES}
                       for m in MODELS}
    return out


def tracking_rms(metrics: Mapping[str, Any]) -> dict[str, float | None]:
    """Return joint -> tracking RMS (deg) over the move."""
    return {j: _finite(_get(metrics, "move", "tracking", j, "rms_deg")) for j in JOINT_NAMES}


def saturation(metrics: Mapping[str, Any]) -> dict[str, dict[str, float | None]]:
    """Return model -> joint -> saturated fraction of the prediction over the move (if the report has it)."""
    return {m: {j: _finite(_get(metrics, "move", "saturated_fraction", m, j)) for j in JOINT_NAMES}
            for m in MODELS}


def seed_result(seed: int, metrics_by_ff: Mapping[str, Mapping[str, Any] | None],
                exit_codes: Mapping[str, int], notes: Sequence[str] = ()) -> SeedResult:
    """Combine one seed's three runs (``metrics_by_ff[ff]`` None where that run has no report)."""
    base = metrics_by_ff.get("none")
    empty: dict[str, dict[str, float | None]] = {m: {j: None for j in JOINT_NAMES} for m in MODELS}
    rmse = input_rmse(base) if base is not None else {k: dict(empty) for k in METHODS}
    nothing: dict[str, float | None] = {j: None for j in JOINT_NAMES}
    track = {ff: (tracking_rms(met) if met is not None else dict(nothing))
             for ff, met in ((ff, metrics_by_ff.get(ff)) for ff in FEEDFORWARDS)}
    sat = saturation(base) if base is not None else dict(empty)
    return SeedResult(seed, rmse, track, dict(exit_codes), sat, tuple(notes))


def aggregate(results: Sequence[SeedResult]) -> dict[str, Any]:
    """Intervals per method/model/joint and per feedforward/joint, and the per-joint verdicts."""
    if not results:
        raise StudyError("the study has no seed results")
    agg: dict[str, Any] = {"input_rmse": {}, "tracking_rms_deg": {}, "verdict": {}}
    for method in METHODS:
        agg["input_rmse"][method] = {}
        agg["verdict"][method] = {}
        for m in MODELS:
            agg["input_rmse"][method][m] = {}
            for j in JOINT_NAMES:
                vals = [r.input_rmse[method][m][j] for r in results]
                finite = [v for v in vals if v is not None]
                agg["input_rmse"][method][m][j] = interval(finite).as_dict() if finite else None
        for j in JOINT_NAMES:
            agg["verdict"][method][j] = verdict(agg["input_rmse"][method]["fem"][j],
                                                agg["input_rmse"][method]["dbm"][j])
    for ff in FEEDFORWARDS:
        agg["tracking_rms_deg"][ff] = {}
        for j in JOINT_NAMES:
            finite = [v for v in (r.tracking_rms[ff][j] for r in results) if v is not None]
            agg["tracking_rms_deg"][ff][j] = interval(finite).as_dict() if finite else None
    return agg


def verdict(fem: Mapping[str, Any] | None, dbm: Mapping[str, Any] | None) -> str:
    """``fem`` / ``dbm`` when that model's interval lies wholly below the other's, else ``unresolved``."""
    if not fem or not dbm or fem.get("n", 0) < 2 or dbm.get("n", 0) < 2:
        return "unresolved"
    if fem["ci_high"] < dbm["ci_low"]:
        return "fem"
    if dbm["ci_high"] < fem["ci_low"]:
        return "dbm"
    return "unresolved"


def conclusion(agg: Mapping[str, Any], method: str = "measured") -> str:
    """One sentence: which model predicts each joint's applied input better, where that is resolved."""
    v = agg["verdict"][method]
    won = {m: [j for j in JOINT_NAMES if v[j] == m] for m in MODELS}
    open_ = [j for j in JOINT_NAMES if v[j] == "unresolved"]
    parts = []
    for m in MODELS:
        if won[m]:
            parts.append(f"the {m.upper()} predicts the applied input better on {', '.join(won[m])}")
    if open_:
        parts.append(f"the 95 % intervals overlap on {', '.join(open_)} (no winner claimed there)")
    label = METHODS[method][1]
    return f"Input prediction {label}: " + "; ".join(parts) + "."


def _fmt(iv: Mapping[str, Any] | None, digits: int = 2) -> str:
    if not iv:
        return "—"
    lo, hi = iv["ci_low"], iv["ci_high"]
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return f"{iv['mean']:.{digits}f} (n = 1)"
    return f"{iv['mean']:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def report_markdown(config: Mapping[str, Any], results: Sequence[SeedResult], agg: Mapping[str, Any],
                    figures: Sequence[str] = ()) -> str:
    """Return the study's ``report.md``."""
    lines = ["# FEM vs DBM across seeds", ""]
    lines.append(f"Rig `{config.get('rig')}`, seeds {', '.join(str(r.seed) for r in results)} "
                 f"(K = {len(results)}), plant `{config.get('plant', 'physics')}`. Each seed: the "
                 "identification experiment on that seed's rig, the SRIV fit, then the paper's move "
                 "with feedforward none, fem and dbm. Values: mean [95 % Student-t interval] over the seeds.")
    lines.append("")
    lines.append("## Conclusion")
    lines.append("")
    lines.append(conclusion(agg, "measured"))
    lines.append("")
    lines.append(conclusion(agg, "plan"))
    lines.append("")
    lines.append("A winner is claimed only where the two models' 95 % intervals do not overlap.")
    for method, (_, label) in METHODS.items():
        lines += ["", f"## Input-prediction RMSE (u), {label}", "",
                  "| joint | FEM | DBM | verdict |", "|---|---|---|---|"]
        for j in JOINT_NAMES:
            lines.append(f"| {j} | {_fmt(agg['input_rmse'][method]['fem'][j])} | "
                         f"{_fmt(agg['input_rmse'][method]['dbm'][j])} | {agg['verdict'][method][j]} |")
    lines += ["", "## Tracking RMS over the move (deg), by feedforward", "",
              "| joint | " + " | ".join(FEEDFORWARDS) + " |", "|---|" + "---|" * len(FEEDFORWARDS)]
    for j in JOINT_NAMES:
        cells = " | ".join(_fmt(agg["tracking_rms_deg"][ff][j]) for ff in FEEDFORWARDS)
        lines.append(f"| {j} | {cells} |")
    lines += ["", "## Per seed", "",
              "| seed | exit none/fem/dbm | FEM RMSE measured (u) | DBM RMSE measured (u) | notes |",
              "|---|---|---|---|---|"]
    for r in results:
        fem = " / ".join(_num(r.input_rmse["measured"]["fem"][j]) for j in JOINT_NAMES)
        dbm = " / ".join(_num(r.input_rmse["measured"]["dbm"][j]) for j in JOINT_NAMES)
        codes = "/".join(str(r.exit_codes.get(ff, "—")) for ff in FEEDFORWARDS)
        lines.append(f"| {r.seed} | {codes} | {fem} | {dbm} | {'; '.join(r.notes)} |")
    if figures:
        lines += ["", "## Figures", ""] + [f"![{Path(f).stem}]({f})" for f in figures]
    lines.append("")
    return "\n".join(lines)


def _num(x: float | None) -> str:
    return "—" if x is None else f"{x:.2f}"


def study_json(config: Mapping[str, Any], results: Sequence[SeedResult],
               agg: Mapping[str, Any]) -> dict[str, Any]:
    """Return the machine-readable study (``study.json``; strict JSON: no NaN or infinity)."""
    doc = {"format": "armlab-study/1", "config": dict(config), "confidence": CONFIDENCE,
           "seeds": [{"seed": r.seed, "input_rmse": r.input_rmse, "tracking_rms_deg": r.tracking_rms,
                      "exit_codes": r.exit_codes, "saturated_fraction": r.saturation, "notes": list(r.notes)}
                     for r in results],
           "aggregate": agg,
           "conclusion": {m: conclusion(agg, m) for m in METHODS}}
    return _strict(doc)


def _strict(x: Any) -> Any:
    """Replace non-finite floats by None so the document is strict JSON."""
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, Mapping):
        return {str(k): _strict(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_strict(v) for v in x]
    return x


def plot(agg: Mapping[str, Any], out_dir: Path) -> list[str]:
    """Bar charts with 95 % intervals: input RMSE by method and model; tracking by feedforward."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    files = []
    x = np.arange(len(JOINT_NAMES))
    fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    for ax, (method, (_, label)) in zip(axes, METHODS.items(), strict=True):
        for i, m in enumerate(MODELS):
            ivs = [agg["input_rmse"][method][m][j] for j in JOINT_NAMES]
            _bars(ax, x + (i - 0.5) * 0.38, ivs, 0.38, m.upper())
        ax.set_title(label, fontsize=9)
        ax.set_xticks(x, JOINT_NAMES)
        ax.set_ylabel("input RMSE (u)")
        ax.legend()
    fig.tight_layout()
    name = "fig_input_rmse.png"
    fig.savefig(out_dir / name, dpi=110)
    plt.close(fig)
    files.append(name)
    fig, ax = plt.subplots(figsize=(7, 4))
    for i, ff in enumerate(FEEDFORWARDS):
        ivs = [agg["tracking_rms_deg"][ff][j] for j in JOINT_NAMES]
        _bars(ax, x + (i - 1) * 0.27, ivs, 0.27, f"feedforward {ff}")
    ax.set_xticks(x, JOINT_NAMES)
    ax.set_ylabel("tracking RMS (deg)")
    ax.legend()
    fig.tight_layout()
    name = "fig_tracking_rms.png"
    fig.savefig(out_dir / name, dpi=110)
    plt.close(fig)
    files.append(name)
    return files


def _bars(ax: Any, xs: Any, ivs: Sequence[Mapping[str, Any] | None], width: float, label: str) -> None:
    means = [iv["mean"] if iv else 0.0 for iv in ivs]
    lo = [max(iv["mean"] - iv["ci_low"], 0.0) if iv and math.isfinite(iv["ci_low"]) else 0.0 for iv in ivs]
    hi = [max(iv["ci_high"] - iv["mean"], 0.0) if iv and math.isfinite(iv["ci_high"]) else 0.0 for iv in ivs]
    ax.bar(xs, means, width, yerr=[lo, hi], capsize=3, label=label)
