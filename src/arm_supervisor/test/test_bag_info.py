"""``bag info``'s summary and the precise errors for every kind of bad bag."""

from __future__ import annotations

from pathlib import Path

import bag_samples as S
import pytest

from arm_supervisor.bag.errors import BagCorruptError, BagFormatError, BagNotFoundError, BagTruncatedError
from arm_supervisor.bag.info import bag_info, format_info
from arm_supervisor.bag.reindex import reindex

ALL = {"/joint_states": 30, "/arm/reference": 25, "/arm/status": 5, "/clock": 30,
       "/arm/planned_trajectory": 1}


def test_info_summary(tmp_path: Path) -> None:
    S.write_bag(tmp_path / "run", ALL)
    info = bag_info(tmp_path / "run")
    assert info.message_count == sum(ALL.values())
    assert {t.name: t.message_count for t in info.topics} == ALL
    assert info.chunk_compression == "zstd" and info.storage == "mcap" and info.version == 9
    assert info.duration == info.end - info.start > 0
    text = format_info(info)
    assert "Messages:          91" in text and "Type: sensor_msgs/msg/JointState | Count: 30" in text
    # a file inside the bag works too
    assert bag_info(tmp_path / "run" / "run_0.mcap").message_count == 91


def test_precise_errors(tmp_path: Path) -> None:
    with pytest.raises(BagNotFoundError, match="no such bag"):
        bag_info(tmp_path / "missing")
    S.write_bag(tmp_path / "run", {"/clock": 5})
    meta = tmp_path / "run" / "metadata.yaml"
    good = meta.read_text()
    meta.write_text("rosbag2_bagfile_information: {version: 9}\n")
    with pytest.raises(BagFormatError, match="key 'storage_identifier' missing"):
        bag_info(tmp_path / "run")
    meta.write_text(good.replace("storage_identifier: mcap", "storage_identifier: sqlite3"))
    with pytest.raises(BagFormatError, match="sqlite3"):
        bag_info(tmp_path / "run")
    meta.write_text(good.replace("message_count: 5", "message_count: 7"))
    with pytest.raises(BagFormatError, match="stale"):
        bag_info(tmp_path / "run")
    meta.write_text("rosbag2_bagfile_information: [unclosed\n")
    with pytest.raises(BagFormatError, match="not valid YAML"):
        bag_info(tmp_path / "run")
    meta.write_text(good)
    mcap = tmp_path / "run" / "run_0.mcap"
    blob = mcap.read_bytes()
    mcap.write_bytes(blob[:-20])
    with pytest.raises(BagTruncatedError, match="reindex"):
        bag_info(tmp_path / "run")
    mcap.write_bytes(b"")
    with pytest.raises(BagTruncatedError, match="empty"):
        bag_info(tmp_path / "run")
    mcap.write_bytes(b"SQLite format 3\x00" + bytes(100))
    with pytest.raises(BagFormatError, match="not an MCAP file"):
        bag_info(tmp_path / "run")
    mcap.write_bytes(blob[:8] + b"\x77" + bytes(30))
    with pytest.raises(BagCorruptError, match="opcode 0x77"):
        bag_info(tmp_path / "run")
    with pytest.raises(BagCorruptError, match="nothing recoverable"):
        reindex(tmp_path / "run")
    (tmp_path / "run" / "run_0.mcap").unlink()
    with pytest.raises(BagNotFoundError, match="missing"):
        bag_info(tmp_path / "run")
