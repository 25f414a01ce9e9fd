"""System tests of the move: the whole graph, every node its own process, lockstep physics sim.

Runs ``ros2 run arm_supervisor graph`` (the README's main command) three times:

* the paper's move: the bag reads back with rosbags (every message deserialises, >= 81 reference
  samples, stamps monotonic), FEM and DBM outputs exist for every reference sample, every
  reference was streamed before its sample and the bridge's servo applied an input (within +-100)
  at every sample of the run, no sample lacked its values, and the end effector ends within 5 mm
  and 0.5 deg of the goal (FK of the last recorded joint angles);
* a longer move in real time with the bridge SIGKILLed mid-move: the supervisor fails with a
  non-zero exit and says why, the graph exits non-zero, and the recorder finalises its bag;
* a longer move in real time with ``/arm/estop`` called mid-move: the bridge reports it and the
  supervisor fails.

Needs `make build` (installed executables) and the network rule (conftest refuses otherwise).
"""

from __future__ import annotations

import itertools
import json
import math
import os
import re
import signal
import subprocess
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from systest import exe, read_bag, stamp

pytestmark = pytest.mark.ros

JOINTS = ["slew", "shoulder", "elbow", "wrist"]
CONTROL_TOPICS = ["/joint_states", "/arm/reference", "/arm/fem/joint_torque", "/arm/fem/feedforward",
                  "/arm/dbm/feedforward"]


def run_graph(ros_process: Any, ros2_exe: Any, out: Path, *args: str) -> subprocess.Popen[str]:
    return ros_process([ros2_exe("arm_supervisor", "graph"), "--out", str(out), *args],
                       env={"PYTHONUNBUFFERED": "1", "MPLBACKEND": "Agg"})


@pytest.fixture(scope="module")
def paper_run(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """One run of the paper's move through the graph (shared by the checks below)."""
    from arm_description.rosenv import network_env_problem

    env = dict(os.environ)
    problem = network_env_problem(env)
    if problem is not None:
        pytest.fail(f"refusing to start a ROS process: {problem}", pytrace=False)
    env.update({"PYTHONUNBUFFERED": "1", "MPLBACKEND": "Agg"})
    out = tmp_path_factory.mktemp("paper") / "run"
    t0 = time.monotonic()
    proc = subprocess.run([exe("arm_supervisor", "graph"), "--out", str(out)], env=env,
                          capture_output=True, text=True, timeout=180, start_new_session=True)
    return {"out": out, "proc": proc, "text": proc.stdout + proc.stderr, "seconds": time.monotonic() - t0}


def test_graph_runs_the_paper_move_and_reports(paper_run: dict[str, Any]) -> None:
    text = paper_run["text"]
    assert paper_run["proc"].returncode == 0, text[-6000:]
    out: Path = paper_run["out"]
    assert f"[graph] bag: {out / 'bag'}" in text
    for node in ("recorder", "daq_bridge", "fem_feedforward", "dbm_feedforward"):
        assert f"[graph] {node}: exit 0 after SIGINT" in text, text[-4000:]
    assert "[graph] move: exit 0" in text
    summary = json.loads((out / "summary.json").read_text())
    assert summary["completed"] and summary["within_tolerance"] and summary["move_samples"] == 81
    m = re.search(r"\[graph\] report: (\S+)", text)
    assert m is not None and Path(m.group(1)).is_file(), text[-3000:]
    assert (Path(m.group(1)).parent / "metrics.json").is_file()


def test_bag_reads_back_completely_with_monotonic_stamps(paper_run: dict[str, Any]) -> None:
    bag = paper_run["out"] / "bag"
    msgs = read_bag(bag)
    meta = (bag / "metadata.yaml").read_text()
    assert "version: 9" in meta and "storage_identifier: mcap" in meta
    assert len(msgs["/arm/reference"]) >= 81
    assert len(msgs["/arm/planned_trajectory"]) == 1
    plan = msgs["/arm/planned_trajectory"][0][1]
    assert len(plan.points) == 81
    assert all(len(p.positions) == len(p.velocities) == len(p.accelerations) == 4 for p in plan.points)
    assert [p.time_from_start.sec + p.time_from_start.nanosec * 1e-9 for p in plan.points][-1] == \
        pytest.approx(3.2)
    for topic in [*CONTROL_TOPICS, "/clock"]:
        assert msgs.get(topic), f"no messages on {topic}"
        times = [t for t, _ in msgs[topic]]
        assert times == sorted(times), f"log times of {topic} not monotonic"
    for topic in CONTROL_TOPICS:
        stamps = [stamp(m) for _, m in msgs[topic]]
        assert all(b > a for a, b in itertools.pairwise(stamps)), f"header stamps of {topic} not increasing"
    for _, ref in msgs["/arm/reference"]:
        assert len(ref.points) == 1 and list(ref.joint_names) == JOINTS
    # lockstep: every node ran on /clock and the recorder's log times are the simulated time (as
    # `ros2 bag record --use-sim-time`), so `bag play --clock` gives a /clock in the stamps' range
    js = [(t, stamp(m)) for t, m in msgs["/joint_states"]]
    assert max(t for t, _ in js) < max(s for _, s in js) + 10**9  # simulated, not wall time (~1.8e18 ns)
    assert js[-1][0] >= js[0][1]  # and on the stamps' time line (the recorder's clock lags a little)
    # the bridge publishes /clock once per sample it steps: the bag holds every tick, none lost
    ticks = [m.clock.sec * 10**9 + m.clock.nanosec for _, m in msgs["/clock"]]
    assert {b - a for a, b in itertools.pairwise(ticks)} == {40_000_000}, "the bag lost /clock ticks"
    params = {f.stem: yaml.safe_load(f.read_text()) for f in (paper_run["out"] / "params").glob("*.yaml")}
    assert set(params) >= {"recorder", "description_publisher", "daq_bridge", "fem_feedforward",
                           "dbm_feedforward", "move"}
    for node, doc in params.items():  # every node of the graph was started on /clock
        assert next(iter(doc.values()))["ros__parameters"]["use_sim_time"] is True, node


def test_fem_and_dbm_outputs_exist_for_every_reference_sample(paper_run: dict[str, Any]) -> None:
    msgs = read_bag(paper_run["out"] / "bag")
    refs = [stamp(m) for _, m in msgs["/arm/reference"]]
    for topic in ("/arm/fem/feedforward", "/arm/fem/joint_torque", "/arm/dbm/feedforward"):
        got = {stamp(m): m for _, m in msgs[topic]}
        missing = [s for s in refs if s not in got]
        assert not missing, f"{topic}: no output for {len(missing)} of {len(refs)} reference samples"
        assert all(len(got[s].effort) == 4 and all(math.isfinite(v) for v in got[s].effort) for s in refs)
    # every reference was streamed before its sample was published (ahead of the bridge), every run
    # sample has its /joint_states, and the input applied there (the next sample's effort) is within
    # +-100 and not all zero during the move
    js = {stamp(m): (t, m) for t, m in msgs["/joint_states"]}
    summary = json.loads((paper_run["out"] / "summary.json").read_text())
    origin = summary["origin_stamp_ns"]
    run = sorted(s for s in refs if s >= origin)  # earlier ones: the models' probes (inactive bridge)
    assert all(s in js for s in run) and len(run) == summary["references_streamed"] == 141
    period = run[1] - run[0]
    applied = [js[s + period][1].effort for s in run if s + period in js]
    assert len(applied) >= len(run) - 1 and all(abs(v) <= 100.0 for e in applied for v in e)
    assert sum(any(v != 0.0 for v in e) for e in applied) >= 81
    # the bridge never lacked a sample's values (no hold, no watchdog, nothing late)
    status = [dict((kv.key, kv.value) for kv in m.status[0].values) for _, m in msgs["/arm/status"]]
    last_active = [v for v in status if v["state"] == "active"][-1]
    assert last_active["watchdog_misses"] == "0" and last_active["late_samples"] == "0", last_active


def test_end_effector_ends_within_5mm_and_half_a_degree_of_the_goal(paper_run: dict[str, Any]) -> None:
    from arm_description import kinematics as kin
    from arm_description.params import load_arm
    from arm_description.trajectory import PAPER_GOAL

    arm = load_arm()
    msgs = read_bag(paper_run["out"] / "bag")
    last = msgs["/joint_states"][-1][1]
    theta = np.array([last.position[list(last.name).index(j)] for j in JOINTS])
    xyz, pitch = kin.fk(theta, arm)
    err_mm = 1000 * float(np.linalg.norm(xyz - np.array(PAPER_GOAL.xyz)))
    err_deg = math.degrees(pitch - PAPER_GOAL.pitch)
    assert err_mm < 5.0, f"end effector {err_mm:.2f} mm from the goal"
    assert abs(err_deg) < 0.5, f"pitch {err_deg:+.3f} deg off the goal"


@pytest.mark.quiet_machine  # a real-time bridge (conftest._machine_share)
def test_killing_the_bridge_mid_move_fails_the_run_and_the_bag_is_finalised(
        tmp_path: Path, ros_process: Any, ros2_exe: Any) -> None:
    out = tmp_path / "run"
    proc = run_graph(ros_process, ros2_exe, out, "--no-compare", "--timing", "realtime", "--",
                     "--duration", "8")
    assert proc.stdout is not None
    lines: list[str] = []
    bridge_pid = None
    killed_at_ns = None
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        lines.append(line)
        m = re.match(r"\[graph\] started daq_bridge \(pid (\d+)\)", line)
        if m:
            bridge_pid = int(m.group(1))
        m = re.search(r"\[move\] move: move +sample (\d+)/(\d+)", line)
        if m and killed_at_ns is None and int(m.group(1)) >= 40:
            assert bridge_pid is not None
            os.kill(bridge_pid, signal.SIGKILL)  # a crash: no clean shutdown of the bridge
            killed_at_ns = time.time_ns()
    rest, _ = proc.communicate(timeout=60)
    text = "".join(lines) + rest
    assert killed_at_ns is not None, "the move never got going:\n" + text[-4000:]
    assert proc.returncode not in (0, None), text[-4000:]
    # the supervisor noticed by itself (its /joint_states watchdog) and exited non-zero
    assert "stopped publishing /joint_states" in text, text[-4000:]
    m = re.search(r"\[graph\] move: exit (-?\d+)", text)
    assert m is not None and int(m.group(1)) == 1, text[-3000:]
    assert "daq_bridge exited with status -9" in text
    summary = json.loads((out / "summary.json").read_text())
    assert not summary["completed"] and summary["samples_seen"] < summary["samples_total"]
    # the recorder finalised: metadata written, every message deserialises
    bag = out / "bag"
    assert (bag / "metadata.yaml").is_file(), text[-3000:]
    assert f"[graph] bag: {bag}" in text
    msgs = read_bag(bag)
    js = msgs["/joint_states"]
    assert js, "no joint states recorded before the kill"
    # nothing from the bridge after it died (small margin for delivery)
    assert max(t for t, _ in js) < killed_at_ns + 200_000_000


@pytest.mark.quiet_machine  # a real-time bridge (conftest._machine_share)
def test_estop_mid_move_fails_the_run(tmp_path: Path, ros_process: Any, ros2_exe: Any,
                                      rclpy_context: Any) -> None:
    """/arm/estop during the move: the bridge reports it and the supervisor exits non-zero."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from std_srvs.srv import Trigger

    out = tmp_path / "run"
    proc = run_graph(ros_process, ros2_exe, out, "--no-compare", "--timing", "realtime", "--",
                     "--duration", "8")
    assert proc.stdout is not None
    node = rclpy.create_node("estop_test", context=rclpy_context)
    client = node.create_client(Trigger, "/arm/estop")
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(node)
    lines: list[str] = []
    answered = None
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        lines.append(line)
        if answered is None and re.search(r"\[move\] move: move +sample (\d+)/", line):
            assert client.wait_for_service(timeout_sec=10.0)
            future = client.call_async(Trigger.Request())
            end = time.monotonic() + 10
            while not future.done() and time.monotonic() < end:
                executor.spin_once(timeout_sec=0.05)
            answered = future.result()
    executor.shutdown()
    node.destroy_node()
    rest, _ = proc.communicate(timeout=60)
    text = "".join(lines) + rest
    assert answered is not None and answered.success, text[-3000:]
    assert proc.returncode == 1, text[-4000:]
    assert "move: FAILED: the bridge reports 'estop'" in text, text[-4000:]
    m = re.search(r"\[graph\] move: exit (-?\d+)", text)
    assert m is not None and int(m.group(1)) == 1
    summary = json.loads((out / "summary.json").read_text())
    assert not summary["completed"] and "estop" in summary["failure"]
    assert (out / "bag" / "metadata.yaml").is_file()
