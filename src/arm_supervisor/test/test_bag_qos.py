"""QoS profiles in rosbag2's metadata form."""

from __future__ import annotations

import bag_samples as S
import pytest

from arm_supervisor.bag.errors import BagFormatError
from arm_supervisor.bag.qos import dump_qos_profiles, parse_qos_profiles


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
