"""Validation of one /arm/reference sample (shared by the node and fem_offline; no ROS import).

A reference is a trajectory_msgs/JointTrajectory with exactly one point (docs/DESIGN.md §2), read by
the shared rule of :func:`arm_description.messages.reference_sample`: its joint names must hold
the four joints, each once (any order; values are reordered to slew, shoulder, elbow, wrist), and
the point 4 finite positions, velocities and accelerations (the FE model needs all three).
Anything else raises :class:`~arm_description.messages.MessageError` (the FEM's
:class:`~arm_fem_model.feedforward.ReferenceError` is that type) naming the problem.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from arm_description.interfaces import REFERENCE
from arm_description.messages import reference_sample

Sample = tuple[list[float], list[float], list[float]]


def parse_reference(joint_names: Sequence[str], points: Sequence[Any]) -> Sample:
    """(θ, θ̇, θ̈) in joint order from a JointTrajectory's ``joint_names`` and ``points``.

    ``points`` items need ``positions``, ``velocities`` and ``accelerations`` attributes (a
    trajectory_msgs/JointTrajectoryPoint from rclpy or from rosbags both work).
    """
    s = reference_sample(joint_names, points, REFERENCE)
    return list(s.positions), list(s.velocities), list(s.accelerations)
