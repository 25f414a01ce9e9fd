"""The recorder as a separate process: clean finalisation on SIGINT/SIGTERM, repair after SIGKILL."""

from __future__ import annotations

import array
import itertools
import math
import os
import signal
import subprocess
import time
from pathlib import Path
from typing import Any

import pytest
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore
from rostest_util import Lines, Spinner, wait_until

pytestmark = pytest.mark.ros


def _publisher_node(ctx: Any) -> tuple[Any, dict[str, Any], list[bytes]]:
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import JointState
    from trajectory_msgs.msg import JointTrajectory

    from arm_description.ros_common import qos_for

    node = rclpy.create_node("recorder_test_pub", context=ctx)
    pubs = {"/joint_states": node.create_publisher(JointState, "/joint_states", qos_for("/joint_states")),
            "/arm/planned_trajectory": node.create_publisher(
                JointTrajectory, "/arm/planned_trajectory", qos_for("/arm/planned_trajectory")),
            "/arm/status": node.create_publisher(DiagnosticArray, "/arm/status", qos_for("/arm/status"))}
    wire: list[bytes] = []  # the bytes of /joint_states as any subscriber receives them
    node.create_subscription(JointState, "/joint_states", wire.append, qos_for("/joint_states"), raw=True)
    return node, pubs, wire


def _joint_state(k: int) -> Any:
    from sensor_msgs.msg import JointState

    m = JointState()
    m.header.stamp.sec, m.header.stamp.nanosec = 1000 + k // 25, (k % 25) * 40_000_000
    m.name = ["slew", "shoulder", "elbow", "wrist"]
    m.position = [0.01 * k, 0.2, -0.3, 0.4]
    m.velocity = [1.0, 2.0, 3.0, 4.0]
    m.effort = [float(k), 0.0, -1.0, 100.0]
    return m


def _start_recorder(ros_process: Any, ros2_exe: Any, out: Path, *extra: str) -> tuple[Any, Lines]:
    proc = ros_process([ros2_exe("arm_supervisor", "recorder"), "--ros-args", "-p", f"output:={out}", *extra])
    lines = Lines(proc)
    assert lines.wait_for("recording to", 20), lines.text()
    return proc, lines


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_recorder_finalises_on_signal(tmp_path: Path, ros_process: Any, ros2_exe: Any, rclpy_context: Any,
                                      sig: int) -> None:
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    out = tmp_path / "run" / "bag"
    node, pubs, wire = _publisher_node(rclpy_context)
    spin = Spinner(node, rclpy_context)
    plan = JointTrajectory(joint_names=["slew"], points=[JointTrajectoryPoint(positions=[1.0])])
    pubs["/arm/planned_trajectory"].publish(plan)  # latched: published before the recorder exists
    proc, lines = _start_recorder(ros_process, ros2_exe, out)
    try:
        assert wait_until(lambda: pubs["/joint_states"].get_subscription_count() >= 2, 15)
        assert wait_until(lambda: pubs["/arm/status"].get_subscription_count() >= 1, 15)
        time.sleep(1.0)  # discovery is asymmetric: let the recorder's readers match our writers too
        n = 60
        for k in range(n):
            pubs["/joint_states"].publish(_joint_state(k))
            if k % 20 == 0:
                status = DiagnosticStatus(level=b"\x01", name="x")
                pubs["/arm/status"].publish(DiagnosticArray(status=[status]))
            time.sleep(0.004)
        assert wait_until(lambda: len(wire) == n, 5)
        time.sleep(0.5)
        os.killpg(proc.pid, sig)
        assert proc.wait(timeout=15) == 0, lines.text()
    finally:
        spin.stop()
    assert lines.wait_for("bag written:", 2), lines.text()
    assert f"bag written: {out}" in lines.text()
    with Reader(out) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        # /tf (one per joint state) and /tf_static (once) are synthesised by the recorder (tfbag)
        assert counts == {"/joint_states": n, "/arm/planned_trajectory": 1, "/arm/status": 3,
                          "/tf": n, "/tf_static": 1}
        qos = {c.topic: c.ext.offered_qos_profiles for c in reader.connections}
        assert qos["/arm/planned_trajectory"][0].durability.name == "TRANSIENT_LOCAL"
        assert qos["/joint_states"][0].reliability.name == "RELIABLE"
        raw = [bytes(d) for c, _t, d in reader.messages() if c.topic == "/joint_states"]
    assert raw == wire  # byte-identical to what was on the wire
    with AnyReader([out]) as reader:  # every message deserialises (types from the bag's schemas)
        stamps = []
        for conn, t, data in reader.messages():
            msg = reader.deserialize(data, conn.msgtype)
            stamps.append(t)
            if conn.topic == "/joint_states":
                assert msg.name == ["slew", "shoulder", "elbow", "wrist"]
        assert stamps == sorted(stamps)
        js = [reader.deserialize(d, c.msgtype) for c, _t, d in reader.messages()
              if c.topic == "/joint_states"]
    assert [round(m.position[0] / 0.01) for m in js] == list(range(n))


def test_sigkill_then_reindex_loses_at_most_the_last_second(tmp_path: Path, ros_process: Any, ros2_exe: Any,
                                                            rclpy_context: Any) -> None:
    out = tmp_path / "killed"
    node, pubs, _wire = _publisher_node(rclpy_context)
    spin = Spinner(node, rclpy_context)
    proc, _lines = _start_recorder(ros_process, ros2_exe, out)
    sent: list[float] = []
    try:
        assert wait_until(lambda: pubs["/joint_states"].get_subscription_count() >= 2, 15)
        time.sleep(1.0)
        for k in range(300):  # 100 Hz for 3 s
            pubs["/joint_states"].publish(_joint_state(k))
            sent.append(time.monotonic())
            time.sleep(max(0.0, sent[0] + (k + 1) * 0.01 - time.monotonic()))
        os.killpg(proc.pid, signal.SIGKILL)
        killed = time.monotonic()
        proc.wait(timeout=5)
    finally:
        spin.stop()
    assert not (out / "metadata.yaml").exists()
    bag = ros2_exe("arm_supervisor", "bag")
    info = subprocess.run([bag, "info", str(out)], capture_output=True, text=True, timeout=60)
    assert info.returncode == 2 and info.stderr.startswith("error: ") and "reindex" in info.stderr
    assert "Traceback" not in info.stderr
    rep = subprocess.run([bag, "reindex", str(out)], capture_output=True, text=True, timeout=60)
    assert rep.returncode == 0, rep.stderr
    assert "repaired" in rep.stdout
    with Reader(out) as reader:
        got = [round(reader_msg_pos(d)) for c, _t, d in reader.messages() if c.topic == "/joint_states"]
    assert got == list(range(len(got)))  # a gap-free prefix of what was sent
    must_have = sum(1 for t in sent if t < killed - 1.0)
    assert len(got) >= must_have, f"recovered {len(got)} of {len(sent)}, needed {must_have}"
    print(f"SIGKILL: recovered {len(got)}/{len(sent)} messages; lost the last "
          f"{killed - sent[len(got) - 1] if got else float('nan'):.3f} s")


_STORE = get_typestore(Stores.ROS2_JAZZY)
BALLAST = 4000  # doubles of velocity per message in the SIGINT trials


def reader_msg_pos(data: bytes) -> float:
    """position[0] / 0.01 of a recorded JointState."""
    msg = _STORE.deserialize_cdr(data, "sensor_msgs/msg/JointState")
    return float(msg.position[0]) / 0.01


def test_recorder_refuses_existing_output(tmp_path: Path, ros_process: Any, ros2_exe: Any) -> None:
    (tmp_path / "bag").mkdir()
    exe = ros2_exe("arm_supervisor", "recorder")
    proc = ros_process([exe, "--ros-args", "-p", f"output:={tmp_path / 'bag'}"])
    out, _ = proc.communicate(timeout=30)
    assert proc.returncode == 2
    assert "error:" in out and "exists already" in out and "Traceback" not in out


@pytest.mark.parametrize("param,value,needle", [
    ("flush_interval", "1e9", "flush_interval=1000000000.0: must be a finite number in [0.01, 5] s"),
    ("flush_interval", ".nan", "flush_interval=nan: must be a finite number in [0.01, 5] s"),
    ("flush_interval", "0.0", "flush_interval=0.0: must be a finite number in [0.01, 5] s"),
    ("flush_interval", "-1.0", "flush_interval=-1.0: must be a finite number"),
    ("queue_depth", "0", "queue_depth=0: must be in [1, 1000000]"),
])
def test_recorder_refuses_unbounded_parameters(tmp_path: Path, ros_process: Any, ros2_exe: Any,
                                               param: str, value: str, needle: str) -> None:
    """flush_interval bounds what a SIGKILL loses (1e9 lost a whole recording): exit 2, no bag."""
    bag = tmp_path / "bag"
    proc = ros_process([ros2_exe("arm_supervisor", "recorder"), "--ros-args", "-p", f"output:={bag}",
                        "-p", f"{param}:={value}"])
    out, _ = proc.communicate(timeout=30)
    assert proc.returncode == 2, out
    assert needle in out and "Traceback" not in out
    assert not bag.exists()


def test_drain_takes_the_backlog_before_closing(tmp_path: Path, rclpy_context: Any) -> None:
    """A recorder that fell behind keeps what the middleware queued for it (in-process node)."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile
    from sensor_msgs.msg import JointState

    from arm_supervisor.recorder_node import Recorder, drain

    rec = Recorder(output=str(tmp_path / "bag"), topics=["/joint_states"], context=rclpy_context)
    ex = SingleThreadedExecutor(context=rclpy_context)
    ex.add_node(rec)
    node = rclpy.create_node("drain_test_pub", context=rclpy_context)
    pub = node.create_publisher(JointState, "/joint_states", QoSProfile(depth=1000))
    end = time.monotonic() + 15
    while pub.get_subscription_count() < 1 and time.monotonic() < end:
        ex.spin_once(timeout_sec=0.05)
    end = time.monotonic() + 1.0
    while time.monotonic() < end:
        ex.spin_once(timeout_sec=0.05)
    for k in range(300):  # the recorder does not spin meanwhile: a backlog
        pub.publish(_joint_state(k))
    time.sleep(0.5)
    assert rec.writer.message_count == 0
    taken, seconds = drain(ex, rec)
    # 300 joint states + the 300 /tf messages and one /tf_static the recorder synthesises from them
    assert taken == 601 and rec.writer.message_count == 601, (taken, seconds)
    assert seconds < 3.0
    path = rec.finish()
    rec.destroy_node()
    with Reader(path) as reader:
        got = [round(reader_msg_pos(d)) for c, _t, d in reader.messages() if c.topic == "/joint_states"]
    assert got == list(range(300))


def _sigint_trials(tmp_path: Path, ros_process: Any, ros2_exe: Any, ctx: Any, trials: int,
                   seed: int) -> list[str]:
    """SIGINT a recorder ``trials`` times at a random moment of a 500 Hz stream; the failures found.

    flush_interval 0.02 s and 32 kB messages: the writer finishes a chunk of ~300 kB about every 10
    messages and spends a good part of its time compressing them, so a signal often arrives while a
    chunk is being written (where the former handler's KeyboardInterrupt lost it).
    Each trial must exit 0, print the count it stored, and store a gap-free run of the stream.
    """
    import random

    rng = random.Random(seed)
    ballast = array.array("d", (math.sin(i) for i in range(BALLAST)))  # 32 kB per message
    node, pubs, _wire = _publisher_node(ctx)
    spin = Spinner(node, ctx)
    failures: list[str] = []
    k = 0
    try:
        for trial in range(trials):
            out = tmp_path / f"trial{trial}"
            proc, lines = _start_recorder(ros_process, ros2_exe, out, "-p", "flush_interval:=0.02",
                                          "-p", "topics:=['/joint_states']", "-p", "tf:=false")
            assert wait_until(lambda: pubs["/joint_states"].get_subscription_count() >= 2, 15)
            time.sleep(0.3)
            t0 = time.monotonic()
            stop_at = t0 + rng.uniform(0.3, 0.8)
            sent_sigint = False
            while proc.poll() is None and time.monotonic() < t0 + 20:
                msg = _joint_state(k)
                msg.velocity = ballast
                pubs["/joint_states"].publish(msg)
                k += 1
                if not sent_sigint and time.monotonic() >= stop_at:
                    os.killpg(proc.pid, signal.SIGINT)
                    sent_sigint = True
                time.sleep(0.002)
            code = proc.wait(timeout=10)
            text = lines.text()
            with Reader(out) as reader:
                got = [round(reader_msg_pos(d)) for c, _t, d in reader.messages()
                       if c.topic == "/joint_states"]
            printed = f"({len(got)} messages: /joint_states {len(got)})"
            gaps = [(a, b) for a, b in itertools.pairwise(got) if b != a + 1]
            if code != 0 or printed not in text or gaps or not got:
                failures.append(f"trial {trial}: exit {code}, stored {len(got)}, gaps {gaps[:3]}; "
                                f"{text[-400:]}")
    finally:
        spin.stop()
    return failures


def test_sigint_during_a_stream_never_loses_a_chunk(tmp_path: Path, ros_process: Any, ros2_exe: Any,
                                                    rclpy_context: Any) -> None:
    """3 SIGINT trials (the slow variant runs 20): exit 0, every stored message counted, no gap."""
    failures = _sigint_trials(tmp_path, ros_process, ros2_exe, rclpy_context, trials=3, seed=12)
    assert not failures, "\n".join(failures)


@pytest.mark.slow
def test_sigint_during_a_stream_never_loses_a_chunk_20_trials(tmp_path: Path, ros_process: Any, ros2_exe: Any,
                                                              rclpy_context: Any) -> None:
    """Issue 12's experiment: 20 Ctrl-C trials under a stream, 0 messages lost and exit 0 in each."""
    failures = _sigint_trials(tmp_path, ros_process, ros2_exe, rclpy_context, trials=20, seed=20)
    assert not failures, f"{len(failures)} of 20 trials failed:\n" + "\n".join(failures)


def test_recorder_hears_sigint_while_its_ros_clock_stands_still(tmp_path: Path, ros_process: Any,
                                                                ros2_exe: Any) -> None:
    """A ROS clock that does not advance (sim time, no /clock) must not make the recorder deaf.

    Stand-in for a backward wall-clock step (which cannot be made here without changing the
    machine's clock): the former recorder's timers ran on ROS time and its executor waited for
    them without a timeout, so with nothing to receive it never got back to Python to see SIGINT.
    """
    out = tmp_path / "bag"
    proc, lines = _start_recorder(ros_process, ros2_exe, out, "-p", "use_sim_time:=true",
                                  "-p", "topics:=['/nothing_here']")
    time.sleep(1.5)
    os.killpg(proc.pid, signal.SIGINT)
    try:
        code = proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=5)
        pytest.fail("the recorder ignored SIGINT for 10 s (deaf while its ROS clock stood still)")
    assert code == 0, lines.text()
    assert lines.wait_for("bag written:", 2) and (out / "metadata.yaml").is_file()


def test_a_bag_that_lost_a_chunk_fails_the_recorder(tmp_path: Path, rclpy_context: Any,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    """The count check after close: a chunk lost inside the writer -> error naming the loss, exit 1."""
    import sys

    from test_bagcheck import interrupt_inside_chunk_flush

    from arm_supervisor.recorder_node import Recorder, finalise

    rec = Recorder(output=str(tmp_path / "bag"), topics=["/joint_states"], context=rclpy_context)
    try:
        rec.writer.add_topic("/joint_states", "sensor_msgs/msg/JointState")
        from rclpy.serialization import serialize_message

        for k in range(80):
            rec.writer.write("/joint_states", 10**18 + k * 40_000_000, serialize_message(_joint_state(k)))
        tracer, state = interrupt_inside_chunk_flush(1)
        previous = sys.gettrace()  # coverage's tracer: put it back afterwards
        sys.settrace(tracer)
        try:
            with pytest.raises(KeyboardInterrupt):
                rec.writer.flush()
        finally:
            sys.settrace(previous)
        assert state["fired"]
        for k in range(80, 100):
            rec.writer.write("/joint_states", 10**18 + k * 40_000_000, serialize_message(_joint_state(k)))
        capsys.readouterr()
        assert finalise(rec, None) == 1
    finally:
        rec.destroy_node()
    err = capsys.readouterr().err
    assert "error: finalising the bag:" in err
    assert "the bag holds 20 messages but 100 were written (80 lost)" in err
    with Reader(tmp_path / "bag") as reader:  # independent reader: only the last 20 are there
        assert sum(1 for _ in reader.messages()) == 20


@pytest.mark.parametrize("name", ["20261216", "run #x: [a] true", "1e3"])
def test_bag_record_output_names_that_look_like_yaml(tmp_path: Path, ros_process: Any, ros2_exe: Any,
                                                     name: str) -> None:
    """`bag record -o NAME` (relative, as typed): the bag is at exactly NAME, however it reads as YAML."""
    out = tmp_path / name
    proc = ros_process([ros2_exe("arm_supervisor", "bag"), "record", "-o", name, "/joint_states",
                        "/arm/status"], cwd=str(tmp_path))
    lines = Lines(proc)
    assert lines.wait_for("recording 2 topics", 20), lines.text()
    assert f"recording to {name}\n" in lines.text() + "\n"
    os.killpg(proc.pid, signal.SIGINT)
    assert proc.wait(timeout=15) == 0, lines.text()
    assert (out / "metadata.yaml").is_file() and [p.name for p in tmp_path.iterdir()] == [name]


def test_bag_record_refuses_a_bad_topic_name(tmp_path: Path, ros2_exe: Any) -> None:
    res = subprocess.run([ros2_exe("arm_supervisor", "bag"), "record", "-o", str(tmp_path / "b"), "/a #b"],
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 2 and res.stderr.startswith("error: topic '/a #b': ")
    assert "Traceback" not in res.stderr and not (tmp_path / "b").exists()
