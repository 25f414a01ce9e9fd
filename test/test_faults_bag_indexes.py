"""Fault test: one damaged message-index record in a recorded bag, end to end (issue 12, item 7).

The issue: ``compare`` refused a bag with one bad message-index record and sent the user to
``bag reindex``, which found the storage file "complete" and changed nothing. Now the bag tools
read past the bad index (a warning names the fix) and ``bag reindex`` rebuilds the indexes, after
which ``compare`` accepts the bag. The damage is the issue's: 64 garbage bytes written over a
message-index record between two chunks of a copy of the shipped ``bags/paper_move_physics/bag``.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import pytest
from systest import exe

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[1]
MOVE_BAG = ROOT / "bags" / "paper_move_physics" / "bag"


def _message_index_records(data: bytes) -> list[int]:
    pos, out = 8, []
    while pos + 9 <= len(data):
        op, length = data[pos], int.from_bytes(data[pos + 1:pos + 9], "little")
        if op == 0x07:
            out.append(pos)
        if op == 0x0F:
            break
        pos += 9 + length
    return out


def _run(args: list[str]) -> subprocess.CompletedProcess[str]:
    from arm_description.rosenv import network_env_problem

    env = dict(os.environ, PYTHONUNBUFFERED="1", MPLBACKEND="Agg")
    problem = network_env_problem(env)
    if problem is not None:
        pytest.fail(f"refusing to start a ROS process: {problem}", pytrace=False)
    return subprocess.run(args, env=env, capture_output=True, text=True, timeout=180)


def test_bad_message_index_then_reindex_then_compare(tmp_path: Path) -> None:
    """Expected: ``bag info`` exit 0 with a warning naming ``bag reindex``; ``bag reindex`` exit 0
    saying the indexes were rebuilt and nothing lost; ``compare`` then exit 0 with its report;
    the rebuilt bag holds exactly the original's messages."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    bag = tmp_path / "bag"
    shutil.copytree(MOVE_BAG, bag)
    mcap = next(bag.glob("*.mcap"))
    data = bytearray(mcap.read_bytes())
    recs = _message_index_records(bytes(data))
    pos = recs[len(recs) // 2]
    data[pos:pos + 64] = bytes((i * 37 + 11) % 256 for i in range(64))
    mcap.write_bytes(bytes(data))

    info = _run([exe("arm_supervisor", "bag"), "info", str(bag)])
    assert info.returncode == 0 and "Traceback" not in info.stderr, info.stderr
    assert "warning:" in info.stderr and "ros2 bag reindex" in info.stderr, info.stderr

    fixed = _run([exe("arm_supervisor", "bag"), "reindex", str(bag)])
    assert fixed.returncode == 0, fixed.stdout + fixed.stderr
    assert "indexes rebuilt" in fixed.stdout and "lost: nothing" in fixed.stdout, fixed.stdout

    out = tmp_path / "report"
    cmp_ = _run([exe("arm_supervisor", "compare"), str(bag), "--out", str(out)])
    assert cmp_.returncode == 0, cmp_.stdout + cmp_.stderr
    assert (out / "report.md").is_file()

    again = _run([exe("arm_supervisor", "bag"), "info", str(bag)])
    assert again.returncode == 0 and "warning" not in again.stderr, again.stderr

    store = get_typestore(Stores.ROS2_JAZZY)

    def messages(path: Path) -> list[tuple[str, int, bytes]]:
        with AnyReader([path], default_typestore=store) as reader:
            return [(c.topic, t, bytes(d)) for c, t, d in reader.messages()]

    assert messages(bag) == messages(MOVE_BAG)
