"""QoS profiles in rosbag2's metadata form."""

from __future__ import annotations

import bag_samples as S
import pytest

from arm_supervisor.bag.errors import BagFormatError
from arm_supervisor.bag.qos import (
    DURABILITY,
    HISTORY,
    LIVELINESS,
    RELIABILITY,
    dump_qos_profiles,
    parse_qos_profiles,
    policy_name,
)


def test_qos_string_round_trip_and_v8_integers() -> None:
    profiles = [S.CONTROL, S.GRAPH]
    text = dump_qos_profiles(profiles)
    assert parse_qos_profiles(text) == profiles
    assert dump_qos_profiles([]) == "[]" and parse_qos_profiles("[]") == []
    v8 = "- history: 1\n  depth: 10\n  reliability: 2\n  durability: 1\n  deadline: {sec: 0, nsec: 0}\n" \
         "  lifespan: {sec: 0, nsec: 0}\n  liveliness: 1\n  liveliness_lease_duration: {sec: 0, nsec: 0}\n" \
         "  avoid_ros_namespace_conventions: false"
    (q,) = parse_qos_profiles(v8)
    assert (q.history, q.reliability, q.durability, q.liveliness) == (
        "keep_last", "best_effort", "transient_local", "automatic")
    with pytest.raises(BagFormatError, match="offered_qos_profiles"):
        parse_qos_profiles("{not: a list}")


def test_policy_tables_name_rclpy_enum_values() -> None:
    """The one QoS table agrees with rclpy's own enums (independent truth), retired values included."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, LivelinessPolicy, ReliabilityPolicy

    for table, enum in ((HISTORY, HistoryPolicy), (RELIABILITY, ReliabilityPolicy),
                        (DURABILITY, DurabilityPolicy), (LIVELINESS, LivelinessPolicy)):
        members = {m.value: m.name.lower() for m in enum}
        for v in range(-1, len(table) + 2):
            assert policy_name(table, v) == members.get(v, "unknown"), (enum.__name__, v)
    # `topic --qos-*` offers ros2cli's choices: rclpy's short keys
    assert list(HISTORY) == HistoryPolicy.short_keys()
    assert list(RELIABILITY) == ReliabilityPolicy.short_keys()
    assert list(DURABILITY) == DurabilityPolicy.short_keys()


def test_recorder_converts_an_rclpy_profile_through_the_tables() -> None:
    from rclpy.duration import Duration
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile, ReliabilityPolicy

    from arm_supervisor.recorder_node import profile_from_qos

    q = QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=3, reliability=ReliabilityPolicy.BEST_EFFORT,
                   durability=DurabilityPolicy.TRANSIENT_LOCAL, liveliness=LivelinessPolicy.MANUAL_BY_TOPIC,
                   deadline=Duration(seconds=2, nanoseconds=5))
    p = profile_from_qos(q)
    assert (p.history, p.depth, p.reliability, p.durability, p.liveliness) == (
        "keep_all", 3, "best_effort", "transient_local", "manual_by_topic")
    assert p.deadline == (2, 5) and p.lifespan == (0, 0)
    assert parse_qos_profiles(dump_qos_profiles([p])) == [p]
