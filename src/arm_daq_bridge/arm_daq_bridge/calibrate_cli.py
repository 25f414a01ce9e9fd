"""``calibrate``: fit the potentiometer calibration from recorded poses and write the YAML file.

Input (``--poses FILE``, YAML): per joint a list of [volts, angle_deg] pairs recorded with the
joint at known angles (e.g. against a protractor or the end stops)::

    joints:
      slew:     [[1.02, -90.0], [2.50, 0.0], [3.98, 90.0]]
      shoulder: [[2.41, 0.0], [3.66, 90.0]]
      ...

Two points give the exact line (``--method two-point`` uses the first and last pose), more
give least squares (``--method lsq``, default). Joints missing from the poses keep their entry
from ``--base`` (an existing calibration file) or are an error.

Usage: ``calibrate --poses poses.yaml --out calibration.yaml [--base old.yaml] [--travel 0.02 4.98]``
Exit status: 0 written; 2 usage or data error (``error: ...`` on stderr, nothing written).
``--out`` is replaced atomically (written in a fresh private folder beside it, then renamed); a
``--out`` that is a symbolic link is refused rather than written through.
"""

from __future__ import annotations

import argparse
import math
import os
import shutil
import sys
import tempfile
from pathlib import Path
from typing import Any

from arm_description.interfaces import JOINT_NAMES
from arm_description.safefile import UnsafePathError, check_not_symlink

from .backend import BackendConfigError, read_yaml
from .calibration import Calibration, JointCalibration, fit_joint, load_calibration, save_calibration


def _pairs(name: str, node: Any) -> tuple[list[float], list[float]]:
    if not isinstance(node, list) or not all(isinstance(p, (list, tuple)) and len(p) == 2 for p in node):
        raise BackendConfigError(f"joints.{name}: must be a list of [volts, angle_deg] pairs, got {node!r}")
    volts, angles = [], []
    for i, (v, a) in enumerate(node):
        for label, x in (("volts", v), ("angle_deg", a)):
            if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(float(x)):
                raise BackendConfigError(f"joints.{name}[{i}].{label}: must be a finite number, got {x!r}")
        volts.append(float(v))
        angles.append(math.radians(float(a)))
    return volts, angles


def run(argv: list[str] | None = None) -> int:
    """Parse arguments, fit, write; raise BackendConfigError on bad data."""
    ap = argparse.ArgumentParser(prog="calibrate", description=__doc__.split("\n")[0])
    ap.add_argument("--poses", required=True, help="YAML file of recorded [volts, angle_deg] per joint")
    ap.add_argument("--out", required=True, help="calibration file to write")
    ap.add_argument("--base", help="existing calibration for joints without poses")
    ap.add_argument("--method", choices=("lsq", "two-point"), default="lsq")
    ap.add_argument("--travel", nargs=2, type=float, default=(0.02, 4.98), metavar=("V_MIN", "V_MAX"))
    args = ap.parse_args(argv)
    data = read_yaml(args.poses, "poses file")
    joints = data.get("joints") if isinstance(data, dict) else None
    if not isinstance(joints, dict):
        raise BackendConfigError(f"{args.poses}: joints: missing or not a mapping")
    unknown = sorted(set(map(str, joints)) - set(JOINT_NAMES))
    if unknown:
        raise BackendConfigError(f"{args.poses}: joints: unknown joint(s) {unknown}")
    if not args.travel[0] < args.travel[1]:
        raise BackendConfigError(f"--travel: V_MIN must be < V_MAX, got {args.travel}")
    base = load_calibration(args.base) if args.base else None
    out: list[JointCalibration] = []
    for i, name in enumerate(JOINT_NAMES):
        if name not in joints:
            if base is None:
                raise BackendConfigError(f"{args.poses}: joints.{name}: no poses and no --base calibration")
            out.append(base.joints[i])
            print(f"{name}: kept from {args.base}")
            continue
        volts, angles = _pairs(name, joints[name])
        if args.method == "two-point" and len(volts) > 2:
            volts, angles = [volts[0], volts[-1]], [angles[0], angles[-1]]
        try:
            fit = fit_joint(volts, angles, (args.travel[0], args.travel[1]))
        except BackendConfigError as exc:
            raise BackendConfigError(f"joints.{name}: {exc}") from None
        out.append(fit.calibration)
        print(f"{name}: gain {math.degrees(fit.calibration.gain):.4f} deg/V, offset "
              f"{math.degrees(fit.calibration.offset):.3f} deg, rms {math.degrees(fit.rms):.4f} deg "
              f"({fit.points} poses)")
    _write_out(Calibration(tuple(out)), args.out)
    print(f"wrote {args.out}")
    return 0


def _write_out(cal: Calibration, out: str) -> None:
    """Write ``--out`` without following a symbolic link planted there or at a temp name.

    The file is written by ``save_calibration`` inside a fresh private folder
    (``tempfile.mkdtemp`` next to ``--out``) and then renamed over ``--out``; a ``--out`` that is a
    symbolic link (or a directory, a device) is refused, nothing is written.
    """
    target = Path(out)
    try:
        check_not_symlink(target, "--out")
        work = Path(tempfile.mkdtemp(prefix=f".{target.name}.", dir=target.parent))
    except UnsafePathError as exc:
        raise BackendConfigError(str(exc)) from None
    except OSError as exc:
        raise BackendConfigError(f"--out {out}: cannot write there ({exc.strerror or exc})") from None
    try:
        save_calibration(cal, work / "calibration.yaml")
        os.replace(work / "calibration.yaml", target)
    except OSError as exc:
        raise BackendConfigError(f"--out {out}: cannot write ({exc.strerror or exc})") from None
    finally:
        shutil.rmtree(work, ignore_errors=True)


def main(argv: list[str] | None = None) -> int:
    """Entry point: exit 0, or 2 with ``error: ...`` on bad input."""
    try:
        return run(argv)
    except BackendConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
