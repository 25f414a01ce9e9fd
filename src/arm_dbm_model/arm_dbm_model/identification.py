"""Identification of the DBM models from data, as a function: :func:`identify` (section 5).

``identify(series, options) -> Identification``: per joint the SRIV structure search
(:func:`arm_dbm_model.search.structure_search`, YIC/R_T^2 selection, or a fixed ``[n m d]``),
optionally in the deviation form with the input operating point u0 and the state-dependent input
offset u_g(q) (:mod:`arm_dbm_model.opinput`), a pole fixed at z = 1 (:mod:`arm_dbm_model.integrator`)
and Table 2's SDP layout (:func:`arm_dbm_model.sdp_estimation.sdp_fit`); the sanity checks
(:func:`arm_dbm_model.opinput.sanity_flags`: a pole outside the unit circle, the step-test speed
against eq. 19's no-load speed). The result holds the models (the :class:`ModelSet` that
:func:`arm_dbm_model.models_io.save_models` writes), every joint's fit and statistics
(:class:`JointFit`: R_T^2, YIC, the ranked search, u0, flags) and the text rendering
``dbm_identify`` prints. :func:`write_figure` draws the Fig. 7-style figure.

``dbm_identify`` (:mod:`arm_dbm_model.identify_cli`) parses its arguments, reads a CSV or a bag
and calls :func:`identify`; ``identify`` of arm_supervisor calls it on the experiment's samples.
The data types and the checks are in :mod:`arm_dbm_model.identification_data` (re-exported here).

This module knows nothing of ROS.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from arm_description.interfaces import JOINT_NAMES

from .identification_data import (
    MAX_DELAY,
    MAX_ORDER,
    MIN_SAMPLES,
    TOOL,
    Identification,
    IdentificationError,
    IdentifyOptions,
    JointFit,
    Namer,
    Series,
    check_inputs,
    check_joints,
    check_series,
)
from .integrator import angle_rt2, integrate_result, velocity_data, velocity_search
from .models_io import JointModels, ModelSet, load_models
from .opinput import (
    OperatingInput,
    eq19_speed,
    gravity_angles,
    gravity_regressors,
    operating_input,
    sanity_flags,
    terms_from_fit,
)
from .sdp import SDPTermSpec
from .sdp_estimation import SDPResult, sdp_fit
from .search import NoAdmissibleError, SearchResult, candidates, structure_search
from .sriv import DataError, SrivResult, operating_point, sriv
from .tf import ModelError

FloatArray = np.ndarray[Any, np.dtype[np.float64]]

__all__ = [
    "MAX_DELAY", "MAX_ORDER", "MIN_SAMPLES", "Identification", "IdentificationError", "IdentifyOptions",
    "JointFit", "Series", "check_inputs", "check_joints", "check_series", "eq19_speeds", "identify",
    "sdp_terms_for", "write_figure",
]


def sdp_terms_for(
    joint: str, name: Namer = str
) -> tuple[tuple[int, int, int], list[SDPTermSpec], list[SDPTermSpec]]:
    """Return the SDP layout (structure and state terms) of Table 2's model of ``joint``."""
    table = load_models()
    mdl = table.joints[joint].sdp if joint in table.joints else None
    if mdl is None:
        raise IdentificationError(
            f"{name('sdp')}: no SDP layout known for joint {joint!r} (Table 2 has {sorted(table.joints)})"
        )
    a = [SDPTermSpec(p.state, p.powers) for p in mdl.a]
    b = [SDPTermSpec(p.state, p.powers) for p in mdl.b]
    return mdl.structure, a, b


def eq19_speeds(arm_file: str = "", name: Namer = str) -> dict[str, float]:
    """Eq. 19's no-load speed per unit u (deg/s) of every joint of the arm file (default: shipped)."""
    from arm_description.params import ParameterError, load_arm

    try:
        arm = load_arm(arm_file or None)
    except (ParameterError, OSError) as exc:
        raise IdentificationError(f"{name('arm_file')}: {exc}") from None
    return {n: eq19_speed(m.gain, m.damping, arm.supply_voltage) for n, m in zip(arm.joint_names, arm.motors)}


def _linear_fit(
    joint: str, u: FloatArray, y: FloatArray, opts: IdentifyOptions, dt: float, integ: bool,
    exo_for: Callable[[int], list[FloatArray] | None], has_exo: bool, say: Callable[[str], None],
    name: Namer,
) -> tuple[SrivResult, SearchResult | None]:
    """Fit the linear model of one joint: fixed structure or search, with or without the pole at 1."""
    form = opts.form
    offset = opts.use_offset
    if integ:
        say("integrator: a pole fixed at z = 1, SRIV on the velocity v_k = y_k - y_{k-1} "
            "(the table's [n m d] and parameters are the velocity model's, n = n' + 1)")
    sr: SearchResult | None = None
    if integ and opts.structure is not None:
        n_s, m_s, d_s = opts.structure
        if n_s < 1:
            raise IdentificationError(
                f"{name('structure')} {n_s} {m_s} {d_s}: {name('integrator')} needs n >= 1")
        uv, v = velocity_data(u, y)
        ex = exo_for(d_s)
        ex_v = None if ex is None else [r[..., 1:] for r in ex]
        res = integrate_result(sriv(uv, v, (n_s - 1, m_s, d_s), sample_time=dt, form="absolute",
                                    offset=True, exo=ex_v))
        say(f"fixed structure {list(res.structure)}: velocity R_T^2 {res.rt2:.4f}  YIC {res.yic:.3f}")
    elif integ:
        try:
            sr = velocity_search(u, y, opts.max_n, range(1, opts.max_m + 1),
                                 range(opts.min_delay, opts.max_delay + 1),
                                 exo_for=exo_for if has_exo else None, sample_time=dt, kappa=opts.kappa)
        except NoAdmissibleError as exc:
            raise IdentificationError(f"joint {joint!r}: {exc}") from None
        say(sr.table(opts.top))
        res = integrate_result(sr.best)
        n_c, m_c, d_c = res.structure
        say(f"chosen: {[n_c, m_c, d_c]} (velocity [{n_c - 1} {m_c} {d_c}] and the pole at 1; "
            f"residual variance within (1 + {opts.kappa:g}) of the best, then the most negative YIC)")
    elif opts.structure is not None:
        res = sriv(u, y, tuple(opts.structure), sample_time=dt, form=form,
                   offset=offset, exo=exo_for(opts.structure[2]))
        say(f"fixed structure {list(res.structure)}: R_T^2 {res.rt2:.4f}  YIC {res.yic:.3f}  "
            f"AIC {res.aic:.3f}  theta {np.round(res.model.theta, 6).tolist()}  se {res.se.tolist()}")
    else:
        cands = candidates(range(1, opts.max_n + 1), range(1, opts.max_m + 1),
                           range(opts.min_delay, opts.max_delay + 1))
        # u_g at each candidate's own lag d: the chosen fit is the one used (no refit).
        try:
            sr = structure_search(u, y, cands, sample_time=dt, kappa=opts.kappa, form=form,
                                  offset=offset, exo=exo_for if has_exo else None)
        except NoAdmissibleError as exc:
            raise IdentificationError(f"joint {joint!r}: {exc}") from None
        say(sr.table(opts.top))
        res = sr.best
        say(f"chosen: {list(res.structure)} (residual variance within (1 + {opts.kappa:g}) of the "
            "best, then the most negative YIC)")
    return res, sr


def _fit_joint(
    joint: str, u: FloatArray, y: FloatArray, opts: IdentifyOptions, dt: float, names: list[str],
    q_all: dict[str, FloatArray], speed: float | None, say: Callable[[str], None], name: Namer,
) -> JointFit:
    """Identify one joint (the body of :func:`identify`)."""
    form, offset = opts.form, opts.use_offset
    y0 = operating_point(u, y) if form == "deviation" else 0.0
    say(f"== {joint}: {u.size} samples, " + (
        f"deviation form: y - y0, y0 = {y0:.4f} deg (angle at the first non-zero input)"
        + (", offset estimated (input operating point u0)" if offset else "")
        if form == "deviation" else "absolute angles (--absolute)"))
    angles = gravity_angles(joint, names, opts.coordinates) if joint in opts.gravity else []
    if angles:
        say(f"state-dependent input offset u_g: cos, sin of the angles of {angles}")

    def exo_for(d: int, angles: list[str] = angles) -> list[FloatArray] | None:
        return [gravity_regressors(q_all, angles, d)[0]] if angles else None

    integ = joint in opts.integrator
    try:
        res, sr = _linear_fit(joint, u, y, opts, dt, integ, exo_for, bool(angles), say, name)
    except (DataError, ModelError) as exc:
        raise IdentificationError(f"joint {joint!r}: {exc}") from None
    stats: dict[str, Any] = {
        "rt2": round(res.rt2, 6), "yic": round(res.yic, 4), "aic": round(res.aic, 4),
        "a_se": res.a_se, "b_se": res.b_se, "sigma2": res.sigma2, "n_samples": res.n_samples,
        "method": "sriv", "y0": [round(y0, 6)],
    }
    if integ:  # rt2: the angle model's on the angle record, as for every joint
        stats["rt2"] = round(angle_rt2(res, u, y, y0, exo_for(res.structure[2])), 6)
        stats["rt2_velocity"] = round(res.rt2, 6)
        stats["integrator"] = True
        say(f"angle model R_T^2 {stats['rt2']:.4f} (velocity fit {res.rt2:.4f})")
        stats["a_se"] = res.se[: res.model.n - 1].tolist()
        stats["b_se"] = res.se[res.model.n - 1 : res.model.n - 1 + res.model.m].tolist()
    if not stats["a_se"]:  # no free a (n = 0, or the pole at 1 alone): the models file has no empty lists
        del stats["a_se"]
    op: OperatingInput | None = None
    if offset and res.u0:
        stats["u0"] = [round(v, 6) for v in res.u0]
        if angles:
            labels = gravity_regressors(q_all, angles, 1)[1]
            stats["u_g_terms"] = terms_from_fit(res.model, res.exo_coef, res.exo_se, labels)
        op = operating_input(joint, res.model, stats)
        assert op is not None
        say(f"input operating point: u0 = {op.u0:.4g}"
            + "".join(f", {t.coeff:+.4g}({t.se:.2g}) {t.fn}(q_{t.angle})" for t in op.terms))
    flags, checks = sanity_flags(joint, res.model, speed)
    if "speed_ratio" in checks:
        say(f"step test: {checks['step_speed']:.4g} deg/s per unit u, eq. 19 no-load "
            f"{checks['eq19_speed']:.4g} (ratio {checks['speed_ratio']:.3f})")
    say(f"largest pole modulus {checks['max_pole']:.6f}")
    for f in flags:
        say(f"warning: {f}")
    stats["checks"] = {k: round(float(v), 6) for k, v in checks.items()}
    if flags:
        stats["flags"] = flags
    jm = JointModels(linear=res.model, linear_stats=stats)
    u_dev = u - op.u0 - (op.u_g(q_all, u.size) if op.terms else 0.0) if op is not None else u
    fit = JointFit(joint=joint, u=u, y=y, y0=y0, result=res, search=sr, models=jm, operating=op,
                   flags=list(flags), checks=dict(checks), gravity_angles=list(angles), integrator=integ,
                   simulated=res.model.simulate_data(u_dev, y - y0),
                   label=f"linear {list(res.structure)}, R_T^2 = {res.rt2:.3f}")
    if opts.sdp:
        structure, a_t, b_t = sdp_terms_for(joint, name)
        try:
            sres: SDPResult = sdp_fit(u, y, structure, a_t, b_t, sample_time=dt, form=form)
        except (DataError, ModelError) as exc:
            raise IdentificationError(f"joint {joint!r}: SDP: {exc}") from None
        fit.sdp_warnings = [f"joint {joint!r}: SDP: {w}" for w in sres.warnings]
        fit.sdp = sres
        jm.sdp = sres.model
        jm.sdp_stats = {
            "rt2": round(sres.rt2, 6), "se": sres.se.tolist(), "condition": sres.condition,
            "sigma2": sres.sigma2, "n_samples": sres.n_samples, "method": "ls-iv-oe", "y0": [round(y0, 6)],
        }
        say(f"SDP {list(structure)}: R_T^2 {sres.rt2:.4f}, condition {sres.condition:.3g}, coefficients "
            f"{np.array2string(sres.model.coeff_vector, precision=4)}")
        fit.simulated = sres.model.simulate_data(u, y - y0)
        fit.label = f"SDP {list(structure)}, R_T^2 = {sres.rt2:.3f}"
    return fit


def identify(
    series: Series, options: IdentifyOptions | None = None, log: Callable[[str], None] | None = None,
    names: Mapping[str, str] | None = None,
) -> Identification:
    """Identify the DBM models of every joint of ``series`` (module docstring).

    ``log`` gets every line of the text rendering as it is produced (``print`` shows progress);
    the whole text is :attr:`Identification.text`. ``names``: how the caller spells the options in
    error messages (``dbm_identify`` passes its flags; default: the field names). Raises
    :class:`IdentificationError` for bad options or data (nothing is written anywhere).
    """
    opts = options or IdentifyOptions()
    name: Namer = (lambda key: names.get(key, key)) if names else str
    check_inputs(opts, series.sample_time, series.skip, name)
    lines: list[str] = []

    def say(text: str) -> None:
        lines.append(text)
        if log is not None:
            log(text)

    data = {j: (np.ascontiguousarray(u, dtype=np.float64), np.ascontiguousarray(y, dtype=np.float64))
            for j, (u, y) in series.joints.items()}
    check_joints(list(data), "the data")
    if series.skip:
        data = {j: (u[series.skip :], y[series.skip :]) for j, (u, y) in data.items()}
        say(f"skipping the first {series.skip} samples (the transient into the excitation band)")
    for j, (u, y) in data.items():
        check_series(j, u, y)
    for key, wanted in (("integrator", opts.integrator), ("gravity", opts.gravity)):
        unknown = [g for g in wanted if g not in data]
        if unknown:
            raise IdentificationError(
                f"{name(key)}: joints {unknown} are not in the data (has {sorted(data)})")
    if opts.coordinates == "motor":
        if sorted(data) != sorted(JOINT_NAMES):
            raise IdentificationError(
                f"{name('coordinates')} motor needs all of {list(JOINT_NAMES)}, got {sorted(data)}")
        order = list(data)
        ys = ModelSet({}, series.sample_time, coordinates="motor").to_model_coordinates(
            np.stack([data[j][1] for j in order], axis=1), order)
        data = {j: (data[j][0], ys[:, c]) for c, j in enumerate(order)}
        say("motor coordinates: y = the absolute angle each motor drives (q = th2+th3 for the elbow ...)")
    speeds = eq19_speeds(opts.arm_file, name) if opts.speed_check else {}
    # base first: gravity_angles takes the joints after a joint as the distal ones
    names_ = [j for j in JOINT_NAMES if j in data] + [j for j in data if j not in JOINT_NAMES]
    q_all = {j: data[j][1] for j in names_}
    fits = {j: _fit_joint(j, u, y, opts, series.sample_time, names_, q_all, speeds.get(j), say, name)
            for j, (u, y) in data.items()}
    models = ModelSet(
        {j: f.models for j, f in fits.items()}, series.sample_time, form=opts.form,
        coordinates=opts.coordinates,
        provenance={"source": series.source, "tool": TOOL,
                    "created": datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ")},
    )
    return Identification(models=models, joints=fits, lines=lines, sample_time=series.sample_time)


def write_figure(result: Identification, path: str | Path) -> None:
    """Write the Fig. 7-style figure: per joint the data, the simulated model and the input.

    Raises OSError or ValueError when the file cannot be written (e.g. an unknown extension).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    J = len(result.joints)
    fig, axes = plt.subplots(
        2, J, figsize=(5 * J, 5), squeeze=False, sharex="col", gridspec_kw={"height_ratios": [3, 1]}
    )
    dt = result.sample_time
    for c, (j, f) in enumerate(result.joints.items()):
        t = np.arange(f.y.size) * dt
        ax = axes[0, c]
        ax.plot(t, f.y, ".", ms=2, color="k", label="data")
        ax.plot(t, f.simulated + f.y0, "-", lw=1, color="C3", label=f.label)
        ax.set_title(f"{j} (model output + operating point {f.y0:.2f} deg)" if f.y0 else j, fontsize=9)
        ax.set_ylabel("joint angle (deg)")
        ax.legend(loc="best", fontsize=8)
        axes[1, c].step(t, f.u, where="post", lw=0.8)
        axes[1, c].set_ylabel("u (normalized)")
        axes[1, c].set_xlabel("time (s)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
