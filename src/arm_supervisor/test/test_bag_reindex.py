"""Repair: a SIGKILLed writer's flushed chunks, truncated files and corrupt chunks."""

from __future__ import annotations

import shutil
from pathlib import Path

import bag_samples as S
import pytest
from rosbags.rosbag2 import Reader

from arm_supervisor.bag.errors import BagCorruptError, BagError, BagNotFoundError
from arm_supervisor.bag.info import bag_info
from arm_supervisor.bag.reader import read_messages
from arm_supervisor.bag.reindex import reindex
from arm_supervisor.bag.scan import scan_mcap
from arm_supervisor.bag.writer import BagWriter


def _kill_copy(src: Path, dst: Path, nbytes: int) -> None:
    """Copy a bag directory as a SIGKILLed writer leaves it: the first ``nbytes`` of the MCAP, no metadata."""
    dst.mkdir()
    data = (src / f"{src.name}_0.mcap").read_bytes()
    (dst / f"{dst.name}_0.mcap").write_bytes(data[:nbytes])


def test_flushed_chunks_survive_while_writer_is_open(tmp_path: Path) -> None:
    """What a flush puts on disk is recoverable without close (the SIGKILL case)."""
    w = BagWriter(tmp_path / "live", flush_interval=1e9)
    w.add_topic("/joint_states", "sensor_msgs/msg/JointState")
    for k in range(20):
        w.write("/joint_states", S.T0 + k * S.DT, S.cdr("/joint_states", k))
    w.flush()
    for k in range(20, 30):  # written but not flushed: lost on a kill
        w.write("/joint_states", S.T0 + k * S.DT, S.cdr("/joint_states", k))
    dead = tmp_path / "dead"
    dead.mkdir()
    shutil.copy(tmp_path / "live" / "live_0.mcap", dead / "dead_0.mcap")
    with pytest.raises(BagNotFoundError, match="reindex"):
        bag_info(dead)
    report = reindex(dead)
    assert report.repaired and report.messages == 20
    with Reader(dead) as r:
        assert [t for _c, t, _d in r.messages()] == [S.T0 + k * S.DT for k in range(20)]
    w.close()


@pytest.mark.parametrize("fraction", [0.35, 0.6, 0.85, 0.999])
def test_reindex_truncated_recovers_every_complete_chunk(tmp_path: Path, fraction: float) -> None:
    written = S.write_bag(tmp_path / "full", {"/joint_states": 300, "/arm/reference": 300},
                          chunk_size=16 * 1024)
    full = scan_mcap(tmp_path / "full" / "full_0.mcap")
    assert len(full.chunks) > 5
    size = full.size
    cut = int(size * fraction)
    # the messages of every chunk that ends before the cut must come back
    expected = 0
    for c in full.chunks:
        if c.offset + 9 + 8 * 4 + 4 + 4 + len(c.compression) + c.compressed_size <= cut:
            expected += c.message_count
    _kill_copy(tmp_path / "full", tmp_path / "dead", cut)
    with pytest.raises(BagError):
        bag_info(tmp_path / "dead")
    report = reindex(tmp_path / "dead")
    assert report.repaired and report.messages == expected
    assert report.lost_bytes > 0 and "ends" in report.problem
    assert report.backup is not None and report.backup.is_file()
    # what came back is exactly the first messages in write order
    order = sorted(((s, t, d) for t, v in written.items() for s, d in v))
    got = [(m.log_time, m.topic, m.data) for m in read_messages(tmp_path / "dead")]
    assert got == order[:expected]
    with Reader(tmp_path / "dead") as r:  # and rosbags reads the repaired bag
        assert r.message_count == expected
        for conn in r.connections:
            assert conn.ext.offered_qos_profiles[0].depth == 10
    # reindexing a complete bag changes nothing but metadata.yaml
    again = reindex(tmp_path / "dead")
    assert not again.repaired and again.messages == expected


def test_reindex_drops_a_corrupt_chunk_and_counts_it(tmp_path: Path) -> None:
    S.write_bag(tmp_path / "run", {"/joint_states": 400}, chunk_size=8 * 1024)
    mcap = tmp_path / "run" / "run_0.mcap"
    scan = scan_mcap(mcap)
    victim = scan.chunks[2]
    data = bytearray(mcap.read_bytes())
    start = victim.offset + 9 + 8 * 3 + 4 + 4 + len(victim.compression) + 8
    for i in range(start + 10, start + 40):
        data[i] ^= 0x5A
    mcap.write_bytes(bytes(data))
    with pytest.raises(BagCorruptError, match=f"chunk at byte {victim.offset}"):
        bag_info(tmp_path / "run")
    with pytest.raises(BagCorruptError):
        list(read_messages(tmp_path / "run"))
    report = reindex(tmp_path / "run")
    assert report.lost_chunks == 1 and report.lost_messages_known == victim.message_count > 0
    assert report.messages == 400 - victim.message_count
    assert bag_info(tmp_path / "run").message_count == report.messages
