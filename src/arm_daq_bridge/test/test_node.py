"""The installed ``daq_bridge`` as a separate process, driven by in-process rclpy nodes."""

from __future__ import annotations

import itertools
import math
import re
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
    """A deterministic direct-input client: on /joint_states(t_k) publish /arm/command(t_k+1).

    The command is stamped with the sample at which it applies, one sample ahead (the runtime
    protocol, docs/DESIGN.md section 7); records the raw states.
    """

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

        from arm_description.ros_common import ns_to_time, time_to_ns

        cmd = JointState()
        cmd.header.stamp = ns_to_time(time_to_ns(msg.header.stamp) + 40_000_000)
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


@pytest.mark.parametrize("sig,timing,plant", [
    (signal.SIGINT, "realtime", "table2"), (signal.SIGTERM, "realtime", "table2"),
    (signal.SIGINT, "lockstep", "table2"), (signal.SIGTERM, "lockstep", "table2"),
    (signal.SIGINT, "realtime", "physics"),  # its neutral() once left last_u set: "neutral" with u != 0
])
def test_signal_while_active_stops_cleanly(ros2_exe: Any, ros_process: Any, rclpy_context: Any,
                                           sig: int, timing: str, plant: str) -> None:
    """Active, moving and still commanded, then SIGINT/SIGTERM: loop stopped, neutral, exit 0, no fault."""
    from rclpy.executors import SingleThreadedExecutor

    servo = Servo(rclpy_context, target_deg=[60.0, 0.0, 0.0, 0.0])
    ex = SingleThreadedExecutor(context=rclpy_context)
    ex.add_node(servo.node)
    proc = ros_process([ros2_exe("arm_daq_bridge", "daq_bridge"), "--ros-args", "-p", "status_every:=5",
                        "-p", f"timing:={timing}", "-p", f"plant:={plant}"])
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


def test_lockstep_activation_names_the_first_stream_sample_and_waits_for_it(
        ros2_exe: Any, ros_process: Any, rclpy_context: Any) -> None:
    """The answer names S: every sample before S was stepped at once, S waits for its values (0.6 s here)."""
    from rclpy.executors import SingleThreadedExecutor
    from sensor_msgs.msg import JointState

    from arm_description.interfaces import activated_from
    from arm_description.ros_common import ns_to_time

    servo = Servo(rclpy_context, target_deg=None)  # silent until told
    ex = SingleThreadedExecutor(context=rclpy_context)
    ex.add_node(servo.node)
    ros_process([ros2_exe("arm_daq_bridge", "daq_bridge"), "--ros-args", "-p", "timing:=lockstep",
                 "-p", "status_every:=1", "-p", "start_timeout:=5.0"])
    try:
        assert _spin_until(ex, lambda: len(servo.states) > 5, 20.0)  # inactive: stepped at wall pace
        resp = servo.call(ex, "/arm/activate")
        seen = max(_stamp(m) for m in servo.states)
        first = activated_from(resp.message)
        assert resp.success and resp.message.startswith("active") and first is not None, resp.message
        assert seen < first <= seen + 3 * 40_000_000, (seen, first)  # the next sample, never a stepped one
        _spin_until(ex, lambda: False, 0.6)  # nothing streamed: the bridge waits at S
        assert max(_stamp(m) for m in servo.states) == first - 40_000_000
        cmd = JointState()
        cmd.header.stamp = ns_to_time(first)
        cmd.name = list(NAMES)
        cmd.effort = [0.0] * 4
        servo.target = [0.0, -5.79, -62.46, -19.25]  # from S on, answer every sample
        servo.pub.publish(cmd)
        assert _spin_until(ex, lambda: max(_stamp(m) for m in servo.states) >= first + 20 * 40_000_000, 10.0)
        assert _status_values(servo.status[-1])["state"] == "active"  # no sample lacked its values
        stamps = sorted({_stamp(m) for m in servo.states})
        assert all(b - a == 40_000_000 for a, b in itertools.pairwise(stamps))  # no sample skipped
        assert servo.call(ex, "/arm/deactivate").success
        assert activated_from(servo.call(ex, "/arm/deactivate").message) is None
    finally:
        ex.remove_node(servo.node)
        servo.node.destroy_node()


def _stamp(msg: Any) -> int:
    return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)


def test_a_second_bridge_refuses_to_start_and_the_first_runs_on(
        ros2_exe: Any, ros_process: Any, rclpy_context: Any) -> None:
    """Expected: a bridge started while another runs exits 3 naming it, publishing nothing."""
    from rclpy.executors import SingleThreadedExecutor

    servo = Servo(rclpy_context, target_deg=None)
    ex = SingleThreadedExecutor(context=rclpy_context)
    ex.add_node(servo.node)
    bridge = ros2_exe("arm_daq_bridge", "daq_bridge")
    ros_process([bridge, "--ros-args", "-p", "status_every:=5"])
    try:
        assert _spin_until(ex, lambda: len(servo.states) > 5, 20.0)
        second = ros_process([bridge, "--ros-args", "-p", "status_every:=5", "-p", "plant:=table2"])
        assert _spin_until(ex, lambda: second.poll() is not None, 30.0), "the second bridge kept running"
        out, _ = second.communicate(timeout=10)
        assert second.returncode == 3, out
        assert "error: daq_bridge: another bridge is running" in out and "(/daq_bridge)" in out, out
        # the topics by their resolved names (they are relative: under a namespace /NS/joint_states)
        topic = r"/(joint_states|arm/status)"
        assert re.search(rf"a message arrived on {topic} \({topic} has", out), out
        assert "Traceback" not in out and "sim/table2" not in out, out  # never got as far as its backend
        n = len(servo.states)
        assert _spin_until(ex, lambda: len(servo.states) > n + 10, 5.0)
        stamps = [_stamp(m) for m in servo.states]
        steps = [b - a for a, b in itertools.pairwise(stamps)]  # one stream: t0 + k T, increasing
        assert all(d > 0 and d % 40_000_000 == 0 for d in steps), "a second stream of states"
        assert servo.call(ex, "/arm/activate").success  # the first bridge is unaffected
    finally:
        ex.remove_node(servo.node)
        servo.node.destroy_node()


def test_with_a_second_publisher_of_the_bridge_topics_nothing_activates_and_move_refuses(
        ros2_exe: Any, ros_process: Any, rclpy_context: Any) -> None:
    """A second node named daq_bridge publishing /joint_states and /arm/status joins a running bridge.

    (Two real bridges cannot both get past the start check above unless they finish it within
    the same few milliseconds; this is the state they would leave.) Expected: every /arm/activate
    is refused naming the other publisher, so no command is ever applied (efforts stay 0), and
    ``move`` refuses to run (exit 1, "more than one bridge").
    """
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor
    from sensor_msgs.msg import JointState
    from trajectory_msgs.msg import JointTrajectory

    from arm_description.ros_common import control_qos

    servo = Servo(rclpy_context, target_deg=[0.0, -5.79, -62.46, -19.25])  # commands every sample
    servo.node.create_subscription(JointTrajectory, "/arm/reference", lambda _m: None, control_qos())
    ex = SingleThreadedExecutor(context=rclpy_context)
    ex.add_node(servo.node)
    ros_process([ros2_exe("arm_daq_bridge", "daq_bridge"), "--ros-args", "-p", "status_every:=5"])
    other = None
    try:
        assert _spin_until(ex, lambda: len(servo.states) > 5, 20.0)
        other = rclpy.create_node("daq_bridge", namespace="/rig2", context=rclpy_context)
        other.create_publisher(JointState, "/joint_states", control_qos())
        other.create_publisher(DiagnosticArray, "/arm/status", control_qos())
        ex.add_node(other)
        assert _spin_until(ex, lambda: servo.node.count_publishers("/arm/status") == 2, 10.0)
        _spin_until(ex, lambda: False, 0.5)  # let the bridge's graph see it too
        for _ in range(3):
            resp = servo.call(ex, "/arm/activate")
            assert not resp.success and "another bridge is on the graph" in resp.message, resp.message
        assert ("/rig2/daq_bridge" in resp.message
                or "a bridge whose node name is not yet known" in resp.message), resp.message
        move = ros_process([ros2_exe("arm_supervisor", "move"), "--ros-args", "-p", "models:=['']",
                            "-p", "wait_timeout:=30.0"])
        assert _spin_until(ex, lambda: move.poll() is not None, 60.0), "move kept running"
        out, _ = move.communicate(timeout=10)
        assert move.returncode == 1, out
        assert "more than one bridge on the graph" in out and "/joint_states has 2 publishers" in out, out
        assert "Traceback" not in out
        assert all(list(m.effort) == [0.0] * 4 for m in servo.states), "the bridge applied a command"
        assert all(_status_values(st)["state"] == "inactive" for st in servo.status)
        ex.remove_node(other)
        other.destroy_node()
        other = None
        assert _spin_until(ex, lambda: servo.node.count_publishers("/arm/status") == 1, 10.0)
        _spin_until(ex, lambda: False, 0.5)
        assert servo.call(ex, "/arm/activate").success  # alone again: activation works
    finally:
        if other is not None:
            ex.remove_node(other)
            other.destroy_node()
        ex.remove_node(servo.node)
        servo.node.destroy_node()


def test_a_silent_publisher_of_the_bridge_topics_is_waited_for(
        ros2_exe: Any, ros_process: Any, rclpy_context: Any) -> None:
    """A publisher of /arm/status that publishes nothing: the bridge waits, then starts once it left.

    (A bridge killed moments ago stays in DDS discovery until its lease ends.) Expected: nothing
    published while it is there, the warning, a normal start after it left.
    """
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor

    from arm_description.ros_common import control_qos

    servo = Servo(rclpy_context, target_deg=None)
    ex = SingleThreadedExecutor(context=rclpy_context)
    ex.add_node(servo.node)
    ghost = rclpy.create_node("daq_bridge", context=rclpy_context)
    ghost.create_publisher(DiagnosticArray, "/arm/status", control_qos())
    ex.add_node(ghost)
    proc = ros_process([ros2_exe("arm_daq_bridge", "daq_bridge"), "--ros-args", "-p", "status_every:=5"],
                       env={"PYTHONUNBUFFERED": "1"})
    try:
        _spin_until(ex, lambda: False, 9.0)  # > start-up + discovery_wait (3.5 s)
        assert proc.poll() is None and servo.states == [] and servo.status == []
        ex.remove_node(ghost)
        ghost.destroy_node()
        assert _spin_until(ex, lambda: len(servo.states) > 3, 15.0), "the bridge did not start"
    finally:
        ex.remove_node(servo.node)
        servo.node.destroy_node()
    proc.send_signal(signal.SIGINT)
    out, _ = proc.communicate(timeout=10)
    assert proc.returncode == 0, out
    assert "but nothing is published: waiting up to 25 s" in out, out


def test_control_parameters_change_between_runs_only(ros2_exe: Any, ros_process: Any,
                                                     rclpy_context: Any) -> None:
    """``ros2 param set`` on control/feedforward/kp/ki: taken while inactive, refused while active.

    Every other parameter is fixed at start (the reason says so).
    """
    from rcl_interfaces.msg import Parameter as ParamMsg
    from rcl_interfaces.msg import ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters
    from rclpy.executors import SingleThreadedExecutor

    servo = Servo(rclpy_context, target_deg=None)
    ex = SingleThreadedExecutor(context=rclpy_context)
    ex.add_node(servo.node)
    ros_process([ros2_exe("arm_daq_bridge", "daq_bridge"), "--ros-args", "-p", "status_every:=5"])
    cli = servo.node.create_client(SetParameters, "/daq_bridge/set_parameters")

    def set_params(**values: Any) -> list[Any]:
        req = SetParameters.Request()
        for name, v in values.items():
            if isinstance(v, str):
                pv = ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=v)
            elif isinstance(v, list):
                pv = ParameterValue(type=ParameterType.PARAMETER_DOUBLE_ARRAY, double_array_value=v)
            else:
                pv = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=float(v))
            req.parameters.append(ParamMsg(name=name, value=pv))
        fut = cli.call_async(req)
        assert _spin_until(ex, fut.done, 10.0), "set_parameters did not answer"
        return list(fut.result().results)

    try:
        assert _spin_until(ex, lambda: len(servo.status) > 0 and cli.service_is_ready(), 20.0)
        assert _status_values(servo.status[-1])["control"] == "direct"  # the node's default
        res = set_params(control="servo", feedforward="fem", kp=[100.0, 100.0, 100.0, 100.0])
        assert all(r.successful for r in res), [r.reason for r in res]
        assert _spin_until(ex, lambda: _status_values(servo.status[-1])["feedforward"] == "fem", 5.0)
        assert _status_values(servo.status[-1])["control"] == "servo"
        ok, bad = set_params(control="open_loop", feedforward="none")  # one at a time, as `ros2 param set`
        assert ok.successful and not bad.successful and "feedforward must be fem or dbm" in bad.reason
        assert set_params(control="servo")[0].successful
        bad = set_params(kp=[1.0, float("nan"), 1.0, 1.0])
        assert not bad[0].successful and "kp" in bad[0].reason
        fixed = set_params(rate=100.0)
        assert not fixed[0].successful and "fixed at start" in fixed[0].reason
        assert servo.call(ex, "/arm/activate").success
        busy = set_params(feedforward="dbm")
        assert not busy[0].successful and "deactivate it first" in busy[0].reason
        assert servo.call(ex, "/arm/deactivate").success
        assert set_params(feedforward="dbm")[0].successful
    finally:
        ex.remove_node(servo.node)
        servo.node.destroy_node()


def test_status_is_on_diagnostics_too(ros2_exe: Any, ros_process: Any, rclpy_context: Any) -> None:
    """/diagnostics (the ROS tools' topic) carries the same DiagnosticArray as /arm/status."""
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor

    from arm_description.ros_common import control_qos

    servo = Servo(rclpy_context, target_deg=None)
    diag: list[Any] = []
    servo.node.create_subscription(DiagnosticArray, "/diagnostics", diag.append, control_qos())
    ex = SingleThreadedExecutor(context=rclpy_context)
    ex.add_node(servo.node)
    ros_process([ros2_exe("arm_daq_bridge", "daq_bridge"), "--ros-args", "-p", "status_every:=5"])
    try:
        assert _spin_until(ex, lambda: len(diag) >= 3 and len(servo.status) >= 3, 20.0)
        d = _status_values(diag[-1])
        assert d["state"] == "inactive" and d["backend"] == "sim/physics"
        assert diag[-1].status[0].name == "arm_daq_bridge" and diag[-1].status[0].hardware_id
        stamps = {_stamp(m) for m in servo.status}
        assert {_stamp(m) for m in diag[:-1]} <= stamps | {_stamp(servo.status[-1])}
    finally:
        ex.remove_node(servo.node)
        servo.node.destroy_node()
