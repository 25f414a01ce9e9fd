"""The installed ``daq_bridge`` as a separate process, driven by in-process rclpy nodes."""

from __future__ import annotations

import math
import signal
import subprocess
import time
from collections.abc import Callable
from typing import Any

import pytest

pytestmark = pytest.mark.ros

NAMES = ["slew", "shoulder", "elbow", "wrist"]


def _spin_until(executor: Any, cond: Callable[[], bool], timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.05)
        if cond():
            return True
    return cond()


def _status_values(msg: Any) -> dict[str, str]:
    return {kv.key: kv.value for kv in msg.status[0].values}


class Servo:
    """A deterministic servo: on /joint_states(t_k) publish /arm/command(t_k); records raw states."""

    def __init__(self, ctx: Any, target_deg: list[float] | None) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from sensor_msgs.msg import JointState

        from arm_description.ros_common import control_qos

        self.node = rclpy.create_node("test_servo", context=ctx)
        self.target = target_deg
        self.raw: list[bytes] = []
        self.states: list[Any] = []
        self.status: list[Any] = []
        self.pub = self.node.create_publisher(JointState, "/arm/command", control_qos())
        self.node.create_subscription(JointState, "/joint_states", self._on_state, control_qos())
        self.node.create_subscription(JointState, "/joint_states", self.raw.append, control_qos(), raw=True)
        self.node.create_subscription(DiagnosticArray, "/arm/status", self.status.append, control_qos())
        self.override: list[float] | None = None
        self.mute = False

    def _on_state(self, msg: Any) -> None:
        self.states.append(msg)
        if self.target is None or self.mute:
            return
        from sensor_msgs.msg import JointState

        cmd = JointState()
        cmd.header.stamp = msg.header.stamp
        cmd.name = list(NAMES)
        if self.override is not None:
            cmd.effort = list(self.override)
        else:
            cmd.effort = [max(-60.0, min(60.0, 3.0 * (t - math.degrees(p))))
                          for t, p in zip(self.target, msg.position)]
        self.pub.publish(cmd)

    def call(self, executor: Any, srv: str, timeout: float = 10.0) -> Any:
        from std_srvs.srv import Trigger

        cli = self.node.create_client(Trigger, srv)
        assert _spin_until(executor, cli.service_is_ready, timeout), f"{srv} not available"
        fut = cli.call_async(Trigger.Request())
        assert _spin_until(executor, fut.done, timeout), f"{srv} did not answer"
        return fut.result()


def _run_lockstep(ros2_exe: Any, ros_process: Any, ctx: Any, seed: int, n: int) -> tuple[list[bytes], int]:
    from rclpy.executors import SingleThreadedExecutor

    servo = Servo(ctx, target_deg=[30.0, 10.0, -40.0, -10.0])
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(servo.node)
    proc = ros_process([ros2_exe("arm_daq_bridge", "daq_bridge"), "--ros-args", "-p", "timing:=lockstep",
                        "-p", f"seed:={seed}", "-p", "start_active:=true", "-p", f"max_samples:={n}",
                        "-p", "plant:=physics"])
    try:
        assert _spin_until(ex, lambda: proc.poll() is not None, 60.0), "bridge did not finish"
        _spin_until(ex, lambda: False, 0.3)  # drain
    finally:
        ex.remove_node(servo.node)
        servo.node.destroy_node()
    return servo.raw, proc.returncode


def test_lockstep_same_seed_gives_identical_recordings(ros2_exe: Any, ros_process: Any,
                                                       rclpy_context: Any) -> None:
    a, rc_a = _run_lockstep(ros2_exe, ros_process, rclpy_context, seed=3, n=60)
    b, rc_b = _run_lockstep(ros2_exe, ros_process, rclpy_context, seed=3, n=60)
    c, _ = _run_lockstep(ros2_exe, ros_process, rclpy_context, seed=4, n=60)
    assert rc_a == 0 and rc_b == 0
    assert len(a) == 60 and a == b
    assert c != a  # the seed matters (pot noise)
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState

    first = deserialize_message(bytes(a[0]), JointState)
    last = deserialize_message(bytes(a[-1]), JointState)
    assert first.header.stamp.sec == 1 and first.header.stamp.nanosec == 0  # lockstep t_0 = 1 s
    assert last.header.stamp.sec * 10**9 + last.header.stamp.nanosec == 10**9 + 59 * 40_000_000
    assert math.degrees(last.position[0]) > 20.0  # the servo moved the arm in lockstep


def test_services_states_and_status(ros2_exe: Any, ros_process: Any, rclpy_context: Any) -> None:
    from rclpy.executors import SingleThreadedExecutor

    servo = Servo(rclpy_context, target_deg=None)
    ex = SingleThreadedExecutor(context=rclpy_context)
    ex.add_node(servo.node)
    proc = ros_process([ros2_exe("arm_daq_bridge", "daq_bridge"), "--ros-args", "-p", "status_every:=5"])
    try:
        assert _spin_until(ex, lambda: len(servo.status) > 0, 20.0)
        assert _status_values(servo.status[-1])["state"] == "inactive"
        assert servo.call(ex, "/arm/activate").success
        # no commands: watchdog after 2 samples
        assert _spin_until(ex, lambda: _status_values(servo.status[-1])["state"] == "watchdog", 5.0)
        assert servo.call(ex, "/arm/estop").success
        assert not servo.call(ex, "/arm/activate").success
        assert servo.call(ex, "/arm/reset").success  # no command since the latch
        assert _spin_until(ex, lambda: _status_values(servo.status[-1])["state"] == "inactive", 5.0)
        assert servo.call(ex, "/arm/activate").success
        servo.target = [0.0, -5.79, -62.46, -19.25]  # hold the start: commands flow, state active
        assert _spin_until(ex, lambda: _status_values(servo.status[-1])["state"] == "active", 5.0)
        servo.override = [float("nan"), 0.0, 0.0, 0.0]
        assert _spin_until(ex, lambda: _status_values(servo.status[-1])["state"] == "estop", 5.0)
        vals = _status_values(servo.status[-1])
        assert "bad command" in vals["reason"] and vals["backend"] == "sim/physics"
        assert float(vals["period_p99_ms"]) > 0 and "io_mean_ms" in vals
        msg = servo.states[-1]
        assert list(msg.name) == NAMES and len(msg.position) == 4 and list(msg.effort) == [0.0] * 4
    finally:
        ex.remove_node(servo.node)
        servo.node.destroy_node()
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=10) == 0


@pytest.mark.parametrize("backend,needle", [("labjack_ue9", "Exodriver"), ("nidaqmx", "NI-DAQmx runtime")])
def test_missing_driver_stays_inactive_and_exits_3(ros2_exe: Any, ros_process: Any, rclpy_context: Any,
                                                   backend: str, needle: str) -> None:
    from rclpy.executors import SingleThreadedExecutor

    servo = Servo(rclpy_context, target_deg=None)
    ex = SingleThreadedExecutor(context=rclpy_context)
    ex.add_node(servo.node)
    proc = ros_process([ros2_exe("arm_daq_bridge", "daq_bridge"), "--ros-args", "-p", f"backend:={backend}",
                        "-p", "status_every:=5"])
    try:
        assert _spin_until(ex, lambda: len(servo.status) > 0, 20.0)
        st = servo.status[-1].status[0]
        assert st.level == st.ERROR and needle in st.message and st.message.startswith("inactive")
        resp = servo.call(ex, "/arm/activate")
        assert not resp.success and needle in resp.message
        assert servo.states == []  # nothing read, nothing published as a state
    finally:
        ex.remove_node(servo.node)
        servo.node.destroy_node()
    proc.send_signal(signal.SIGINT)
    out, _ = proc.communicate(timeout=10)
    assert proc.returncode == 3, out
    assert needle in out


def test_bad_parameter_exits_2(ros2_exe: Any, ros_env: dict[str, str]) -> None:
    res = subprocess.run([ros2_exe("arm_daq_bridge", "daq_bridge"), "--ros-args", "-p", "plant:=fem"],
                         env=ros_env, capture_output=True, text=True, timeout=30)
    assert res.returncode == 2
    assert "error: plant: must be one of ['physics', 'table2'], got 'fem'" in res.stderr


@pytest.mark.parametrize("sig,timing", [(signal.SIGINT, "realtime"), (signal.SIGTERM, "realtime"),
                                        (signal.SIGINT, "lockstep"), (signal.SIGTERM, "lockstep")])
def test_signal_while_active_stops_cleanly(ros2_exe: Any, ros_process: Any, rclpy_context: Any,
                                           sig: int, timing: str) -> None:
    """Active, moving and still commanded, then SIGINT/SIGTERM: loop stopped, neutral, exit 0, no fault."""
    from rclpy.executors import SingleThreadedExecutor

    servo = Servo(rclpy_context, target_deg=[60.0, 0.0, 0.0, 0.0])
    ex = SingleThreadedExecutor(context=rclpy_context)
    ex.add_node(servo.node)
    proc = ros_process([ros2_exe("arm_daq_bridge", "daq_bridge"), "--ros-args", "-p", "status_every:=5",
                        "-p", f"timing:={timing}", "-p", "plant:=table2"])
    try:
        assert _spin_until(ex, lambda: len(servo.states) > 2, 20.0)
        assert servo.call(ex, "/arm/activate").success
        assert _spin_until(ex, lambda: len(servo.states) > 5 and servo.states[-1].effort[0] > 0, 5.0)
        assert _status_values(servo.status[-1])["state"] == "active"
        proc.send_signal(sig)  # the servo keeps commanding while the bridge shuts down
        assert _spin_until(ex, lambda: proc.poll() is not None, 10.0), "bridge did not exit"
    finally:
        ex.remove_node(servo.node)
        servo.node.destroy_node()
    out, _ = proc.communicate(timeout=10)
    assert proc.returncode == 0, out
    bad = [ln for ln in out.splitlines()
           if any(w in ln.lower() for w in ("failed", "rclerror", "estop", "e-stop", "traceback"))]
    assert bad == [], out
    name = signal.Signals(sig).name
    final = [ln for ln in out.splitlines() if ln.startswith(f"daq_bridge: {name}: sample loop stopped")]
    assert len(final) == 1, out
    assert "outputs neutral (last output u = [0.0, 0.0, 0.0, 0.0])" in final[0]
    assert final[0].endswith("backend closed (state was active)")


def test_lockstep_timeout_is_watchdog_and_fresh_command_resumes(
        ros2_exe: Any, ros_process: Any, rclpy_context: Any) -> None:
    from rclpy.executors import SingleThreadedExecutor

    servo = Servo(rclpy_context, target_deg=[40.0, 0.0, -60.0, -20.0])
    ex = SingleThreadedExecutor(context=rclpy_context)
    ex.add_node(servo.node)
    ros_process([ros2_exe("arm_daq_bridge", "daq_bridge"), "--ros-args", "-p", "timing:=lockstep",
                 "-p", "start_active:=true", "-p", "lockstep_timeout:=0.3", "-p", "status_every:=1"])
    try:
        assert _spin_until(ex, lambda: len(servo.states) > 30, 30.0)
        t_fast = time.monotonic()
        n = len(servo.states)
        assert _spin_until(ex, lambda: len(servo.states) > n + 50, 10.0)
        rate = 50 / (time.monotonic() - t_fast)
        assert rate > 30.0  # lockstep runs as fast as the graph answers (25 Hz would be wall pace)
        servo.mute = True
        t0 = time.monotonic()
        assert _spin_until(ex, lambda: _status_values(servo.status[-1])["state"] == "watchdog", 5.0)
        assert time.monotonic() - t0 >= 0.25  # waited for the timeout first
        assert _spin_until(ex, lambda: servo.states[-1].effort[0] == 0.0, 2.0)  # neutral
        servo.mute = False
        assert _spin_until(ex, lambda: _status_values(servo.status[-1])["state"] == "active", 5.0)
        assert _spin_until(ex, lambda: servo.states[-1].effort[0] != 0.0, 2.0)
    finally:
        ex.remove_node(servo.node)
        servo.node.destroy_node()
