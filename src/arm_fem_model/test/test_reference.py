"""Validation of one /arm/reference sample (arm_fem_model.reference): order, sizes, finiteness."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import pytest

from arm_fem_model.feedforward import ReferenceError
from arm_fem_model.reference import parse_reference

NAMES = ["slew", "shoulder", "elbow", "wrist"]


@dataclass
class Point:
    """Stand-in with the three fields of trajectory_msgs/JointTrajectoryPoint that are read."""

    positions: list[float] = field(default_factory=lambda: [0.1, 0.2, 0.3, 0.4])
    velocities: list[float] = field(default_factory=lambda: [1.0, 2.0, 3.0, 4.0])
    accelerations: list[float] = field(default_factory=lambda: [-1.0, -2.0, -3.0, -4.0])


def test_values_in_joint_order_are_returned_as_they_are() -> None:
    th, w, al = parse_reference(NAMES, [Point()])
    assert (th, w, al) == ([0.1, 0.2, 0.3, 0.4], [1.0, 2.0, 3.0, 4.0], [-1.0, -2.0, -3.0, -4.0])


def test_any_order_of_the_joint_names_is_reordered_to_slew_shoulder_elbow_wrist() -> None:
    names = ["wrist", "slew", "elbow", "shoulder"]  # value i belongs to names[i]
    pt = Point(positions=[4.0, 1.0, 3.0, 2.0], velocities=[40.0, 10.0, 30.0, 20.0],
               accelerations=[-4.0, -1.0, -3.0, -2.0])
    th, w, al = parse_reference(names, [pt])
    assert th == [1.0, 2.0, 3.0, 4.0]
    assert w == [10.0, 20.0, 30.0, 40.0]
    assert al == [-1.0, -2.0, -3.0, -4.0]


@pytest.mark.parametrize("names,points,match", [
    (NAMES, [], "exactly one trajectory point, got 0"),
    (NAMES, [Point(), Point()], "exactly one trajectory point, got 2"),
    (["slew", "shoulder", "elbow", "gripper"], [Point()], "joint_names: expected the joints"),
    (["slew", "shoulder", "elbow"], [Point()], "joint_names: expected the joints"),
    (["slew", "slew", "elbow", "wrist"], [Point()], "each once"),
    (NAMES, [Point(positions=[0.0, 0.0, 0.0])], r"point\.positions: expected 4 values .* got 3"),
    (NAMES, [Point(velocities=[])], r"point\.velocities: expected 4 values .* got 0"),
    (NAMES, [Point(accelerations=[0.0, math.nan, 0.0, 0.0])],
     r"point\.accelerations\[shoulder\]: must be finite"),
    (NAMES, [Point(positions=[0.0, 0.0, 0.0, math.inf])], r"point\.positions\[wrist\]: must be finite"),
])
def test_bad_references_are_refused_naming_the_problem(names: list[str], points: list[Point],
                                                       match: str) -> None:
    with pytest.raises(ReferenceError, match=match):
        parse_reference(names, points)
