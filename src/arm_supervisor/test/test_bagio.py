"""BagWriter -> rosbags round trips, metadata.yaml as rosbag2 v9 writes it, repair and errors."""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

import bag_samples as S
import pytest
import yaml
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import Reader
from rosbags.typesys import get_types_from_msg

from arm_supervisor import bagio

ALL = {"/joint_states": 30, "/arm/reference": 25, "/arm/status": 5, "/clock": 30,
       "/arm/planned_trajectory": 1}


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


def test_mixed_topics_read_back_in_time_order(tmp_path: Path) -> None:
    written = S.write_bag(tmp_path / "run", ALL)
    with AnyReader([tmp_path / "run"], default_typestore=S.STORE) as reader:  # checks schema hashes
        counts: dict[str, int] = {}
        last = 0
        for conn, t, raw in reader.messages():
            reader.deserialize(raw, conn.msgtype)
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
            assert t >= last
            last = t
    assert counts == {t: len(v) for t, v in written.items()}
    ours = list(bagio.read_messages(tmp_path / "run"))
    assert [m.log_time for m in ours] == sorted(m.log_time for m in ours)
    assert sorted((m.topic, m.log_time, m.data) for m in ours) == sorted(
        (t, s, d) for t, v in written.items() for s, d in v)
    decoded = list(bagio.deserialize_messages(tmp_path / "run", ["/joint_states"]))
    assert len(decoded) == 30 and decoded[3][1].position[0] == pytest.approx(0.03)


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


def test_schema_text_is_rosbag2_concatenation() -> None:
    enc, text = bagio.message_definition("trajectory_msgs/msg/JointTrajectory")
    assert enc == "ros2msg"
    sep = "\n" + "=" * 80 + "\n"
    parts = text.split(sep)
    assert [p.split("\n", 1)[0] for p in parts[1:]] == [
        "MSG: std_msgs/Header", "MSG: builtin_interfaces/Time", "MSG: trajectory_msgs/JointTrajectoryPoint",
        "MSG: builtin_interfaces/Duration"]
    share = Path(sys.prefix) / "share" / "trajectory_msgs" / "msg" / "JointTrajectory.msg"
    if share.is_file():  # the installed .msg text, comments and all, comes first
        assert parts[0] == share.read_text()
    types = get_types_from_msg(text, "trajectory_msgs/msg/JointTrajectory")
    assert "trajectory_msgs/msg/JointTrajectoryPoint" in types
    # DiagnosticStatus' dependency comes depth-first, before std_msgs/Header
    _, diag = bagio.message_definition("diagnostic_msgs/msg/DiagnosticArray")
    heads = [p.split("\n", 1)[0] for p in diag.split(sep)[1:]]
    assert heads == ["MSG: diagnostic_msgs/DiagnosticStatus", "MSG: diagnostic_msgs/KeyValue",
                     "MSG: std_msgs/Header", "MSG: builtin_interfaces/Time"]


def test_qos_string_round_trip_and_v8_integers() -> None:
    profiles = [S.CONTROL, S.GRAPH]
    text = bagio.dump_qos_profiles(profiles)
    assert bagio.parse_qos_profiles(text) == profiles
    assert bagio.dump_qos_profiles([]) == "[]" and bagio.parse_qos_profiles("[]") == []
    v8 = "- history: 1\n  depth: 10\n  reliability: 2\n  durability: 1\n  deadline: {sec: 0, nsec: 0}\n" \
         "  lifespan: {sec: 0, nsec: 0}\n  liveliness: 1\n  liveliness_lease_duration: {sec: 0, nsec: 0}\n" \
         "  avoid_ros_namespace_conventions: false"
    (q,) = bagio.parse_qos_profiles(v8)
    assert (q.history, q.reliability, q.durability, q.liveliness) == (
        "keep_last", "best_effort", "transient_local", "automatic")
    with pytest.raises(bagio.BagFormatError, match="offered_qos_profiles"):
        bagio.parse_qos_profiles("{not: a list}")


def test_info_summary(tmp_path: Path) -> None:
    S.write_bag(tmp_path / "run", ALL)
    info = bagio.bag_info(tmp_path / "run")
    assert info.message_count == sum(ALL.values())
    assert {t.name: t.message_count for t in info.topics} == ALL
    assert info.chunk_compression == "zstd" and info.storage == "mcap" and info.version == 9
    assert info.duration == info.end - info.start > 0
    text = bagio.format_info(info)
    assert "Messages:          91" in text and "Type: sensor_msgs/msg/JointState | Count: 30" in text
    # a file inside the bag works too
    assert bagio.bag_info(tmp_path / "run" / "run_0.mcap").message_count == 91


def test_writer_refuses_existing_directory_and_unknown_topic(tmp_path: Path) -> None:
    (tmp_path / "run").mkdir()
    with pytest.raises(bagio.BagError, match="exists already"):
        bagio.BagWriter(tmp_path / "run")
    with bagio.BagWriter(tmp_path / "new") as w, pytest.raises(bagio.BagError, match="not added"):
        w.write("/nope", 1, b"")


def _kill_copy(src: Path, dst: Path, nbytes: int) -> None:
    """Copy a bag directory as a SIGKILLed writer leaves it: the first ``nbytes`` of the MCAP, no metadata."""
    dst.mkdir()
    data = (src / f"{src.name}_0.mcap").read_bytes()
    (dst / f"{dst.name}_0.mcap").write_bytes(data[:nbytes])


def test_flushed_chunks_survive_while_writer_is_open(tmp_path: Path) -> None:
    """What a flush puts on disk is recoverable without close (the SIGKILL case)."""
    w = bagio.BagWriter(tmp_path / "live", flush_interval=1e9)
    w.add_topic("/joint_states", "sensor_msgs/msg/JointState")
    for k in range(20):
        w.write("/joint_states", S.T0 + k * S.DT, S.cdr("/joint_states", k))
    w.flush()
    for k in range(20, 30):  # written but not flushed: lost on a kill
        w.write("/joint_states", S.T0 + k * S.DT, S.cdr("/joint_states", k))
    dead = tmp_path / "dead"
    dead.mkdir()
    shutil.copy(tmp_path / "live" / "live_0.mcap", dead / "dead_0.mcap")
    with pytest.raises(bagio.BagNotFoundError, match="reindex"):
        bagio.bag_info(dead)
    report = bagio.reindex(dead)
    assert report.repaired and report.messages == 20
    with Reader(dead) as r:
        assert [t for _c, t, _d in r.messages()] == [S.T0 + k * S.DT for k in range(20)]
    w.close()


def test_time_based_flush(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    clock = [0.0]
    monkeypatch.setattr(bagio.time, "monotonic", lambda: clock[0])
    w = bagio.BagWriter(tmp_path / "run", flush_interval=0.5)
    w.add_topic("/clock", "rosgraph_msgs/msg/Clock")
    for k in range(100):  # 100 messages over 2 s of wall time -> a flush every 0.5 s
        clock[0] = k * 0.02
        w.write("/clock", S.T0 + k, S.cdr("/clock", k))
    assert w.flushes == 3
    clock[0] = 10.0
    assert w.maybe_flush() and w.flushes == 4  # the idle timer path
    assert not w.maybe_flush()
    w.close()


@pytest.mark.parametrize("fraction", [0.35, 0.6, 0.85, 0.999])
def test_reindex_truncated_recovers_every_complete_chunk(tmp_path: Path, fraction: float) -> None:
    written = S.write_bag(tmp_path / "full", {"/joint_states": 300, "/arm/reference": 300},
                          chunk_size=16 * 1024)
    full = bagio.scan_mcap(tmp_path / "full" / "full_0.mcap")
    assert len(full.chunks) > 5
    size = full.size
    cut = int(size * fraction)
    # the messages of every chunk that ends before the cut must come back
    expected = 0
    for c in full.chunks:
        if c.offset + 9 + 8 * 4 + 4 + 4 + len(c.compression) + c.compressed_size <= cut:
            expected += c.message_count
    _kill_copy(tmp_path / "full", tmp_path / "dead", cut)
    with pytest.raises(bagio.BagError):
        bagio.bag_info(tmp_path / "dead")
    report = bagio.reindex(tmp_path / "dead")
    assert report.repaired and report.messages == expected
    assert report.lost_bytes > 0 and "ends" in report.problem
    assert report.backup is not None and report.backup.is_file()
    # what came back is exactly the first messages in write order
    order = sorted(((s, t, d) for t, v in written.items() for s, d in v))
    got = [(m.log_time, m.topic, m.data) for m in bagio.read_messages(tmp_path / "dead")]
    assert got == order[:expected]
    with Reader(tmp_path / "dead") as r:  # and rosbags reads the repaired bag
        assert r.message_count == expected
        for conn in r.connections:
            assert conn.ext.offered_qos_profiles[0].depth == 10
    # reindexing a complete bag changes nothing but metadata.yaml
    again = bagio.reindex(tmp_path / "dead")
    assert not again.repaired and again.messages == expected


def test_reindex_drops_a_corrupt_chunk_and_counts_it(tmp_path: Path) -> None:
    S.write_bag(tmp_path / "run", {"/joint_states": 400}, chunk_size=8 * 1024)
    mcap = tmp_path / "run" / "run_0.mcap"
    scan = bagio.scan_mcap(mcap)
    victim = scan.chunks[2]
    data = bytearray(mcap.read_bytes())
    start = victim.offset + 9 + 8 * 3 + 4 + 4 + len(victim.compression) + 8
    for i in range(start + 10, start + 40):
        data[i] ^= 0x5A
    mcap.write_bytes(bytes(data))
    with pytest.raises(bagio.BagCorruptError, match=f"chunk at byte {victim.offset}"):
        bagio.bag_info(tmp_path / "run")
    with pytest.raises(bagio.BagCorruptError):
        list(bagio.read_messages(tmp_path / "run"))
    report = bagio.reindex(tmp_path / "run")
    assert report.lost_chunks == 1 and report.lost_messages_known == victim.message_count > 0
    assert report.messages == 400 - victim.message_count
    assert bagio.bag_info(tmp_path / "run").message_count == report.messages


def test_precise_errors(tmp_path: Path) -> None:
    with pytest.raises(bagio.BagNotFoundError, match="no such bag"):
        bagio.bag_info(tmp_path / "missing")
    S.write_bag(tmp_path / "run", {"/clock": 5})
    meta = tmp_path / "run" / "metadata.yaml"
    good = meta.read_text()
    meta.write_text("rosbag2_bagfile_information: {version: 9}\n")
    with pytest.raises(bagio.BagFormatError, match="key 'storage_identifier' missing"):
        bagio.bag_info(tmp_path / "run")
    meta.write_text(good.replace("storage_identifier: mcap", "storage_identifier: sqlite3"))
    with pytest.raises(bagio.BagFormatError, match="sqlite3"):
        bagio.bag_info(tmp_path / "run")
    meta.write_text(good.replace("message_count: 5", "message_count: 7"))
    with pytest.raises(bagio.BagFormatError, match="stale"):
        bagio.bag_info(tmp_path / "run")
    meta.write_text("rosbag2_bagfile_information: [unclosed\n")
    with pytest.raises(bagio.BagFormatError, match="not valid YAML"):
        bagio.bag_info(tmp_path / "run")
    meta.write_text(good)
    mcap = tmp_path / "run" / "run_0.mcap"
    blob = mcap.read_bytes()
    mcap.write_bytes(blob[:-20])
    with pytest.raises(bagio.BagTruncatedError, match="reindex"):
        bagio.bag_info(tmp_path / "run")
    mcap.write_bytes(b"")
    with pytest.raises(bagio.BagTruncatedError, match="empty"):
        bagio.bag_info(tmp_path / "run")
    mcap.write_bytes(b"SQLite format 3\x00" + bytes(100))
    with pytest.raises(bagio.BagFormatError, match="not an MCAP file"):
        bagio.bag_info(tmp_path / "run")
    mcap.write_bytes(blob[:8] + b"\x77" + bytes(30))
    with pytest.raises(bagio.BagCorruptError, match="opcode 0x77"):
        bagio.bag_info(tmp_path / "run")
    with pytest.raises(bagio.BagCorruptError, match="nothing recoverable"):
        bagio.reindex(tmp_path / "run")
    (tmp_path / "run" / "run_0.mcap").unlink()
    with pytest.raises(bagio.BagNotFoundError, match="missing"):
        bagio.bag_info(tmp_path / "run")


def test_bagio_needs_no_rclpy(tmp_path: Path) -> None:
    """Check that bagio works in a process where rclpy cannot be imported."""
    import subprocess

    code = (
        "import sys; sys.modules['rclpy'] = None\n"
        f"sys.path[:0] = [{str(Path(bagio.__file__).parents[1])!r}, {str(Path(__file__).parent)!r}]\n"
        "import bag_samples as S\n"
        "from arm_supervisor import bagio\n"
        f"S.write_bag({str(tmp_path / 'run')!r}, {{'/joint_states': 3}})\n"
        f"print(bagio.bag_info({str(tmp_path / 'run')!r}).message_count)\n"
        "assert 'rclpy' not in [m for m in sys.modules if sys.modules[m] is not None]\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "3"
