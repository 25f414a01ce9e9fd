"""Recording integrity through the whole graph (issue 12): a stalled recorder, parameter strings that
look like YAML, a summary that cannot be written, a second bridge on the domain.

Each test runs ``ros2 run arm_supervisor graph`` (lockstep physics sim, every node its own process)
and checks the files independently of armlab's own readers (rosbags, json with NaN refused).
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import time
from pathlib import Path
from typing import Any

import pytest
from systest import read_bag, stamp

pytestmark = pytest.mark.ros


def run_graph(ros_process: Any, ros2_exe: Any, out: Path, *args: str) -> subprocess.Popen[str]:
    return ros_process([ros2_exe("arm_supervisor", "graph"), "--out", str(out), *args],
                       env={"PYTHONUNBUFFERED": "1", "MPLBACKEND": "Agg"})


def strict_json(path: Path) -> Any:
    def refuse(name: str) -> None:
        raise ValueError(f"{path}: not strict JSON ({name})")

    return json.loads(path.read_text(encoding="utf-8"), parse_constant=refuse)


def stall_recorder_mid_move(ros_process: Any, ros2_exe: Any, out: Path, seconds: float, *args: str
                            ) -> tuple[subprocess.Popen[str], str]:
    """Run the graph and SIGSTOP its recorder for ``seconds`` once the move has started."""
    proc = run_graph(ros_process, ros2_exe, out, "--no-compare", *args)
    assert proc.stdout is not None
    lines: list[str] = []
    recorder_pid = None
    stalled = False
    deadline = time.monotonic() + 150
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        lines.append(line)
        m = re.match(r"\[graph\] started recorder \(pid (\d+)\)", line)
        if m:
            recorder_pid = int(m.group(1))
        if not stalled and re.search(r"\[move\] move: move +sample (\d+)/", line):
            assert recorder_pid is not None
            os.kill(recorder_pid, signal.SIGSTOP)
            try:
                time.sleep(seconds)
            finally:
                os.kill(recorder_pid, signal.SIGCONT)
            stalled = True
    rest, _ = proc.communicate(timeout=60)
    text = "".join(lines) + rest
    assert stalled, "the move never got going:\n" + text[-4000:]
    return proc, text


@pytest.mark.slow  # the streamed runtime: the recorder usually catches up (not reliably provoked)
def test_a_recorder_stalled_mid_move_fails_the_graph_with_what_was_lost(
        tmp_path: Path, ros_process: Any, ros2_exe: Any) -> None:
    """SIGSTOP the recorder for 3 s mid-move (lockstep): graph exit 1, 'bag incomplete: ...'.

    Samples ('N of M samples') or a model topic's outputs ('/arm/dbm/feedforward answers N of M
    samples'): each N and M checked against the bag (read with rosbags) and summary.json.
    """
    out = tmp_path / "run"
    # a run longer than the publishers keep samples (1000): lockstep streams it at 30x+, so the stall
    # must outlast the recorder's share of it
    proc, text = stall_recorder_mid_move(ros_process, ros2_exe, out, 3.0, "--", "--duration", "60")
    assert proc.returncode == 1, text[-4000:]
    assert "[graph] recorder: exit 0" in text  # the recorder itself stored everything it got
    summary = strict_json(out / "summary.json")
    msgs = read_bag(out / "bag")
    origin, dt = summary["origin_stamp_ns"], summary["sample_time_s"] * 1e9
    whole = set(range(summary["samples_total"]))

    def held(topic: str) -> set[int]:
        return {round((stamp(m) - origin) / dt) for _, m in msgs[topic]} & whole

    # what the stall cost: run samples (their /arm/reference or /joint_states), or a model topic's
    # outputs (the model nodes stream as far ahead as move: their history wraps first), or both
    m = re.search(r"\[graph\] bag incomplete: (\d+) of (\d+) samples", text)
    lost_models = re.findall(r"bag incomplete: (/arm/\w+/feedforward) answers (\d+) of (\d+) samples", text)
    assert m is not None or lost_models, text[-4000:]
    assert re.search(r"\[graph\] FAILED \(bag incomplete: [^)]*\), exit 1", text), text[-2000:]
    assert summary["completed"]
    if m is not None:
        n, total = int(m.group(1)), int(m.group(2))
        assert total == summary["samples_seen"]
        assert len(held("/arm/reference") & held("/joint_states")) == n < total
    for topic, got, total in lost_models:
        assert int(total) == summary["samples_seen"] and len(held(topic)) == int(got) < int(total), topic
    n = len(held("/arm/reference") & held("/joint_states"))
    total = summary["samples_seen"]
    print(f"stall of 2 s: the bag holds {n} of {total} samples")


@pytest.mark.quiet_machine  # a real-time bridge (conftest._machine_share)
@pytest.mark.slow
def test_a_2s_stall_in_real_time_loses_nothing(tmp_path: Path, ros_process: Any, ros2_exe: Any) -> None:
    """At 25 Hz the publishers keep 100 samples (4 s) for the stalled recorder: the bag is whole."""
    out = tmp_path / "run"
    proc, text = stall_recorder_mid_move(ros_process, ros2_exe, out, 2.0, "--timing", "realtime", "--",
                                         "--duration", "8")
    assert proc.returncode == 0, text[-4000:]
    summary = strict_json(out / "summary.json")
    assert f"[graph] bag complete: all {summary['samples_seen']} samples of the run" in text


def test_yaml_syntax_in_out_reaches_every_node_and_the_bag_is_whole(
        tmp_path: Path, ros_process: Any, ros2_exe: Any) -> None:
    """--out with '#', ':', brackets, spaces, 'true' and a digits-only folder: everything lands in it."""
    out = tmp_path / "20261216" / "run #x: [a] true"
    proc = run_graph(ros_process, ros2_exe, out, "--no-compare")
    text, _ = proc.communicate(timeout=180)
    assert proc.returncode == 0, text[-4000:]
    assert (out / "bag" / "metadata.yaml").is_file() and (out / "summary.json").is_file()
    assert sorted(p.name for p in out.iterdir()) == ["bag", "graph.json", "logs", "params", "rig.yaml",
                                                     "summary.json"]
    summary = strict_json(out / "summary.json")
    assert summary["completed"] and summary["samples_seen"] == 141
    seen = summary["samples_seen"]
    assert f"[graph] bag complete: all {seen} samples of the run (81 of the planned move)" in text
    assert len(read_bag(out / "bag")["/arm/reference"]) >= 141
    assert "Traceback" not in text


def test_a_summary_that_cannot_be_written_fails_the_move_cleanly(
        tmp_path: Path, ros_process: Any, ros2_exe: Any) -> None:
    out = tmp_path / "run"
    (out / "summary.json").mkdir(parents=True)  # the move's summary file cannot be created
    proc = run_graph(ros_process, ros2_exe, out, "--no-compare")
    text, _ = proc.communicate(timeout=180)
    assert proc.returncode == 1, text[-4000:]
    assert f"error: move: cannot write the summary to {(out / 'summary.json').resolve()}: [Errno 21]" in text
    assert "[graph] move: exit 1" in text and "Traceback" not in text
    assert (out / "bag" / "metadata.yaml").is_file()


def test_graph_refuses_to_start_beside_another_bridge(tmp_path: Path, ros_process: Any,
                                                      ros2_exe: Any) -> None:
    graph = ros2_exe("arm_supervisor", "graph")
    bridge = ros_process([ros2_exe("arm_daq_bridge", "daq_bridge"), "--ros-args", "-p", "backend:=sim"])

    def check() -> subprocess.CompletedProcess[str]:
        return subprocess.run([graph, "--domain-check-only"], env=dict(os.environ), capture_output=True,
                              text=True, timeout=60)

    deadline = time.monotonic() + 30
    res = check()
    while res.returncode != 2 and time.monotonic() < deadline:
        res = check()
    assert res.returncode == 2, res.stdout + res.stderr
    assert "another arm is already running on ROS_DOMAIN_ID=" in res.stderr and "daq_bridge" in res.stderr
    out = tmp_path / "run"
    run = subprocess.run([graph, "--out", str(out)], env=dict(os.environ), capture_output=True, text=True,
                         timeout=60)
    assert run.returncode == 2, run.stdout + run.stderr
    assert "error: graph: another arm is already running" in run.stderr
    # the nodes start beside the domain check, but move (the only one that activates) never does,
    # and the output folder the graph made is removed
    assert "started move" not in run.stdout and not out.exists(), run.stdout
    bridge.send_signal(signal.SIGINT)
    bridge.wait(timeout=20)
    deadline = time.monotonic() + 30
    res = check()
    while res.returncode != 0 and time.monotonic() < deadline:
        res = check()
    assert res.returncode == 0 and "no daq_bridge" in res.stdout, res.stdout + res.stderr
