"""Validation of one /arm/reference sample (shared by the node and fem_offline; no ROS import).

A reference is a trajectory_msgs/JointTrajectory with exactly one point (docs/DESIGN.md §2). It is
accepted when its joint names are the four joints (any order; values are reordered to
slew, shoulder, elbow, wrist), the point has 4 finite positions, velocities and accelerations.
Anything else raises :class:`~arm_fem_model.feedforward.ReferenceError` naming the problem.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from arm_description.interfaces import JOINT_NAMES

from .feedforward import ReferenceError

Sample = tuple[list[float], list[float], list[float]]
_ORDER = list(JOINT_NAMES)
_SORTED = sorted(JOINT_NAMES)


def _values(point: Any, field: str) -> list[float]:
    vals = [float(x) for x in getattr(point, field)]
    if len(vals) != 4:
        raise ReferenceError(f"point.{field}: expected 4 values (one per joint), got {len(vals)}")
    for name, x in zip(JOINT_NAMES, vals):
        if not math.isfinite(x):
            raise ReferenceError(f"point.{field}[{name}]: must be finite, got {x!r}")
    return vals


def parse_reference(joint_names: Sequence[str], points: Sequence[Any]) -> Sample:
    """(θ, θ̇, θ̈) in joint order from a JointTrajectory's ``joint_names`` and ``points``.

    ``points`` items need ``positions``, ``velocities`` and ``accelerations`` attributes (a
    trajectory_msgs/JointTrajectoryPoint from rclpy or from rosbags both work).
    """
    if len(points) != 1:
        raise ReferenceError(f"expected exactly one trajectory point, got {len(points)}")
    names = [str(n) for n in joint_names]
    in_order = names == _ORDER
    if not in_order and (sorted(names) != _SORTED or len(set(names)) != len(names)):
        raise ReferenceError(f"joint_names: expected the joints {_ORDER} (each once), got {names}")
    point = points[0]
    th = [float(x) for x in point.positions]
    w = [float(x) for x in point.velocities]
    al = [float(x) for x in point.accelerations]
    if len(th) != 4 or len(w) != 4 or len(al) != 4 or not math.isfinite(sum(th) + sum(w) + sum(al)):
        # slow path naming the field and the joint (finite values whose sum overflows pass it
        # and are rejected by FemFeedforward.sample)
        th, w, al = (_values(point, f) for f in ("positions", "velocities", "accelerations"))
    if not in_order:
        order = [names.index(n) for n in JOINT_NAMES]
        th, w, al = ([v[k] for k in order] for v in (th, w, al))
    return th, w, al
