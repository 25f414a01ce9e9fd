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

The identification itself is :func:`arm_dbm_model.identification.identify`; this module parses
the arguments, reads the data, calls it, prints its text and writes the files.

Exit status: 0 success; 2 usage or data error (``error: ...`` on stderr, nothing written);
3 ``--strict`` and an unstable model (nothing written).
"""

from __future__ import annotations

import argparse
import csv
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from arm_description.interfaces import JOINT_STATES, InterfaceNameError, bag_namespace, resolve

from .identification import (
    MAX_DELAY,
    MAX_ORDER,
    IdentificationError,
    IdentifyOptions,
    Series,
    check_inputs,
    check_joints,
    identify,
    write_figure,
)
from .models_io import COORDINATES, DEFAULT_COORDINATES, save_models
from .search import KAPPA
from .sriv import DataError
from .tf import ModelError

__all__ = ["MAX_DELAY", "MAX_ORDER", "build_parser", "main", "options_from_args", "read_bag", "read_csv",
           "run"]

#: How dbm_identify spells the options in error messages (IdentifyOptions field -> flag).
FLAGS = {
    "sample_time": "--dt", "skip": "--skip", "structure": "--structure", "max_n": "--max-n",
    "max_m": "--max-m", "min_delay": "--min-delay", "max_delay": "--max-delay", "top": "--top",
    "kappa": "--kappa", "gravity": "--gravity", "integrator": "--integrator", "absolute": "--absolute",
    "no_offset": "--no-offset", "coordinates": "--coordinates", "sdp": "--sdp", "arm_file": "--arm-file",
    "form": "--absolute",
}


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
            try:  # the recorded arm's joint_states (/joint_states, or /NS/joint_states)
                js_topic = resolve(JOINT_STATES, bag_namespace(c.topic for c in reader.connections))
            except InterfaceNameError as exc:
                raise UsageError(f"{path}: {exc}") from None
            conns = [c for c in reader.connections if c.topic == js_topic]
            if not conns:
                topics = sorted({c.topic for c in reader.connections})
                raise UsageError(f"{path}: no {js_topic} topic in the bag (topics: {topics})")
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


def _joint_list(text: str) -> tuple[str, ...]:
    return tuple(j.strip() for j in text.split(",") if j.strip())


def options_from_args(args: argparse.Namespace) -> IdentifyOptions:
    """Return the :class:`IdentifyOptions` of parsed ``dbm_identify`` arguments."""
    return IdentifyOptions(
        structure=tuple(args.structure) if args.structure is not None else None,  # type: ignore[arg-type]
        max_n=args.max_n, max_m=args.max_m, min_delay=args.min_delay, max_delay=args.max_delay,
        kappa=args.kappa, coordinates=args.coordinates, form="absolute" if args.absolute else "deviation",
        offset=not args.no_offset, gravity=_joint_list(args.gravity), integrator=_joint_list(args.integrator),
        sdp=bool(args.sdp), speed_check=not args.no_speed_check, arm_file=args.arm_file, top=args.top,
    )


def run(argv: Sequence[str] | None = None) -> int:
    """Parse, identify, write; raises UsageError for bad input."""
    args = build_parser().parse_args(argv)
    opts = options_from_args(args)
    try:
        check_inputs(opts, args.dt, args.skip, FLAGS.__getitem__)  # before any data is read
        joints = list(_joint_list(args.joints)) if args.joints else None
        if args.joints is not None:
            check_joints(joints or [], "--joints")
    except IdentificationError as exc:
        raise UsageError(str(exc)) from None
    data = Path(args.data)
    if not data.exists():
        raise UsageError(f"{data}: no such file or directory")
    if data.is_dir() or data.suffix == ".mcap":
        joint_data, step = read_bag(data, joints, args.effort_timing)
        if step is not None and abs(step - args.dt) > 0.1 * args.dt:
            print(
                f"warning: the bag's stamps are {step:.4g} s apart but --dt is {args.dt:g} s", file=sys.stderr
            )
        source = f"rosbag2 {data.name} (/joint_states, effort timing {args.effort_timing})"
    else:
        joint_data = read_csv(data, joints)
        source = f"CSV {data.name}"
    series = Series(joint_data, sample_time=args.dt, skip=args.skip, source=source)
    try:
        result = identify(series, opts, log=print, names=FLAGS)
    except IdentificationError as exc:
        raise UsageError(str(exc)) from None
    for w in result.warnings:
        print(f"warning: {w}", file=sys.stderr)
    if args.strict and result.unstable:
        raise RefusedError("--strict: not writing " + str(args.out) + ": " + "; ".join(result.unstable))
    try:
        save_models(result.models, args.out)
    except OSError as exc:
        raise UsageError(f"--out {args.out}: cannot write ({exc.strerror or exc})") from None
    print(f"wrote {args.out}")
    if args.figure:
        try:
            write_figure(result, Path(args.figure))
        except (OSError, ValueError) as exc:
            raise UsageError(f"--figure {args.figure}: cannot write ({exc})") from None
        print(f"wrote {args.figure}")
    return 0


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
