"""``fem_offline INPUT --out FILE.csv``: the FEM feedforward of a recorded run or a planned trajectory.

INPUT is one of

* a rosbag2 directory (``metadata.yaml`` + MCAP/SQLite storage) or a bare ``.mcap`` file: every
  message on ``/arm/reference`` (``--topic``) is one sample; ``time`` = its ``header.stamp`` (s).
  Messages the node would reject (NaN, wrong joint names, not exactly one point) are skipped with
  a warning on stderr, exactly as ``fem_feedforward`` publishes nothing for them;
* a planned-trajectory file of arm_description.trajectory_file (``# format: armlab-trajectory/1``);
  ``time`` = its time column.

The CSV has one header row and one row per sample with the columns ``time``, ``tq_<joint>``
(motor-side torque T_q, N m), ``volt_<joint>`` (eq. 19, V) and ``u_<joint>`` (clip(100 V/V_s, ±100))
for slew, shoulder, elbow, wrist. The constants used (K_m choice and values, V_s, payload, arm
file), the input and the per-joint saturation counts go to ``FILE.meta.json`` next to it and to
stdout. No ROS process is needed (rosbags reads the bag).

Exit status: 0 success, 2 usage or data error (missing, truncated or unknown input, bad
parameter, no usable sample), each with an ``error: ...`` line on stderr.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from arm_description.interfaces import JOINT_NAMES, REFERENCE, InterfaceNameError, bag_namespace, resolve
from arm_description.params import TORQUE_CONSTANT_CHOICES, ParameterError, load_arm
from arm_description.trajectory_file import FILE_FORMAT, TrajectoryFileError, load_trajectory

from .element import FloatArray
from .feedforward import FemFeedforward, ReferenceError
from .reference import parse_reference

MCAP_MAGIC = b"\x89MCAP"


class InputError(ValueError):
    """The input cannot be read; the message names the file and the problem."""


def columns() -> list[str]:
    """Header row of the output CSV."""
    cols = ["time"]
    for prefix in ("tq", "volt", "u"):
        cols += [f"{prefix}_{name}" for name in JOINT_NAMES]
    return cols


def _is_bag(path: Path) -> bool:
    if path.is_dir():
        return True
    if path.suffix in (".mcap", ".db3"):
        return True
    with path.open("rb") as fh:
        return fh.read(5) == MCAP_MAGIC


def read_bag(path: Path, topic: str = REFERENCE) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray,
                                                          list[str]]:
    """(time [N], θ, θ̇, θ̈ [N, 4], warnings) of the reference messages of a rosbag2 bag/MCAP file."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    if path.is_dir() and not (path / "metadata.yaml").is_file():
        raise InputError(f"{path}: a directory but not a rosbag2 bag (no metadata.yaml)")
    if path.is_file() and path.suffix != ".mcap":
        raise InputError(f"{path}: a bare MCAP file must have the suffix .mcap "
                         "(or pass the rosbag2 directory)")
    warnings: list[str] = []
    rows: list[tuple[float, list[float], list[float], list[float]]] = []
    try:
        with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
            try:  # a relative name (the default) is looked up in the recorded arm's namespace
                topic = resolve(topic, bag_namespace(c.topic for c in reader.connections))
            except InterfaceNameError as exc:
                raise InputError(f"{path}: {exc}") from None
            conns = [c for c in reader.connections if c.topic == topic]
            if not conns:
                topics = sorted({c.topic for c in reader.connections})
                raise InputError(f"{path}: no messages on {topic} (topics in the bag: {topics})")
            bad_type = [c.msgtype for c in conns if c.msgtype != "trajectory_msgs/msg/JointTrajectory"]
            if bad_type:
                raise InputError(f"{path}: {topic} has type {bad_type[0]}, expected "
                                 "trajectory_msgs/msg/JointTrajectory")
            for index, (conn, _ts, raw) in enumerate(reader.messages(connections=conns)):
                msg: Any = reader.deserialize(raw, conn.msgtype)
                stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
                try:
                    th, w, al = parse_reference(msg.joint_names, msg.points)
                except ReferenceError as exc:
                    warnings.append(f"message {index} (stamp {stamp:.9f} s) skipped: {exc}")
                    continue
                rows.append((stamp, th, w, al))
    except InputError:
        raise
    except Exception as exc:  # rosbags raises several types for truncated or corrupt storage
        raise InputError(f"{path}: cannot read the bag (truncated or corrupt?): "
                         f"{type(exc).__name__}: {exc}") from None
    if not rows:
        raise InputError(f"{path}: no usable {topic} message ({len(warnings)} rejected)"
                         + (f"; first: {warnings[0]}" if warnings else ""))
    t = np.array([r[0] for r in rows])
    return (t, np.array([r[1] for r in rows]), np.array([r[2] for r in rows]),
            np.array([r[3] for r in rows]), warnings)


def read_input(path: Path, topic: str = REFERENCE) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray,
                                                            list[str], str]:
    """Read INPUT (bag or planned-trajectory file): (t, θ, θ̇, θ̈, warnings, kind)."""
    if not path.exists():
        raise InputError(f"{path}: no such file or directory")
    try:
        is_bag = _is_bag(path)
    except OSError as exc:
        raise InputError(f"{path}: cannot be read: {exc}") from None
    if is_bag:
        return (*read_bag(path, topic), "rosbag2")
    try:
        head = path.read_text(encoding="utf-8", errors="replace")[:4096]
    except OSError as exc:
        raise InputError(f"{path}: cannot be read: {exc}") from None
    if f"format: {FILE_FORMAT}" not in head:
        raise InputError(f"{path}: unknown input: neither a rosbag2 bag / .mcap file nor a planned-"
                         f"trajectory file ('# format: {FILE_FORMAT}')")
    try:
        traj = load_trajectory(path)
    except TrajectoryFileError as exc:
        raise InputError(str(exc)) from None
    return traj.t.copy(), traj.q.copy(), traj.qd.copy(), traj.qdd.copy(), [], "trajectory"


def write_csv(path: Path, t: FloatArray, tq: FloatArray, volts: FloatArray, u: FloatArray) -> None:
    """Write the output CSV (exact float round trip)."""
    with path.open("w", encoding="utf-8", newline="") as fh:
        writer = csv.writer(fh, lineterminator="\n")
        writer.writerow(columns())
        for k in range(t.size):
            writer.writerow([repr(float(t[k]))] + [repr(float(x)) for x in (*tq[k], *volts[k], *u[k])])


def meta_path(out: Path) -> Path:
    """Sidecar metadata file of an output CSV: FILE.csv -> FILE.meta.json."""
    return out.with_name(out.stem + ".meta.json")


def build_parser() -> argparse.ArgumentParser:
    """Command-line interface."""
    p = argparse.ArgumentParser(prog="fem_offline", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("input", metavar="INPUT", help="rosbag2 directory, .mcap file or planned-trajectory file")
    p.add_argument("--out", required=True, metavar="FILE.csv", help="output CSV")
    p.add_argument("--arm-file", default=None, help="arm parameter file (default: the shipped one)")
    p.add_argument("--payload-mass", type=float, default=None, help="payload mass, kg (default: arm file)")
    p.add_argument("--supply-voltage", type=float, default=None, help="V_s, V (default: arm file)")
    p.add_argument("--torque-constant", choices=TORQUE_CONSTANT_CHOICES, default=None,
                   help="K_m of Table 1 as printed or corrected (K_m = K_b); default: arm file")
    p.add_argument("--topic", default=REFERENCE,
                   help=f"reference topic in a bag (default {REFERENCE}, in the bag's namespace: "
                   f"/{REFERENCE} "
                   "or /NS/...)")
    return p


def run(argv: Sequence[str] | None = None) -> int:
    """Run the tool; return the exit status."""
    args = build_parser().parse_args(argv)
    inp = Path(args.input)
    out = Path(args.out)
    try:
        arm = load_arm(args.arm_file)
        ff = FemFeedforward(arm, payload_mass=args.payload_mass, supply_voltage=args.supply_voltage,
                            torque_constant=args.torque_constant)
        t, th, w, al, warnings, kind = read_input(inp, args.topic)
        res = ff.batch(th, w, al)
    except (InputError, ParameterError, ReferenceError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    for text in warnings:
        print(f"warning: {inp}: {text}", file=sys.stderr)
    if not out.parent.is_dir():
        print(f"error: --out {out}: directory {out.parent} does not exist", file=sys.stderr)
        return 2
    try:
        write_csv(out, t, res.torque_q, res.voltage, res.u)
        meta = {"input": str(inp), "input_kind": kind, "samples": int(t.size), "skipped": len(warnings),
                **ff.describe(), "saturated_samples": res.saturation_report(JOINT_NAMES)}
        meta_path(out).write_text(json.dumps(meta, indent=2) + "\n", encoding="utf-8")
    except OSError as exc:
        print(f"error: cannot write {out}: {exc}", file=sys.stderr)
        return 2
    sat = ", ".join(f"{k} {v}" for k, v in meta["saturated_samples"].items())
    print(f"fem_offline: {t.size} samples from {kind} {inp} -> {out} ({ff.describe_text()}); "
          f"saturated samples per joint: {sat}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point (console script)."""
    return run(argv)


if __name__ == "__main__":
    sys.exit(main())
