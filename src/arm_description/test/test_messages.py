"""The shared message conventions (arm_description.messages): joint vectors, reference samples, stamps."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from types import SimpleNamespace

import pytest

from arm_description.messages import (
    APPLIED_U_CONVENTION,
    APPLIED_U_SHIFT,
    MessageError,
    ReferenceSample,
    duration_s,
    joint_vector,
    reference_sample,
    stamp_ns,
)

NAMES = ("slew", "shoulder", "elbow", "wrist")


def test_joint_vector_reorders_by_name() -> None:
    assert joint_vector(["wrist", "slew", "elbow", "shoulder"], [4, 1, 3, 2], "x") == (1, 2, 3, 4)
    assert joint_vector([], [1, 2, 3, 4], "x") == (1, 2, 3, 4)


@pytest.mark.parametrize(("names", "values", "match"), [
    (["slew", "shoulder", "elbow", "hand"], [1, 2, 3, 4], "missing"),
    (list(NAMES), [1, 2, 3], "4 names but 3 values"),
    (list(NAMES), [1, 2, math.nan, 4], r"non-finite.*'elbow'"),
    (list(NAMES), [1, 2, math.inf, 4], r"non-finite.*'elbow'"),
    (["slew", "slew", "elbow", "wrist"], [1, 2, 3, 4], "repeated"),
    ([], [1, 2, 3], "expected 4 values"),
    (list(NAMES), [1, "a", 3, 4], "must be numbers"),
])
def test_joint_vector_refusals_name_the_problem(names: list[str], values: list[object], match: str) -> None:
    with pytest.raises(MessageError, match=match):
        joint_vector(names, values, "what")  # type: ignore[arg-type]


# --------------------------------------------------------------------------- reference samples

@dataclass
class Point:
    """The fields of trajectory_msgs/JointTrajectoryPoint that are read (rclpy's and rosbags' alike)."""

    positions: list[float] = field(default_factory=lambda: [0.1, 0.2, 0.3, 0.4])
    velocities: list[float] = field(default_factory=lambda: [1.0, 2.0, 3.0, 4.0])
    accelerations: list[float] = field(default_factory=lambda: [-1.0, -2.0, -3.0, -4.0])
    time_from_start: object = field(default_factory=lambda: SimpleNamespace(sec=2, nanosec=40_000_000))


def test_reference_sample_reorders_every_field_by_name_and_reads_the_time() -> None:
    names = ["wrist", "slew", "elbow", "shoulder"]  # value i belongs to names[i]
    pt = Point([4.0, 1.0, 3.0, 2.0], [40.0, 10.0, 30.0, 20.0], [-4.0, -1.0, -3.0, -2.0])
    s = reference_sample(names, [pt])
    assert s == ReferenceSample((1.0, 2.0, 3.0, 4.0), (10.0, 20.0, 30.0, 40.0), (-1.0, -2.0, -3.0, -4.0),
                                2.04)
    assert reference_sample([], [Point()]).positions == (0.1, 0.2, 0.3, 0.4)  # no names: joint order


def test_reference_sample_ignores_other_names_and_unrequested_fields() -> None:
    pt = Point([9.0, 0.1, 0.2, 0.3, 0.4], velocities=[], accelerations=[math.nan] * 5)
    s = reference_sample(["gripper", *NAMES], [pt], required=("positions",))
    assert s.positions == (0.1, 0.2, 0.3, 0.4) and s.velocities == () and s.accelerations == ()
    s = reference_sample(list(NAMES), [Point(velocities=[])], required=("positions",),
                         optional=("velocities",))
    assert s.velocities == ()  # optional and empty


@pytest.mark.parametrize(("names", "points", "kwargs", "match"), [
    (list(NAMES), [], {}, "exactly one trajectory point, got 0"),
    (list(NAMES), [Point(), Point()], {}, r"one point per sample, got 2"),
    (["slew", "shoulder", "elbow", "wirst"], [Point()], {}, r"joint_names: .*\['wrist'\] missing"),
    (["slew", "slew", "elbow", "wrist"], [Point()], {}, r"each once: \['slew'\] repeated"),
    (list(NAMES), [Point(positions=[0.0, 0.0, 0.0])], {}, r"point\.positions: expected 4 values .* got 3"),
    (list(NAMES), [Point(velocities=[])], {}, r"point\.velocities: expected 4 values .* got 0"),
    (list(NAMES), [Point(velocities=[1.0])], {"required": ("positions",), "optional": ("velocities",)},
     r"point\.velocities: expected 4 values"),
    (list(NAMES), [Point(accelerations=[0.0, math.nan, 0.0, 0.0])], {},
     r"point\.accelerations\[shoulder\]: must be finite, got non-finite nan"),
    (list(NAMES), [Point(positions=[0.0, 0.0, 0.0, "x"])], {}, r"point\.positions: values must be numbers"),
])
def test_reference_sample_refusals_name_the_problem(names: list[str], points: list[Point],
                                                    kwargs: dict[str, object], match: str) -> None:
    with pytest.raises(MessageError, match=match):
        reference_sample(names, points, "/arm/reference", **kwargs)  # type: ignore[arg-type]


def test_reference_sample_keeps_nan_when_told_to_read_as_recorded() -> None:
    s = reference_sample(list(NAMES), [Point(positions=[math.nan, 0.0, 0.0, 0.0])], finite=False)
    assert math.isnan(s.positions[0])
    assert joint_vector(list(NAMES), [math.inf, 0, 0, 0], "x", finite=False)[0] == math.inf


def test_stamps_durations_and_the_applied_input_convention() -> None:
    assert stamp_ns(SimpleNamespace(sec=3, nanosec=7)) == 3_000_000_007
    assert duration_s(SimpleNamespace(sec=1, nanosec=500_000_000)) == 1.5
    assert duration_s(None) == 0.0  # no time_from_start: 0 s
    assert APPLIED_U_SHIFT == 1 and "t_(k+1)" in APPLIED_U_CONVENTION
