"""``move`` and ``identify`` interrupted mid-run (SIGINT / SIGTERM): the bridge deactivated, exit 130.

Their ``main`` is :func:`arm_description.ros_common.run_node`: the signal only sets a stop request,
the run's loop ends between callbacks, and the shutdown (deactivate the bridge, say so, exit 130;
identify: stop the recorder, finalise the bag, write identify.json) runs with the ROS context valid.
Real processes: a lone lockstep ``daq_bridge`` and the executable under test.
"""

from __future__ import annotations

import json
import re
import signal
import subprocess
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

pytestmark = pytest.mark.ros


def _read_until(proc: subprocess.Popen[Any], pattern: str, timeout: float) -> tuple[bool, list[str]]:
    assert proc.stdout is not None
    lines: list[str] = []
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        lines.append(line)
        if re.search(pattern, line):
            return True, lines
    return False, lines


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_move_interrupted_mid_move_deactivates_the_bridge_and_exits_130(
        sig: int, ros_process: Callable[..., subprocess.Popen[Any]], ros2_exe: Callable[[str, str], str],
        tmp_path: Path) -> None:
    ros_process([ros2_exe("arm_daq_bridge", "daq_bridge"), "--ros-args", "-p", "timing:=lockstep",
                 "-p", "plant:=physics", "-p", "control:=servo"])
    summary = tmp_path / "summary.json"
    # a long run (30 s move, 30 s hold: 1510 samples), so that it is far from over when the signal comes
    move = ros_process([ros2_exe("arm_supervisor", "move"), "--duration", "30", "--hold-goal", "30",
                        "--lookahead", "0.5",
                        "--summary", str(summary), "--ros-args", "-p", "models:=['']",
                        "-p", "wait_timeout:=30.0"], env={"PYTHONUNBUFFERED": "1"})
    seen, lines = _read_until(move, r"move: move +sample (\d\d+)/", 90)
    assert seen, "the move never got going:\n" + "".join(lines)[-4000:]
    move.send_signal(sig)
    rest, _ = move.communicate(timeout=30)
    text = "".join(lines) + rest
    assert move.returncode == 130, text[-4000:]
    assert "move: interrupted: bridge deactivated" in text and "move: interrupted" in text, text[-3000:]
    assert "Traceback" not in text
    assert not summary.exists()  # interrupted before the summary: none written


def test_identify_interrupted_deactivates_finalises_the_bag_and_records_it(
        ros_process: Callable[..., subprocess.Popen[Any]], ros2_exe: Callable[[str, str], str],
        tmp_path: Path) -> None:
    out = tmp_path / "ident"
    proc = ros_process([ros2_exe("arm_supervisor", "identify"), "--plant", "table2", "--samples", "20000",
                        "--out", str(out), "--no-fit"], env={"PYTHONUNBUFFERED": "1"})
    seen, lines = _read_until(proc, r"identify: \[#+\.*\] \d+/20000 +10 %", 120)
    assert seen, "the experiment never got going:\n" + "".join(lines)[-4000:]
    proc.send_signal(signal.SIGINT)
    rest, _ = proc.communicate(timeout=60)
    text = "".join(lines) + rest
    assert proc.returncode == 130, text[-4000:]
    assert "identify: interrupted" in text and "identify: bridge deactivated" in text, text[-3000:]
    assert "Traceback" not in text
    info = json.loads((out / "identify.json").read_text())
    assert info["failure"] == "interrupted" and 2000 <= info["samples_done"] < 20000, info
    assert (out / "bag" / "metadata.yaml").is_file()  # the recorder was stopped cleanly
    logs = {p.name for p in (out / "logs").iterdir()}
    assert logs == {"recorder.log", "daq_bridge.log"}, logs
    assert "FAILED (exit 130)" in text
