"""BagWriter -> rosbags round trips, metadata.yaml as rosbag2 v9 writes it, the MCAP layout, flushing."""

from __future__ import annotations

import time
from pathlib import Path

import bag_samples as S
import pytest
import yaml
from rosbags.rosbag2 import Reader

from arm_supervisor.bag.errors import BagError
from arm_supervisor.bag.writer import BagWriter


@pytest.mark.parametrize("topic", sorted(S.SAMPLES))
def test_round_trip_with_rosbags(tmp_path: Path, topic: str) -> None:
    written = S.write_bag(tmp_path / "run", {topic: 40})
    msgtype, make, qos = S.SAMPLES[topic]
    with Reader(tmp_path / "run") as reader:
        assert reader.message_count == 40
        (conn,) = reader.connections
        assert (conn.topic, conn.msgtype, conn.msgcount) == (topic, msgtype, 40)
        assert conn.digest == S.STORE.hash_rihs01(msgtype)
        (rq,) = conn.ext.offered_qos_profiles
        assert rq.depth == qos.depth
        assert rq.reliability.name.lower() == qos.reliability
        assert rq.durability.name.lower() == qos.durability
        assert (rq.deadline.sec, rq.deadline.nsec) == qos.deadline
        got = [(t, bytes(raw)) for _c, t, raw in reader.messages()]
    assert got == written[topic]
    for k, (_t, raw) in enumerate(got):
        msg = S.STORE.deserialize_cdr(raw, msgtype)
        ref = make(k)
        assert S.STORE.serialize_cdr(msg, msgtype).tobytes() == S.STORE.serialize_cdr(ref, msgtype).tobytes()


def test_metadata_yaml_as_rosbag2_v9_writes_it(tmp_path: Path) -> None:
    written = S.write_bag(tmp_path / "run", {"/joint_states": 10, "/arm/status": 3})
    text = (tmp_path / "run" / "metadata.yaml").read_text()
    doc = yaml.safe_load(text)
    info = doc["rosbag2_bagfile_information"]
    assert list(info) == ["version", "storage_identifier", "duration", "starting_time", "message_count",
                          "topics_with_message_count", "compression_format", "compression_mode",
                          "relative_file_paths", "files", "custom_data", "ros_distro"]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    first = min(s for v in written.values() for s, _ in v)
    last = max(s for v in written.values() for s, _ in v)
    assert info["starting_time"] == {"nanoseconds_since_epoch": first}
    assert info["duration"] == {"nanoseconds": last - first}
    assert info["message_count"] == 13
    assert info["relative_file_paths"] == ["run_0.mcap"]
    assert info["files"] == [{"path": "run_0.mcap", "starting_time": {"nanoseconds_since_epoch": first},
                              "duration": {"nanoseconds": last - first}, "message_count": 13}]
    assert info["compression_format"] == "" and info["compression_mode"] == ""
    assert info["custom_data"] is None and "custom_data: ~" in text
    js = info["topics_with_message_count"][0]
    assert list(js["topic_metadata"]) == ["name", "type", "serialization_format", "offered_qos_profiles",
                                          "type_description_hash"]
    assert js["message_count"] == 10
    assert js["topic_metadata"]["type"] == "sensor_msgs/msg/JointState"
    assert js["topic_metadata"]["serialization_format"] == "cdr"
    assert js["topic_metadata"]["type_description_hash"].startswith("RIHS01_")
    assert js["topic_metadata"]["offered_qos_profiles"] == [{
        "history": "keep_last", "depth": 10, "reliability": "reliable", "durability": "volatile",
        "deadline": {"sec": 0, "nsec": 0}, "lifespan": {"sec": 0, "nsec": 0}, "liveliness": "system_default",
        "liveliness_lease_duration": {"sec": 0, "nsec": 0}, "avoid_ros_namespace_conventions": False}]
    st = info["topics_with_message_count"][1]["topic_metadata"]["offered_qos_profiles"][0]
    assert st["history"] == "unknown" and st["deadline"] == {"sec": 9223372036, "nsec": 854775807}
    # yaml-cpp layout: sequences indented under their key
    assert "\n  topics_with_message_count:\n    - topic_metadata:\n        name: /joint_states\n" in text


def test_mcap_layout_schemas_channels_chunks(tmp_path: Path) -> None:
    S.write_bag(tmp_path / "run", {"/joint_states": 10, "/arm/reference": 10})
    from mcap.reader import make_reader

    with open(tmp_path / "run" / "run_0.mcap", "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        assert reader.get_header().profile == "ros2"
        assert summary is not None and summary.statistics is not None
        assert summary.statistics.message_count == 20
        assert {c.compression for c in summary.chunk_indexes} == {"zstd"}
        assert {s.name: s.encoding for s in summary.schemas.values()} == {
            "sensor_msgs/msg/JointState": "ros2msg", "trajectory_msgs/msg/JointTrajectory": "ros2msg"}
        for ch in summary.channels.values():
            assert ch.message_encoding == "cdr"
            assert set(ch.metadata) == {"offered_qos_profiles", "topic_type_hash"}
            assert ch.metadata["offered_qos_profiles"].startswith("- history: keep_last\n  depth: 10\n")
        meta = list(reader.iter_metadata())
        assert meta[0].name == "rosbag2" and "version: 9" in meta[0].metadata["serialized_metadata"]


def test_writer_refuses_existing_directory_and_unknown_topic(tmp_path: Path) -> None:
    (tmp_path / "run").mkdir()
    with pytest.raises(BagError, match="exists already"):
        BagWriter(tmp_path / "run")
    with BagWriter(tmp_path / "new") as w, pytest.raises(BagError, match="not added"):
        w.write("/nope", 1, b"")


def test_time_based_flush(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    clock = [0.0]
    monkeypatch.setattr(time, "monotonic", lambda: clock[0])
    w = BagWriter(tmp_path / "run", flush_interval=0.5)
    w.add_topic("/clock", "rosgraph_msgs/msg/Clock")
    for k in range(100):  # 100 messages over 2 s of wall time -> a flush every 0.5 s
        clock[0] = k * 0.02
        w.write("/clock", S.T0 + k, S.cdr("/clock", k))
    assert w.flushes == 3
    clock[0] = 10.0
    assert w.maybe_flush() and w.flushes == 4  # the idle timer path
    assert not w.maybe_flush()
    w.close()
