"""``ros2 run arm_dbm_model dbm_identify DATA --out models.yaml``: identify DBM models from data.

DATA is either

* a rosbag2 directory (or a single ``.mcap`` file) with ``/joint_states``: y = position in
  degrees, u = effort (the applied normalized input). Per the runtime protocol the effort of the
  message stamped t_k is the input applied during the previous interval [t_{k-1}, t_k), so
  u_k = effort of message k+1 (``--effort-timing previous``, default); ``current`` takes the
  effort of message k as u_k;
* a CSV file whose header has ``u_<joint>`` and ``y_<joint>`` columns (y in degrees, one row per
  sample; other columns such as ``t`` are ignored).

Deviation form (default; docs/DBM.md "Deviation form"): per experiment the models are fitted on
x = y - y0, y0 the angle at the first sample whose input is non-zero (the release angle; y[0]
when u[0] != 0), the reading of Table 2 the rig and the table2 plant follow, with an offset
nuisance parameter (``--no-offset`` drops it) that absorbs the noise of that one sample and gives
the input operating point u0 (written per model). ``--gravity JOINTS`` adds the state-dependent
input offset u_g(q) (:mod:`arm_dbm_model.opinput`) for those joints; ``--integrator JOINTS`` fits
those joints with a pole fixed at z = 1, SRIV on the velocity (:mod:`arm_dbm_model.integrator`:
with u_g(q) a free A is confounded with the gravity term). ``--absolute`` fits
the angles as they are (for comparison); the models file records ``form``. ``--skip N`` leaves out
the first N samples (the transient from the release pose into the excitation band).

Sanity checks (:func:`arm_dbm_model.opinput.sanity_flags`): a pole outside the unit circle and a
step-test speed more than 30 % off eq. 19's no-load speed (motor constants of ``--arm-file``, the
shipped arm by default; ``--no-speed-check`` skips it) are printed as warnings and written in the
model's ``flags``; ``--strict`` refuses to write a models file with an unstable model (exit 3).

For each joint it runs the SRIV structure search (or ``--structure n m d``), prints the ranked
table, optionally fits the SDP model (``--sdp``: the state terms of Table 2's model of that
joint, structure from Table 2), writes the models file (``--out``) and a Fig. 7-style figure
(``--figure``: data, simulated model, input).

Exit status: 0 success; 2 usage or data error (``error: ...`` on stderr, nothing written);
3 ``--strict`` and an unstable model (nothing written).
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
from collections.abc import Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from arm_description.interfaces import JOINT_NAMES

from .integrator import angle_rt2, integrate_result, velocity_data, velocity_search
from .models_io import COORDINATES, DEFAULT_COORDINATES, JointModels, ModelSet, load_models, save_models
from .opinput import (
    OperatingInput,
    eq19_speed,
    gravity_angles,
    gravity_regressors,
    operating_input,
    sanity_flags,
    terms_from_fit,
)
from .sdp import SDPResult, SDPTermSpec, sdp_fit
from .search import KAPPA, NoAdmissibleError, candidates, structure_search
from .sriv import DataError, SrivResult, operating_point, sriv
from .tf import ModelError

MIN_SAMPLES = 50
#: Largest n and m (``--structure``, ``--max-n``, ``--max-m``) and delay (samples) accepted: the
#: paper's models have n <= 2, m = 1, d <= 4 and its search goes to [3, 3, 6].
MAX_ORDER = 10
MAX_DELAY = 50


class UsageError(Exception):
    """Bad arguments or data; printed as ``error: ...`` with exit status 2."""


class RefusedError(Exception):
    """``--strict``: a model failed a sanity check; printed as ``error: ...`` with exit status 3."""


def read_csv(path: Path, joints: Sequence[str] | None) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """``{joint: (u, y)}`` from a CSV with u_<joint>, y_<joint> columns."""
    try:
        with path.open(newline="") as fh:
            rows = list(csv.reader(fh))
    except (OSError, UnicodeDecodeError) as exc:
        raise UsageError(f"{path}: cannot read CSV ({exc})") from None
    if not rows:
        raise UsageError(f"{path}: empty file")
    header = [h.strip() for h in rows[0]]
    avail = sorted({h[2:] for h in header if h.startswith(("u_", "y_"))})
    want = list(joints) if joints else [j for j in avail if f"u_{j}" in header and f"y_{j}" in header]
    if not want:
        raise UsageError(f"{path}: no u_<joint>/y_<joint> column pairs in the header {header}")
    out = {}
    body = rows[1:]
    for j in want:
        cols = []
        for c in (f"u_{j}", f"y_{j}"):
            if c not in header:
                raise UsageError(f"{path}: missing column {c!r} (header: {header})")
            idx = header.index(c)
            vals = []
            for r, row in enumerate(body, 2):
                try:
                    vals.append(float(row[idx]))
                except (ValueError, IndexError):
                    raise UsageError(
                        f"{path}: line {r}, column {c!r}: not a number: "
                        f"{row[idx] if idx < len(row) else '<missing>'!r}"
                    ) from None
            cols.append(np.array(vals))
        out[j] = (cols[0], cols[1])
    return out


def read_bag(
    path: Path, joints: Sequence[str] | None, effort_timing: str
) -> tuple[dict[str, tuple[np.ndarray, np.ndarray]], float | None]:
    """``{joint: (u, y)}`` from /joint_states of a rosbag2 directory, and the median stamp step."""
    try:
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore
    except ImportError as exc:  # pragma: no cover
        raise UsageError(f"reading bags needs the 'rosbags' package: {exc}") from None
    store = get_typestore(Stores.ROS2_JAZZY)
    names: list[str] | None = None
    pos: list[list[float]] = []
    eff: list[list[float]] = []
    stamps: list[int] = []
    try:
        with AnyReader([path], default_typestore=store) as reader:
            conns = [c for c in reader.connections if c.topic == "/joint_states"]
            if not conns:
                topics = sorted({c.topic for c in reader.connections})
                raise UsageError(f"{path}: no /joint_states topic in the bag (topics: {topics})")
            for conn, _t, raw in reader.messages(connections=conns):
                msg: Any = reader.deserialize(raw, conn.msgtype)
                if names is None:
                    names = list(msg.name)
                if list(msg.name) != names:
                    raise UsageError(
                        f"{path}: /joint_states joint names change from {names} to {list(msg.name)}"
                    )
                if len(msg.position) != len(names) or len(msg.effort) != len(names):
                    raise UsageError(
                        f"{path}: a /joint_states message lacks position or effort for {names} "
                        "(effort must carry the applied input u)"
                    )
                pos.append([float(v) for v in msg.position])
                eff.append([float(v) for v in msg.effort])
                stamps.append(int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec))
    except UsageError:
        raise
    except Exception as exc:  # rosbags raises several types for unreadable or truncated bags
        raise UsageError(f"{path}: cannot read the bag ({type(exc).__name__}: {exc})") from None
    if names is None:
        raise UsageError(f"{path}: /joint_states has no messages")
    P = np.degrees(np.array(pos))
    E = np.array(eff)
    if effort_timing == "previous":
        P, E = P[:-1], E[1:]
    want = list(joints) if joints else names
    out = {}
    for j in want:
        if j not in names:
            raise UsageError(f"{path}: joint {j!r} not in /joint_states (has {names})")
        c = names.index(j)
        out[j] = (E[:, c], P[:, c])
    step = float(np.median(np.diff(stamps))) * 1e-9 if len(stamps) > 1 else None
    return out, step


def check_series(joint: str, u: np.ndarray, y: np.ndarray) -> None:
    """Precise errors for unusable series."""
    if u.size < MIN_SAMPLES:
        raise UsageError(f"joint {joint!r}: too short: {u.size} samples (need at least {MIN_SAMPLES})")
    for name, arr in (("u", u), ("y", y)):
        bad = np.flatnonzero(~np.isfinite(arr))
        if bad.size:
            raise UsageError(
                f"joint {joint!r}: {name} is NaN or infinite at sample {int(bad[0])} ({bad.size} bad samples)"
            )
    if np.ptp(u) == 0:
        raise UsageError(
            f"joint {joint!r}: constant input (u = {u[0]:g} in every sample): nothing to identify"
        )
    if np.ptp(y) == 0:
        raise UsageError(f"joint {joint!r}: constant output (y = {y[0]:g} deg in every sample)")


def check_args(args: argparse.Namespace) -> None:
    """Bounds of the numeric options (an absurd structure is refused before any data is read)."""
    if not (math.isfinite(args.dt) and args.dt > 0):
        raise UsageError(f"--dt: must be > 0, got {args.dt}")
    if args.structure is not None:
        n, m, d = args.structure
        if not (0 <= n <= MAX_ORDER and 1 <= m <= MAX_ORDER and 0 <= d <= MAX_DELAY):
            raise UsageError(
                f"--structure {n} {m} {d}: need 0 <= n <= {MAX_ORDER}, 1 <= m <= {MAX_ORDER}, "
                f"0 <= d <= {MAX_DELAY} (the paper's models are [2 1 1] .. [1 1 4])"
            )
    for opt, v, lo, hi in (("--max-n", args.max_n, 1, MAX_ORDER), ("--max-m", args.max_m, 1, MAX_ORDER),
                           ("--max-delay", args.max_delay, 0, MAX_DELAY), ("--top", args.top, 1, 10_000)):
        if not lo <= v <= hi:
            raise UsageError(f"{opt} {v}: must lie in {lo}..{hi}")
    if not 0 <= args.min_delay <= args.max_delay:
        raise UsageError(f"--min-delay {args.min_delay}: must lie in 0..--max-delay ({args.max_delay})")
    if not (math.isfinite(args.kappa) and 0 <= args.kappa <= 10):
        raise UsageError(f"--kappa {args.kappa}: must lie in 0..10")
    if args.skip < 0:
        raise UsageError(f"--skip: must be >= 0, got {args.skip}")


def check_joints(names: Sequence[str], where: str) -> None:
    """Refuse joint names that are not the arm's, listing the valid ones."""
    if not names:
        raise UsageError(f"{where}: no joint names given (valid names: {', '.join(JOINT_NAMES)})")
    bad = [j for j in names if j not in JOINT_NAMES]
    if bad:
        raise UsageError(
            f"{where}: {', '.join(repr(j) for j in bad)} not a joint of the arm "
            f"(valid names: {', '.join(JOINT_NAMES)})"
        )


def sdp_terms_for(joint: str) -> tuple[tuple[int, int, int], list[SDPTermSpec], list[SDPTermSpec]]:
    """Return the SDP layout (structure and state terms) of Table 2's model of ``joint``."""
    table = load_models()
    if joint not in table.joints or table.joints[joint].sdp is None:
        raise UsageError(
            f"--sdp: no SDP layout known for joint {joint!r} (Table 2 has {sorted(table.joints)})"
        )
    mdl = table.joints[joint].sdp
    assert mdl is not None
    a = [SDPTermSpec(p.state, p.powers) for p in mdl.a]
    b = [SDPTermSpec(p.state, p.powers) for p in mdl.b]
    return mdl.structure, a, b


def _figure(
    path: Path, results: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray, str, float]], dt: float
) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    J = len(results)
    fig, axes = plt.subplots(
        2, J, figsize=(5 * J, 5), squeeze=False, sharex="col", gridspec_kw={"height_ratios": [3, 1]}
    )
    for c, (j, (u, y, xh, label, y0)) in enumerate(results.items()):
        t = np.arange(y.size) * dt
        ax = axes[0, c]
        ax.plot(t, y, ".", ms=2, color="k", label="data")
        ax.plot(t, xh + y0, "-", lw=1, color="C3", label=label)
        ax.set_title(f"{j} (model output + operating point {y0:.2f} deg)" if y0 else j, fontsize=9)
        ax.set_ylabel("joint angle (deg)")
        ax.legend(loc="best", fontsize=8)
        axes[1, c].step(t, u, where="post", lw=0.8)
        axes[1, c].set_ylabel("u (normalized)")
        axes[1, c].set_xlabel("time (s)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def build_parser() -> argparse.ArgumentParser:
    """Build the command-line parser."""
    ap = argparse.ArgumentParser(prog="dbm_identify", description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "data", metavar="DATA", help="rosbag2 directory / .mcap file, or CSV with u_<joint>, y_<joint>"
    )
    ap.add_argument("--out", required=True, metavar="MODELS.yaml", help="models file to write")
    ap.add_argument("--dt", type=float, default=0.04, help="sample time, s (default 0.04)")
    ap.add_argument("--joints", help="comma-separated joints (default: all in the data)")
    ap.add_argument("--structure", nargs=3, type=int, metavar=("N", "M", "D"), help="fix [n m d] (no search)")
    ap.add_argument("--max-n", type=int, default=3, help="search: largest n (default 3)")
    ap.add_argument("--max-m", type=int, default=3, help="search: largest m (default 3)")
    ap.add_argument("--max-delay", type=int, default=6, help="search: largest delay (default 6)")
    ap.add_argument(
        "--coordinates", choices=COORDINATES, default=DEFAULT_COORDINATES,
        help="y = the DH joint angle (joint, default) or the angle the joint's motor drives "
        "(motor: q = [th1, th2, th2+th3, th2+th3+th4], needs all four joints; docs/DBM.md)",
    )
    ap.add_argument(
        "--min-delay", type=int, default=1,
        help="search: smallest delay (default 1: the input applied during [t_k, t_k+1) cannot move y_k)",
    )
    ap.add_argument("--kappa", type=float, default=KAPPA,
                    help=f"selection rule: residual variance within (1 + kappa) of the best, then the most "
                    f"negative YIC (default {KAPPA:g})")
    ap.add_argument("--no-offset", action="store_true",
                    help="deviation form without the offset nuisance parameter (no input operating point u0)")
    ap.add_argument("--gravity", default="", metavar="JOINTS",
                    help="comma-separated joints that get the state-dependent input offset u_g(q) (cos/sin "
                    "of the joint's own angle; default none)")
    ap.add_argument("--integrator", default="", metavar="JOINTS",
                    help="comma-separated joints fitted with a pole fixed at z = 1 (SRIV on the velocity "
                    "y_k - y_{k-1}; arm_dbm_model.integrator); default none")
    ap.add_argument("--skip", type=int, default=0, metavar="N",
                    help="leave out the first N samples (the transient from the release pose)")
    ap.add_argument("--arm-file", default="",
                    help="arm parameters for the eq. 19 speed check (default: shipped)")
    ap.add_argument("--no-speed-check", action="store_true", help="skip the eq. 19 step-speed check")
    ap.add_argument("--strict", action="store_true",
                    help="refuse (exit 3, nothing written) when a model has a pole outside the unit circle")
    ap.add_argument("--sdp", action="store_true", help="also fit SDP models (Table 2's state terms)")
    ap.add_argument("--figure", metavar="PATH", help="write a Fig. 7-style figure (PNG/PDF/SVG)")
    ap.add_argument(
        "--effort-timing",
        choices=("previous", "current"),
        default="previous",
        help="bags: effort of message k is u_{k-1} (previous, default) or u_k (current)",
    )
    ap.add_argument(
        "--absolute",
        action="store_true",
        help="fit absolute angles instead of deviations y - y0 from the operating point (default: deviation)",
    )
    ap.add_argument("--top", type=int, default=10, help="rows of the ranked table to print (default 10)")
    return ap


def run(argv: Sequence[str] | None = None) -> int:
    """Parse, identify, write; raises UsageError for bad input."""
    args = build_parser().parse_args(argv)
    check_args(args)
    joints = [j.strip() for j in args.joints.split(",") if j.strip()] if args.joints else None
    if args.joints is not None:
        check_joints(joints or [], "--joints")
    gravity = [j.strip() for j in args.gravity.split(",") if j.strip()]
    if gravity and args.absolute:
        raise UsageError("--gravity needs the deviation form (not --absolute)")
    if gravity and args.no_offset:
        raise UsageError("--gravity needs the offset (not --no-offset): u_g comes with a constant u0")
    data = Path(args.data)
    if not data.exists():
        raise UsageError(f"{data}: no such file or directory")
    if data.is_dir() or data.suffix == ".mcap":
        series, step = read_bag(data, joints, args.effort_timing)
        if step is not None and abs(step - args.dt) > 0.1 * args.dt:
            print(
                f"warning: the bag's stamps are {step:.4g} s apart but --dt is {args.dt:g} s", file=sys.stderr
            )
        source = f"rosbag2 {data.name} (/joint_states, effort timing {args.effort_timing})"
    else:
        series = read_csv(data, joints)
        source = f"CSV {data.name}"
    check_joints(list(series), "the data")
    if args.skip:
        series = {j: (u[args.skip :], y[args.skip :]) for j, (u, y) in series.items()}
        print(f"skipping the first {args.skip} samples (the transient into the excitation band)")
    for j, (u, y) in series.items():
        check_series(j, u, y)
    integ = [j.strip() for j in args.integrator.split(",") if j.strip()]
    if integ and args.absolute:
        raise UsageError("--integrator needs the deviation form (not --absolute)")
    unknown = [g for g in integ if g not in series]
    if unknown:
        raise UsageError(f"--integrator: joints {unknown} are not in the data (has {sorted(series)})")
    unknown = [g for g in gravity if g not in series]
    if unknown:
        raise UsageError(f"--gravity: joints {unknown} are not in the data (has {sorted(series)})")
    if args.coordinates == "motor":
        if sorted(series) != sorted(JOINT_NAMES):
            raise UsageError(f"--coordinates motor needs all of {list(JOINT_NAMES)}, got {sorted(series)}")
        names = list(series)
        ys = ModelSet({}, args.dt, coordinates="motor").to_model_coordinates(
            np.stack([series[j][1] for j in names], axis=1), names
        )
        series = {j: (series[j][0], ys[:, c]) for c, j in enumerate(names)}
        print("motor coordinates: y = the absolute angle each motor drives (q = th2+th3 for the elbow ...)")
    form = "absolute" if args.absolute else "deviation"
    offset = form == "deviation" and not args.no_offset
    speeds = {} if args.no_speed_check else _eq19_speeds(args.arm_file)
    # base first: gravity_angles takes the joints after a joint as the distal ones
    names = [j for j in JOINT_NAMES if j in series] + [j for j in series if j not in JOINT_NAMES]
    q_all = {j: series[j][1] for j in names}
    joint_models: dict[str, JointModels] = {}
    figs = {}
    all_flags: list[str] = []
    for j, (u, y) in series.items():
        y0 = operating_point(u, y) if form == "deviation" else 0.0
        print(
            f"== {j}: {u.size} samples, "
            + (
                f"deviation form: y - y0, y0 = {y0:.4f} deg (angle at the first non-zero input)"
                + (", offset estimated (input operating point u0)" if offset else "")
                if form == "deviation"
                else "absolute angles (--absolute)"
            )
        )
        angles = gravity_angles(j, names, args.coordinates) if j in gravity else []
        if angles:
            print(f"state-dependent input offset u_g: cos, sin of the angles of {angles}")

        def exo_for(d: int, angles: list[str] = angles) -> list[np.ndarray] | None:
            return [gravity_regressors(q_all, angles, d)[0]] if angles else None

        res: SrivResult
        try:
            if j in integ:
                print("integrator: a pole fixed at z = 1, SRIV on the velocity v_k = y_k - y_{k-1} "
                      "(the table's [n m d] and parameters are the velocity model's, n = n' + 1)")
            if j in integ and args.structure is not None:
                n_s, m_s, d_s = args.structure
                if n_s < 1:
                    raise UsageError(f"--structure {n_s} {m_s} {d_s}: --integrator needs n >= 1")
                uv, v = velocity_data(u, y)
                ex = exo_for(d_s)
                ex_v = None if ex is None else [r[..., 1:] for r in ex]
                res = integrate_result(sriv(uv, v, (n_s - 1, m_s, d_s), sample_time=args.dt, form="absolute",
                                            offset=True, exo=ex_v))
                print(f"fixed structure {list(res.structure)}: velocity R_T^2 {res.rt2:.4f}  "
                      f"YIC {res.yic:.3f}")
            elif j in integ:
                try:
                    sr = velocity_search(u, y, args.max_n, range(1, args.max_m + 1),
                                         range(args.min_delay, args.max_delay + 1),
                                         exo_for=exo_for if angles else None, sample_time=args.dt,
                                         kappa=args.kappa)
                except NoAdmissibleError as exc:
                    raise UsageError(f"joint {j!r}: {exc}") from None
                print(sr.table(args.top))
                res = integrate_result(sr.best)
                n_c, m_c, d_c = res.structure
                print(f"chosen: {[n_c, m_c, d_c]} (velocity [{n_c - 1} {m_c} {d_c}] and the pole at 1; "
                      f"residual variance within (1 + {args.kappa:g}) of the best, then the most negative "
                      "YIC)")
            elif args.structure is not None:
                res = sriv(u, y, tuple(args.structure), sample_time=args.dt, form=form,
                           offset=offset, exo=exo_for(args.structure[2]))
                print(
                    f"fixed structure {list(res.structure)}: R_T^2 {res.rt2:.4f}  YIC {res.yic:.3f}  "
                    f"AIC {res.aic:.3f}  theta {np.round(res.model.theta, 6).tolist()}  se {res.se.tolist()}"
                )
            else:
                cands = candidates(
                    range(1, args.max_n + 1),
                    range(1, args.max_m + 1),
                    range(args.min_delay, args.max_delay + 1),
                )
                # u_g at each candidate's own lag d: the chosen fit is the one used (no refit).
                try:
                    sr = structure_search(u, y, cands, sample_time=args.dt, kappa=args.kappa, form=form,
                                          offset=offset, exo=exo_for if angles else None)
                except NoAdmissibleError as exc:
                    raise UsageError(f"joint {j!r}: {exc}") from None
                print(sr.table(args.top))
                res = sr.best
                print(
                    f"chosen: {list(res.structure)} (residual variance within (1 + {args.kappa:g}) of the "
                    "best, then the most negative YIC)"
                )
        except (DataError, ModelError) as exc:
            raise UsageError(f"joint {j!r}: {exc}") from None
        stats: dict[str, Any] = {
            "rt2": round(res.rt2, 6),
            "yic": round(res.yic, 4),
            "aic": round(res.aic, 4),
            "a_se": res.a_se,
            "b_se": res.b_se,
            "sigma2": res.sigma2,
            "n_samples": res.n_samples,
            "method": "sriv",
            "y0": [round(y0, 6)],
        }
        if j in integ:  # rt2: the angle model's on the angle record, as for every joint
            stats["rt2"] = round(angle_rt2(res, u, y, y0, exo_for(res.structure[2])), 6)
            stats["rt2_velocity"] = round(res.rt2, 6)
            stats["integrator"] = True
            print(f"angle model R_T^2 {stats['rt2']:.4f} (velocity fit {res.rt2:.4f})")
            stats["a_se"] = res.se[: res.model.n - 1].tolist()
            stats["b_se"] = res.se[res.model.n - 1 : res.model.n - 1 + res.model.m].tolist()
        op: OperatingInput | None = None
        if offset and res.u0:
            stats["u0"] = [round(v, 6) for v in res.u0]
            if angles:
                labels = gravity_regressors(q_all, angles, 1)[1]
                stats["u_g_terms"] = terms_from_fit(res.model, res.exo_coef, res.exo_se, labels)
            op = operating_input(j, res.model, stats)
            assert op is not None
            print(f"input operating point: u0 = {op.u0:.4g}"
                  + ("".join(f", {t.coeff:+.4g}({t.se:.2g}) {t.fn}(q_{t.angle})" for t in op.terms)))
        flags, checks = sanity_flags(j, res.model, speeds.get(j))
        if "speed_ratio" in checks:
            print(f"step test: {checks['step_speed']:.4g} deg/s per unit u, eq. 19 no-load "
                  f"{checks['eq19_speed']:.4g} (ratio {checks['speed_ratio']:.3f})")
        print(f"largest pole modulus {checks['max_pole']:.6f}")
        for f in flags:
            print(f"warning: {f}", file=sys.stderr)
            print(f"warning: {f}")
        all_flags += flags
        stats["checks"] = {k: round(float(v), 6) for k, v in checks.items()}
        if flags:
            stats["flags"] = flags
        jm = JointModels(linear=res.model, linear_stats=stats)
        u_dev = u - op.u0 - (op.u_g(q_all, u.size) if op.terms else 0.0) if op is not None else u
        xh = res.model.simulate_data(u_dev, y - y0)
        label = f"linear {list(res.structure)}, R_T^2 = {res.rt2:.3f}"
        if args.sdp:
            structure, a_t, b_t = sdp_terms_for(j)
            try:
                sres: SDPResult = sdp_fit(u, y, structure, a_t, b_t, sample_time=args.dt, form=form)
            except (DataError, ModelError) as exc:
                raise UsageError(f"joint {j!r}: SDP: {exc}") from None
            for w in sres.warnings:
                print(f"warning: joint {j!r}: SDP: {w}", file=sys.stderr)
            jm.sdp = sres.model
            jm.sdp_stats = {
                "rt2": round(sres.rt2, 6),
                "se": sres.se.tolist(),
                "condition": sres.condition,
                "sigma2": sres.sigma2,
                "n_samples": sres.n_samples,
                "method": "ls-iv-oe",
                "y0": [round(y0, 6)],
            }
            print(
                f"SDP {list(structure)}: R_T^2 {sres.rt2:.4f}, condition {sres.condition:.3g}, coefficients "
                f"{np.array2string(sres.model.coeff_vector, precision=4)}"
            )
            xh = sres.model.simulate_data(u, y - y0)
            label = f"SDP {list(structure)}, R_T^2 = {sres.rt2:.3f}"
        joint_models[j] = jm
        figs[j] = (u, y, xh, label, y0)
    unstable = [f for f in all_flags if "unstable" in f]
    if args.strict and unstable:
        raise RefusedError("--strict: not writing " + str(args.out) + ": " + "; ".join(unstable))
    ms = ModelSet(
        joint_models,
        args.dt,
        form=form,
        coordinates=args.coordinates,
        provenance={
            "source": source,
            "tool": "dbm_identify (arm_dbm_model)",
            "created": datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        },
    )
    try:
        save_models(ms, args.out)
    except OSError as exc:
        raise UsageError(f"--out {args.out}: cannot write ({exc.strerror or exc})") from None
    print(f"wrote {args.out}")
    if args.figure:
        try:
            _figure(Path(args.figure), figs, args.dt)
        except (OSError, ValueError) as exc:
            raise UsageError(f"--figure {args.figure}: cannot write ({exc})") from None
        print(f"wrote {args.figure}")
    return 0


def _eq19_speeds(arm_file: str) -> dict[str, float]:
    """Eq. 19's no-load speed per unit u (deg/s) of every joint of the arm file (default: shipped)."""
    from arm_description.params import ParameterError, load_arm

    try:
        arm = load_arm(arm_file or None)
    except (ParameterError, OSError) as exc:
        raise UsageError(f"--arm-file: {exc}") from None
    return {name: eq19_speed(m.gain, m.damping, arm.supply_voltage)
            for name, m in zip(arm.joint_names, arm.motors)}


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point: ``error: ...`` and exit status 2 on bad input (3: ``--strict`` refused)."""
    try:
        return run(argv if argv is not None else sys.argv[1:])
    except UsageError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except (DataError, ModelError) as exc:  # e.g. a fitted model whose simulation diverges
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except RefusedError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 3
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
