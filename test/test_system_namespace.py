"""Two arms on one ROS domain: ``graph --namespace`` (every node its own process, lockstep physics sim).

* A solo run in the default namespace, then two lockstep graphs at once in the same domain
  (``--namespace arm1`` and ``--namespace arm2``): both exit 0 with a report; each bag holds only
  its own arm's topics (``/arm1/joint_states``, ``/arm1/clock`` ... and nothing of the other arm,
  no global ``/clock``); every sample's stamp in a bag is its own bridge's simulated time (two
  clocks on one ``/clock`` would interleave); the moves match the solo run: the same seeds, the
  same goal tolerance, and the per-joint tracking RMS within :data:`RMS_TOLERANCE_DEG` of the solo
  run's. Per sample they differ: lockstep keeps wall pace until a stream begins, so each run starts
  at another simulated time (another stretch of the seeded sensor noise). Measured: the RMS of
  three runs by hand (one solo, two concurrent) spread by at most 0.39 deg (elbow).
* A graph in an occupied namespace is refused (exit 2, nothing created), a graph in another
  namespace is not.
* A bad ``--namespace`` is refused with exit 2 before anything starts.
"""

from __future__ import annotations

import itertools
import json
import os
import re
import subprocess
import time
from pathlib import Path
from typing import Any

import pytest
from systest import exe, read_bag, stamp

pytestmark = pytest.mark.ros

#: |tracking RMS (namespaced run) - tracking RMS (solo run)| per joint, deg (measured spread 0.39)
RMS_TOLERANCE_DEG = 1.0
#: what a move's bag holds, relative to the arm's namespace
OWN_TOPICS = ("joint_states", "clock", "arm/reference", "arm/status", "arm/planned_trajectory",
              "arm/fem/feedforward", "arm/fem/joint_torque", "arm/dbm/feedforward", "tf", "tf_static",
              "robot_description")


def _env() -> dict[str, str]:
    from arm_description.rosenv import network_env_problem

    env = dict(os.environ)
    problem = network_env_problem(env)
    if problem is not None:
        pytest.fail(f"refusing to start a ROS process: {problem}", pytrace=False)
    env.update({"PYTHONUNBUFFERED": "1", "MPLBACKEND": "Agg"})
    return env


def _graph(out: Path, *args: str) -> subprocess.Popen[str]:
    return subprocess.Popen([exe("arm_supervisor", "graph"), "--out", str(out), "--no-figures", *args],
                            env=_env(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True)


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """A solo run, then arm1 and arm2 at once on the same domain."""
    base = tmp_path_factory.mktemp("ns")
    out: dict[str, Any] = {}
    solo = _graph(base / "solo")
    out["solo"] = (base / "solo", solo.communicate(timeout=180)[0], solo.returncode)
    procs = {name: _graph(base / name, "--namespace", name) for name in ("arm1", "arm2")}
    for name, proc in procs.items():
        out[name] = (base / name, proc.communicate(timeout=240)[0], proc.returncode)
    return out


@pytest.mark.parametrize("name", ["arm1", "arm2"])
def test_two_namespaced_graphs_at_once_both_succeed_with_a_report(runs: dict[str, Any], name: str) -> None:
    out, text, code = runs[name]
    assert code == 0, text[-6000:]
    assert f"namespace /{name}" in text
    m = re.search(r"\[graph\] report: (\S+)", text)
    assert m is not None and Path(m.group(1)).is_file(), text[-3000:]
    report = Path(m.group(1)).read_text(encoding="utf-8")
    assert f"namespace of the arm: /{name}" in report and f"/{name}/joint_states" in report
    assert "bag complete: all" in text
    assert json.loads((out / "graph.json").read_text())["namespace"] == f"/{name}"


@pytest.mark.parametrize("name", ["arm1", "arm2"])
def test_each_bag_holds_only_its_own_arms_topics(runs: dict[str, Any], name: str) -> None:
    out, text, code = runs[name]
    assert code == 0, text[-3000:]
    msgs = read_bag(out / "bag")  # rosbags, not armlab's reader
    topics = set(msgs)
    expected = {f"/{name}/{t}" for t in OWN_TOPICS}
    assert topics == expected, sorted(topics ^ expected)
    # its own simulated clock: lockstep /clock is the bridge's sample time, one tick per sample,
    # strictly increasing by the sample time (another bridge's clock mixed in would break it)
    clock = [int(m.clock.sec) * 10**9 + int(m.clock.nanosec) for _, m in msgs[f"/{name}/clock"]]
    steps = {b - a for a, b in itertools.pairwise(clock)}
    assert steps == {40_000_000}, sorted(steps)[:5]
    js = [stamp(m) for _, m in msgs[f"/{name}/joint_states"]]
    assert set(js) <= set(clock)
    # the status names its arm on the global /diagnostics convention
    assert all(st.name == f"{name}/arm_daq_bridge" for _, m in msgs[f"/{name}/arm/status"] for st in m.status)


def test_the_namespaced_moves_match_the_solo_run(runs: dict[str, Any]) -> None:
    solo_out, solo_text, solo_code = runs["solo"]
    assert solo_code == 0, solo_text[-4000:]
    solo = json.loads((solo_out / "summary.json").read_text())
    solo_topics = set(read_bag(solo_out / "bag"))
    assert "/joint_states" in solo_topics and "/clock" in solo_topics  # the default names, as always
    for name in ("arm1", "arm2"):
        out, text, code = runs[name]
        assert code == 0, text[-3000:]
        s = json.loads((out / "summary.json").read_text())
        for key in ("samples_total", "move_samples", "request", "sample_time_s"):
            assert s[key] == solo[key], key
        assert s["completed"] and s["within_tolerance"]
        for joint, rms in solo["tracking_rms_deg"].items():
            assert abs(s["tracking_rms_deg"][joint] - rms) <= RMS_TOLERANCE_DEG, (name, joint, s, solo)
        rig = json.loads((out / "graph.json").read_text())["rig"]
        assert rig == json.loads((solo_out / "graph.json").read_text())["rig"]  # the same rig and seed


def test_a_graph_in_an_occupied_namespace_is_refused(tmp_path: Path, ros_process: Any, ros2_exe: Any) -> None:
    bridge = ros_process([ros2_exe("arm_daq_bridge", "daq_bridge"), "--ros-args", "-r", "__ns:=/arm1",
                          "-p", "timing:=lockstep"], env={"PYTHONUNBUFFERED": "1"})
    deadline = time.monotonic() + 30
    lines: list[str] = []
    while time.monotonic() < deadline:  # up: it passed its own check for another bridge and runs
        line = bridge.stdout.readline()
        lines.append(line)
        if "daq_bridge: backend" in line or bridge.poll() is not None:
            break
    assert bridge.poll() is None, "".join(lines)
    env = _env()
    busy = subprocess.run([exe("arm_supervisor", "graph"), "--namespace", "arm1", "--out",
                           str(tmp_path / "dup")], env=env, capture_output=True, text=True, timeout=120)
    assert busy.returncode == 2, busy.stdout + busy.stderr
    assert "another arm is already running in namespace /arm1" in busy.stderr
    assert not (tmp_path / "dup").exists()
    other = subprocess.run([exe("arm_supervisor", "graph"), "--namespace", "arm2", "--domain-check-only"],
                           env=env, capture_output=True, text=True, timeout=60)
    assert other.returncode == 0, other.stdout + other.stderr
    default = subprocess.run([exe("arm_supervisor", "graph"), "--domain-check-only"],
                             env=env, capture_output=True, text=True, timeout=60)
    assert default.returncode == 0, default.stdout + default.stderr


@pytest.mark.parametrize("bad", ["1arm", "arm1/", "arm//1", "arm-1", "~arm", "arm 1", "a__b"])
def test_a_bad_namespace_is_refused_before_anything_starts(tmp_path: Path, bad: str) -> None:
    res = subprocess.run([exe("arm_supervisor", "graph"), "--namespace", bad, "--out", str(tmp_path / "x")],
                         env=_env(), capture_output=True, text=True, timeout=60)
    assert res.returncode == 2, res.stdout + res.stderr
    assert f"--namespace {bad!r}" in res.stderr and "is not a ROS namespace" in res.stderr
    assert not (tmp_path / "x").exists()
