r"""``ros2 run arm_description kinematics {fk,ik,plan} ...``: kinematics and planning as JSON.

Examples::

    kinematics fk --theta 0 -5.79 -62.46 -19.25
    kinematics ik --xyz 0.3 0.02 0 --pitch -87.5 [--elbow up|down]
    kinematics plan                                    # the paper's move, summary only
    kinematics plan --start 0.3 0.02 0 -87.5 --goal 0 0.73 0.35 -4 --duration 3.2 \
        --dt 0.04 --space joint --law quintic --out planned.csv

Angles on the command line and in the output are in degrees (``*_deg`` keys), positions in m;
``theta_rad`` repeats the joint angles in rad. ``--arm FILE`` selects another arm file.
The output is one JSON object on stdout. Exit status: 0 on success, 2 on a usage or data
error (bad argument, malformed arm file, unreachable pose, limit violation, unwritable output),
with ``error: ...`` on stderr. The tool needs no ROS.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from typing import Any

import numpy as np

from . import kinematics as kin
from . import trajectory as tr
from . import trajectory_file as tf
from .params import ArmParams, ParameterError, load_arm

EXIT_OK = 0
EXIT_ERROR = 2


class _Parser(argparse.ArgumentParser):
    """An argument parser that reports usage errors as ``error: ...`` with exit status 2."""

    def error(self, message: str) -> Any:
        self.print_usage(sys.stderr)
        raise SystemExit(_fail(f"{self.prog}: {message}"))


def _fail(message: str) -> int:
    print(f"error: {message}", file=sys.stderr)
    return EXIT_ERROR


def _finite(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
    return value


def _build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="kinematics", description="Kinematics and trajectory planning of the armlab arm "
                "(Sayed et al. 2018, eq. (1)); prints JSON.")
    p.add_argument("--arm", metavar="FILE", help="arm parameter file (default: the shipped config/arm.yaml)")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    f = sub.add_parser("fk", help="forward kinematics, eq. (1)")
    f.add_argument("--theta", nargs=4, type=_finite, required=True, metavar=("TH1", "TH2", "TH3", "TH4"),
                   help="DH joint angles in degrees (slew shoulder elbow wrist)")
    f.add_argument("--check-limits", action="store_true", help="refuse angles outside the joint limits")

    i = sub.add_parser("ik", help="inverse kinematics for position + pitch")
    i.add_argument("--xyz", nargs=3, type=_finite, required=True, metavar=("X", "Y", "Z"),
                   help="end-effector position in m (world frame, Y up)")
    i.add_argument("--pitch", type=_finite, required=True, help="pitch Θ = θ2+θ3+θ4 in degrees")
    i.add_argument("--elbow", choices=kin.ELBOW_CHOICES, default="up")
    i.add_argument("--slew-hint", type=_finite, default=0.0,
                   help="slew angle (deg) used when the target is on the slew axis (default 0)")
    i.add_argument("--no-limits", action="store_true",
                   help="do not refuse solutions outside the joint limits")

    pl = sub.add_parser("plan", help="plan a move (default: the paper's move of section 6)")
    pl.add_argument("--start", nargs=4, type=_finite, metavar=("X", "Y", "Z", "PITCH"),
                    help="start pose: position (m) and pitch (deg); default the paper's start")
    pl.add_argument("--goal", nargs=4, type=_finite, metavar=("X", "Y", "Z", "PITCH"),
                    help="goal pose: position (m) and pitch (deg); default the paper's goal")
    pl.add_argument("--duration", type=_finite, default=tr.PAPER_DURATION, help="s (default 3.2)")
    pl.add_argument("--dt", type=_finite, default=None,
                    help="sample time in s (default: the arm file's, 0.04)")
    pl.add_argument("--space", choices=tr.SPACES, default="joint")
    pl.add_argument("--law", choices=sorted(tr.LAWS), default="quintic")
    pl.add_argument("--elbow", choices=kin.ELBOW_CHOICES, default="up")
    pl.add_argument("--out", metavar="FILE", help="write the planned-trajectory CSV file here")
    pl.add_argument("--samples", action="store_true", help="include every sample in the JSON output")
    return p


def _round(values: Any, nd: int = 12) -> Any:
    arr = np.asarray(values, dtype=np.float64)
    return np.round(arr, nd).tolist()


def _fk(args: argparse.Namespace, arm: ArmParams) -> dict[str, Any]:
    theta = np.radians(np.asarray(args.theta, dtype=np.float64))
    if args.check_limits:
        kin.check_limits(theta, arm)
    xyz, pitch = kin.fk(theta, arm)
    return {
        "theta_deg": list(args.theta),
        "xyz": _round(xyz),
        "pitch_deg": round(math.degrees(pitch), 12),
        "T": _round(kin.fk_transform(theta, arm)),
        "within_limits": kin.limit_violation(theta, arm) is None,
    }


def _ik(args: argparse.Namespace, arm: ArmParams) -> dict[str, Any]:
    theta = kin.ik(args.xyz, math.radians(args.pitch), arm, args.elbow,
                   slew_hint=math.radians(args.slew_hint), enforce_limits=not args.no_limits)
    xyz, _ = kin.fk(theta, arm)
    return {
        "xyz": list(args.xyz),
        "pitch_deg": args.pitch,
        "elbow": args.elbow,
        "theta_deg": _round(np.degrees(theta)),
        "theta_rad": _round(theta),
        "fk_error_m": float(np.linalg.norm(xyz - np.asarray(args.xyz))),
        "within_limits": kin.limit_violation(theta, arm) is None,
    }


def _pose(values: Sequence[float]) -> tr.Pose:
    return tr.Pose((values[0], values[1], values[2]), math.radians(values[3]))


def _plan(args: argparse.Namespace, arm: ArmParams) -> dict[str, Any]:
    start = tr.PAPER_START if args.start is None else _pose(args.start)
    goal = tr.PAPER_GOAL if args.goal is None else _pose(args.goal)
    dt = arm.sample_time if args.dt is None else args.dt
    traj = tr.plan_pose_move(start.xyz, start.pitch, goal.xyz, goal.pitch, args.duration, dt, arm,
                             elbow=args.elbow, law=args.law, space=args.space)
    xyz, pitch = traj.tool_path(arm)
    out: dict[str, Any] = {
        "paper_move": args.start is None and args.goal is None and args.duration == tr.PAPER_DURATION,
        "space": args.space,
        "law": args.law,
        "elbow": args.elbow,
        "start": {"xyz": list(start.xyz), "pitch_deg": start.pitch_deg},
        "goal": {"xyz": list(goal.xyz), "pitch_deg": goal.pitch_deg},
        "samples": traj.n_samples,
        "duration": traj.duration,
        "dt": dt,
        "joint_names": list(traj.joint_names),
        "start_theta_deg": _round(np.degrees(traj.q[0])),
        "goal_theta_deg": _round(np.degrees(traj.q[-1])),
        "min_theta_deg": _round(np.degrees(traj.q.min(axis=0))),
        "max_theta_deg": _round(np.degrees(traj.q.max(axis=0))),
        "max_abs_velocity_deg_s": _round(np.degrees(np.abs(traj.qd).max(axis=0))),
        "max_abs_acceleration_deg_s2": _round(np.degrees(np.abs(traj.qdd).max(axis=0))),
        "start_error_m": float(np.linalg.norm(xyz[0] - np.asarray(start.xyz))),
        "goal_error_m": float(np.linalg.norm(xyz[-1] - np.asarray(goal.xyz))),
        "goal_pitch_error_deg": math.degrees(float(pitch[-1]) - goal.pitch),
    }
    if args.samples:
        out["t"] = traj.t.tolist()
        out["theta_deg"] = np.degrees(traj.q).tolist()
    if args.out:
        try:
            path = tf.save_trajectory(traj, args.out)
        except OSError as exc:
            raise ValueError(f"cannot write the trajectory file {args.out}: {exc}") from None
        out["out"] = str(path)
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """Run the tool; return the exit status (0 ok, 2 usage or data error)."""
    parser = _build_parser()
    try:
        args = parser.parse_args(list(sys.argv[1:] if argv is None else argv))
    except SystemExit as exc:  # --help (0) or a usage error (2, already reported)
        return int(exc.code) if isinstance(exc.code, int) else EXIT_ERROR
    try:
        arm = load_arm(args.arm)
        handlers = {"fk": _fk, "ik": _ik, "plan": _plan}
        result = handlers[args.command](args, arm)
    except ParameterError as exc:
        return _fail(str(exc))
    except ValueError as exc:  # UnreachableError, JointLimitError, PlanError, bad values
        return _fail(str(exc))
    print(json.dumps(result, indent=2))
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
