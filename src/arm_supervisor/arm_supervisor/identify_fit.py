"""The fit step of ``identify``: the experiment's samples -> models file, figure and report (ROS-free).

:func:`fit_experiment` writes the samples as ``OUT/identification_data.csv`` (a data product: u =
the applied input of :data:`arm_supervisor.runio.APPLIED_U_CONVENTION`, y = measured angle in
degrees, at full precision, so that ``dbm_identify`` on it reproduces the models file), identifies
the DBM models with :func:`arm_dbm_model.identification.identify` on the same arrays (from the
fit start, with the operating point u0, and u_g(q) with the pole fixed at 1 for the gravity-aware
joints), writes the models file, the Fig. 7-style figure (``OUT/fig7.png``) and ``OUT/report.md``
(:func:`write_report`, from the returned :class:`~arm_dbm_model.identification.Identification`).
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from arm_dbm_model.identification import (
    Identification,
    IdentificationError,
    IdentifyOptions,
    Series,
    identify,
    write_figure,
)
from arm_dbm_model.models_io import save_models
from arm_dbm_model.sriv import DataError
from arm_dbm_model.tf import ModelError
from arm_description.interfaces import JOINT_NAMES

#: Fewest samples the fit needs after the fit start.
MIN_FIT_SAMPLES = 200
CSV_NAME = "identification_data.csv"


class FitError(ValueError):
    """The identification failed (bad data for the fit); the message says why."""


@dataclass(frozen=True)
class FitSettings:
    """What the fit step needs of ``identify``'s configuration."""

    out: Path
    models_out: Path
    sample_time: float
    sdp: bool = False
    coordinates: str = "motor"
    gravity_joints: tuple[str, ...] = ()
    arm_file: str = ""


def write_identification_csv(u: np.ndarray, y: np.ndarray, out: Path) -> Path:
    """Write u (applied) and y (deg) as CSV, every value exactly (``%.17g`` round-trips a double)."""
    header = ",".join([f"u_{j}" for j in JOINT_NAMES] + [f"y_{j}" for j in JOINT_NAMES])
    np.savetxt(out, np.hstack([u, y]), delimiter=",", header=header, comments="", fmt="%.17g")
    return out


def run_fit(u: np.ndarray, y: np.ndarray, models_out: Path, figure: Path, dt: float, sdp: bool,
            coordinates: str = "joint", skip: int = 0, gravity: Sequence[str] = (),
            arm_file: str = "", integrator: Sequence[str] = (), source: str = "",
            log: Callable[[str], None] | None = print) -> Identification:
    """Identify the models of the four joints from ``u``/``y`` ([N, 4]); write the models file and figure.

    ``gravity``: joints with u_g(q); ``integrator``: joints fitted with the pole at z = 1 (the
    gravity-aware joints, whose u_g(q) a free denominator would absorb; arm_dbm_model.integrator).
    ``log`` gets the identification's text line by line. Raises :class:`FitError`.
    """
    # The joints in dbm_identify's order (it sorts a CSV's joints), so that dbm_identify on the
    # CSV written by write_identification_csv writes this very models file.
    cols = {j: c for c, j in enumerate(JOINT_NAMES)}
    series = Series({j: (u[:, cols[j]], y[:, cols[j]]) for j in sorted(JOINT_NAMES)}, sample_time=dt,
                    skip=int(skip), source=source)
    opts = IdentifyOptions(coordinates=coordinates, sdp=sdp, gravity=tuple(gravity),
                           integrator=tuple(integrator), arm_file=arm_file)
    try:
        result = identify(series, opts, log=log)
    except (IdentificationError, DataError, ModelError) as exc:
        raise FitError(f"the fit failed: {exc}") from None
    for fit in result.joints.values():  # the SDP fit's (the caller reports the sanity flags)
        for w in fit.sdp_warnings:
            print(f"warning: {w}", file=sys.stderr)
    save_models(result.models, models_out)
    write_figure(result, figure)
    return result


def fit_experiment(u: np.ndarray, y: np.ndarray, settings: FitSettings, skip: int,
                   trimmed_offset: Sequence[float] | np.ndarray | None, info: dict[str, Any],
                   say: Callable[[str], None]) -> Identification:
    """Write the data, fit from sample ``skip``, write models, figure and report; fill ``info``.

    Raises :class:`FitError` (or OSError when a file cannot be written).
    """
    n = int(u.shape[0])
    csv = write_identification_csv(u, y, settings.out / CSV_NAME)
    info["data_csv"] = str(csv)
    say(f"identification data: {csv} ({n} samples)")
    figure = settings.out / "fig7.png"
    settings.models_out.parent.mkdir(parents=True, exist_ok=True)
    if skip > n - MIN_FIT_SAMPLES:
        raise FitError(f"only {n - skip} samples after the joints entered their bands (from sample "
                       f"{skip}); more --samples needed")
    info["fit_start"] = skip
    info["gravity_joints"] = list(settings.gravity_joints)
    say(f"fitting from sample {skip}" + (" (every joint inside its band)" if skip else "")
        + f"; gravity-aware joints: {', '.join(settings.gravity_joints) or 'none'}")
    if trimmed_offset is not None:
        info["trimmed_offset"] = [round(float(v), 4) for v in trimmed_offset]
        say("trim phase: holding inputs at the band centre "
            + ", ".join(f"{n} {v:.2f}" for n, v in zip(JOINT_NAMES, trimmed_offset))
            + " u (the PRBS offsets from there on)")
    result = run_fit(u, y, settings.models_out, figure, settings.sample_time, settings.sdp,
                     settings.coordinates, skip=skip, gravity=settings.gravity_joints,
                     arm_file=settings.arm_file, integrator=settings.gravity_joints, source=f"CSV {csv.name}")
    info["models"] = str(settings.models_out)
    info["figure"] = str(figure)
    info["warnings"] = list(result.flags)
    for w in info["warnings"]:
        say(f"warning: {w}")
    say(f"models: {settings.models_out}")
    say(f"figure: {figure}")
    say(f"report: {write_report(settings.out, info, result)}")
    return result


def write_report(out: Path, info: dict[str, Any], fit: Identification) -> Path:
    """``OUT/report.md``: what ran, the excitation per joint, the ranked models, the figure."""
    lines = ["# Identification run (section 5): multi-level PRBS on all joints", ""]
    warnings = fit.flags
    if warnings:
        lines += ["**Sanity checks failed** (the models are written, flagged in the models file):", ""]
        lines += [f"* warning: {w}" for w in warnings] + [""]
    exp = info.get("experiment", {})
    lines += [f"* plant: {info.get('plant')}",
              f"* samples: {info.get('samples_done')} of {exp.get('n_samples')} at "
              f"{exp.get('sample_time')} s, "
              f"PRBS seed {exp.get('seed')}, balanced blocks of {exp.get('balance_block')} clock periods, "
              f"guard look-ahead {exp.get('lookahead')} s, margin {exp.get('margin_deg')} deg",
              f"* wall time of the experiment: {info.get('wall_time_s')} s (lockstep when simulated)",
              f"* bag: `{info.get('bag', '')}`; data: `{info.get('data_csv', '')}` (u = applied input of "
              "sample k, the effort of the next /joint_states; y = angle in degrees)",
              f"* fit from sample {info.get('fit_start', 0)} (the transient from the release pose into the "
              "bands, and the trim phase, left out); gravity-aware joints (u_g(q), pole fixed at 1): "
              f"{', '.join(info.get('gravity_joints', [])) or 'none'}",
              f"* models: `{info.get('models', '')}`", ""]
    lines += ["| joint | levels (u) | clock | offset (u) | band (deg) | θ range (deg) | u range | guarded |",
              "|---|---|---:|---:|---|---|---|---:|"]
    for j, name in enumerate(JOINT_NAMES):
        ex = exp.get("joints", [{}] * 4)[j]
        sm = info.get("summary", {}).get(name)
        if not sm:
            continue
        lines.append(
            f"| {name} | {', '.join(f'{v:g}' for v in ex.get('levels', []))} | {ex.get('clock')} | "
            f"{ex.get('offset', 0.0):.1f} | {sm['band_deg'][0]:.0f} .. {sm['band_deg'][1]:.0f} | "
            f"{sm['theta_min_deg']:.1f} .. {sm['theta_max_deg']:.1f} | "
            f"{sm['u_min']:.1f} .. {sm['u_max']:.1f} | "
            f"{100 * sm['guard_fraction']:.1f} % |")
    lines += ["", "## dbm_identify (ranked structures per joint, chosen model, SDP fit)", "", "```",
              fit.text.strip(), "```", "", "![Fig. 7](fig7.png)", ""]
    path = out / "report.md"
    path.write_text("\n".join(lines), encoding="utf-8")
    return path
