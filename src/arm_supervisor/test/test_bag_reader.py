"""The bag reader: messages in time order, decoded from the bag's schemas; no rclpy needed."""

from __future__ import annotations

import sys
from pathlib import Path

import bag_samples as S
import pytest
from rosbags.highlevel import AnyReader

from arm_supervisor.bag.reader import deserialize_messages, read_messages

ALL = {"/joint_states": 30, "/arm/reference": 25, "/arm/status": 5, "/clock": 30,
       "/arm/planned_trajectory": 1}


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
    ours = list(read_messages(tmp_path / "run"))
    assert [m.log_time for m in ours] == sorted(m.log_time for m in ours)
    assert sorted((m.topic, m.log_time, m.data) for m in ours) == sorted(
        (t, s, d) for t, v in written.items() for s, d in v)
    decoded = list(deserialize_messages(tmp_path / "run", ["/joint_states"]))
    assert len(decoded) == 30 and decoded[3][1].position[0] == pytest.approx(0.03)


def test_bag_needs_no_rclpy(tmp_path: Path) -> None:
    """Check that every module of arm_supervisor.bag works in a process where rclpy cannot be imported."""
    import subprocess

    import arm_supervisor.bag

    root = Path(arm_supervisor.bag.__file__).parents[2]
    code = (
        "import sys; sys.modules['rclpy'] = None\n"
        f"sys.path[:0] = [{str(root)!r}, {str(Path(__file__).parent)!r}]\n"
        "import bag_samples as S\n"
        "from arm_supervisor.bag import errors, files, info, metadata, msgdefs, qos, reader, records\n"
        "from arm_supervisor.bag import reindex, scan, writer, yamlfmt\n"
        f"S.write_bag({str(tmp_path / 'run')!r}, {{'/joint_states': 3}})\n"
        f"print(info.bag_info({str(tmp_path / 'run')!r}).message_count)\n"
        f"assert len(list(reader.deserialize_messages({str(tmp_path / 'run')!r}))) == 3\n"
        f"assert not reindex.reindex({str(tmp_path / 'run')!r}).repaired\n"
        "assert 'rclpy' not in [m for m in sys.modules if sys.modules[m] is not None]\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "3"
