"""Fault tests: bad, stale, replayed and missing stream samples sent to a running ``daq_bridge``.

One bridge process for the module (simulated physics arm, real time, 25 Hz); an in-process test
client streams samples ahead of it, as the runtime protocol wants (docs/DESIGN.md section 7): on
``/joint_states`` t_k it publishes the samples stamped up to t_k + ``LEAD`` T that it has not sent
yet, each stamped with the bridge sample at which it applies. Each test first chooses what the
bridge applies with its run parameters (``control``, ``feedforward``, ``kp``, ``ki``: set with the
parameter service while inactive), activates it, checks that the stream is applied, then injects
one fault. Expected behaviour per fault:

* direct input (``control: direct``, ``/arm/command``, u = 5 on the shoulder): a NaN, out of range
  (|u| > 100), misnamed or short command latches the e-stop at once (``/arm/status`` state
  ``estop``, the reason names the fault); the outputs are neutral from the next sample on
  (``/joint_states`` effort all zero) and stay neutral although valid commands keep coming
  (latched); ``/arm/reset`` is refused while the latest command is non-zero and accepted after a
  zero command.
* Stale commands (stamped with an old sample, the client otherwise silent): ignored (counted in
  ``ignored_commands``); the last fresh command is held for one sample, then the watchdog trips
  at the ``watchdog_samples`` (2)-th sample without a fresh one: state ``watchdog``, reason
  "no command for 2 samples", outputs neutral; a fresh command re-arms it (not a latch: a late
  network packet must not need a human to reset).
* References that stop arriving mid-run (``control: servo``, Kp known, Ki 0, so every output is
  checked against u_k = clip(Kp T (r_k - theta_k)) computed here): the last reference is held for
  one sample, then neutral + ``watchdog`` ("no reference for 2 samples"); a replayed older
  reference sent after the stop is never applied.
* Bad reference data (NaN, outside the joint limits, misnamed joint, two points) and a feedforward
  outside +-100 on the stream in use latch the e-stop; bad data on a stream not in use is ignored.
* Old samples replayed from a bag (``bag play`` of the shipped identification's ``/arm/command``,
  2039 commands up to |u| = 100, into a direct-input bridge; of the shipped paper move's
  ``/arm/reference`` into a servo bridge) into the freshly activated bridge, and the samples this
  client streamed before a re-activation replayed after it: none is applied (every
  ``/joint_states`` effort stays 0, each counted in ``stale_commands``), the bridge never starts
  (``watchdog`` after ``start_timeout``).
* Run parameters: refused while active (deactivate first), and checked (bounds, choices, the
  other parameters fixed at start) with the reason naming the key.
"""

from __future__ import annotations

import itertools
import math
import os
import subprocess
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from systest import exe, read_bag, stamp

# the rig is a real-time bridge: its tests have the machine to themselves (conftest._machine_share)
pytestmark = [pytest.mark.ros, pytest.mark.quiet_machine]

JOINTS = ["slew", "shoulder", "elbow", "wrist"]
GOOD = [0.0, 5.0, 0.0, 0.0]
PERIOD = 40_000_000  # ns, 25 Hz
LEAD = 2  # samples the client streams ahead of the bridge
WATCHDOG_SAMPLES = 2  # the bridge's default
START_SAMPLES = 25  # start_timeout 1 s at 25 Hz
KP = 20.0  # u/rad: the servo's gain in the reference tests (Ki 0: u = clip(Kp T (r - theta)))
#: q = T theta (arm_daq_bridge.servo.MOTOR_TRANSMISSION, written out: the test's own statement of it)
T_MOTOR = np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0], [0, 1.0, 1.0, 0], [0, 1.0, 1.0, 1.0]])
BAGS = Path(__file__).resolve().parents[1] / "bags"


class StreamClient:
    """In-process node: streams samples ahead of the bridge as ``mode`` says; records what it saw."""

    def __init__(self) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rcl_interfaces.srv import SetParametersAtomically
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from sensor_msgs.msg import JointState
        from std_srvs.srv import Trigger
        from trajectory_msgs.msg import JointTrajectory

        from arm_description.ros_common import control_qos

        self.ctx = Context()
        rclpy.init(context=self.ctx)
        self.node = rclpy.create_node("fault_client", context=self.ctx)
        qos = control_qos()
        self.pubs = {"command": self.node.create_publisher(JointState, "/arm/command", qos),
                     "reference": self.node.create_publisher(JointTrajectory, "/arm/reference", qos),
                     "fem": self.node.create_publisher(JointState, "/arm/fem/feedforward", qos)}
        self.lock = threading.Lock()
        self.states: list[tuple[int, list[float], list[float]]] = []  # (stamp ns, position, effort)
        self.status: list[dict[str, str]] = []
        self.mode = "silent"
        self.streams: tuple[str, ...] = ("command",)  # what "good" streams
        self.bad: tuple[str, Any] | None = None  # (stream, message fields) sent once in mode "bad"
        self.old_stamp = 0
        self.sent: dict[str, dict[int, list[float]]] = {s: {} for s in self.pubs}
        self.next_stamp = 0  # the next stamp "good" streams
        self.base: np.ndarray = np.zeros(4)  # reference: base pose (rad), alternating offsets on top
        self.node.create_subscription(JointState, "/joint_states", self._on_js, qos)
        self.node.create_subscription(DiagnosticArray, "/arm/status", self._on_status, qos)
        self.clients = {n: self.node.create_client(Trigger, f"/arm/{n}")
                        for n in ("activate", "deactivate", "reset")}
        self.param_client = self.node.create_client(SetParametersAtomically,
                                                    "/daq_bridge/set_parameters_atomically")
        self.Trigger = Trigger
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self) -> None:
        while self.ctx.ok():
            try:
                self.ex.spin_once(timeout_sec=0.05)
            except Exception:
                return

    # ------------------------------------------------------------------ publishing
    def reference_value(self, stamp_ns: int) -> list[float]:
        """The reference of a sample: the base pose, slew and shoulder +-2 deg alternating per sample."""
        sign = 1.0 if (stamp_ns // PERIOD) % 2 == 0 else -1.0
        return (self.base + np.radians([2.0 * sign, 2.0 * sign, 0.0, 0.0])).tolist()

    def publish(self, stream: str, stamp_ns: int, values: list[float], names: list[str] | None = None,
                points: int = 1) -> None:
        from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

        from arm_description.ros_common import joint_state, ns_to_time

        names = JOINTS if names is None else names
        if stream == "reference":
            msg = JointTrajectory()
            msg.header.stamp = ns_to_time(stamp_ns)
            msg.joint_names = list(names)
            msg.points = [JointTrajectoryPoint(positions=list(values)) for _ in range(points)]
        else:
            msg = joint_state(names, stamp_ns, effort=values)
        self.pubs[stream].publish(msg)

    def _value(self, stream: str, stamp_ns: int) -> list[float]:
        if stream == "reference":
            return self.reference_value(stamp_ns)
        if stream == "command":
            return list(GOOD) if self.mode == "good" else [0.0] * 4
        return [0.0] * 4  # a feedforward of zero

    def _stream_ahead(self, t_k: int) -> None:
        """Publish every sample stamped up to t_k + LEAD T not sent yet (each once)."""
        s = max(self.next_stamp, t_k + PERIOD)
        while s <= t_k + LEAD * PERIOD:
            for stream in self.streams:
                values = self._value(stream, s)
                self.publish(stream, s, values)
                self.sent[stream][s] = values
            s += PERIOD
        self.next_stamp = s

    def _on_js(self, msg: Any) -> None:
        t_k = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        with self.lock:
            self.states.append((t_k, list(msg.position), list(msg.effort)))
            mode = self.mode
            if mode in ("good", "zero"):
                self._stream_ahead(t_k)
            elif mode == "bad" and self.bad is not None:
                stream, fields = self.bad
                self.publish(stream, max(self.next_stamp, t_k + PERIOD), **fields)
                self.mode = "good"  # one bad sample, then valid ones again: the latch must hold
                self._stream_ahead(t_k)
            elif mode == "stale":
                self.publish("command", self.old_stamp, list(GOOD))

    def _on_status(self, msg: Any) -> None:
        for st in msg.status:
            with self.lock:
                self.status.append({kv.key: kv.value for kv in st.values} | {"_message": st.message})

    def set_mode(self, mode: str) -> None:
        with self.lock:
            self.mode = mode

    # ------------------------------------------------------------------ services
    def _wait(self, fut: Any, what: str, timeout: float) -> Any:
        end = time.monotonic() + timeout
        while not fut.done() and time.monotonic() < end:
            time.sleep(0.01)
        assert fut.done(), f"{what} did not answer"
        return fut.result()

    def call(self, name: str, timeout: float = 10.0) -> tuple[bool, str]:
        cli = self.clients[name]
        assert cli.wait_for_service(timeout_sec=timeout), f"/arm/{name} not available"
        res = self._wait(cli.call_async(self.Trigger.Request()), f"/arm/{name}", timeout)
        return bool(res.success), str(res.message)

    def set_params(self, **values: Any) -> tuple[bool, str]:
        """``ros2 param set`` (atomically) on the bridge; (successful, reason)."""
        from rcl_interfaces.srv import SetParametersAtomically
        from rclpy.parameter import Parameter

        assert self.param_client.wait_for_service(timeout_sec=10.0), "bridge parameter service not available"
        req = SetParametersAtomically.Request()
        req.parameters = [Parameter(k, value=v).to_parameter_msg() for k, v in values.items()]
        res = self._wait(self.param_client.call_async(req), "set_parameters_atomically", 10.0)
        return bool(res.result.successful), str(res.result.reason)

    # ------------------------------------------------------------------ observation
    def wait_states(self, n: int, timeout: float = 10.0) -> list[tuple[int, list[float], list[float]]]:
        """Wait for n more /joint_states; return them."""
        with self.lock:
            start = len(self.states)
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            with self.lock:
                if len(self.states) >= start + n:
                    return self.states[start : start + n]
            time.sleep(0.01)
        raise AssertionError(f"fewer than {n} /joint_states in {timeout} s")

    def wait_state(self, state: str, samples: int = 60) -> dict[str, str]:
        """Wait (at most ``samples`` samples) until /arm/status says ``state``; return that status."""
        for _ in range(samples):
            st = self.last_status()
            if st.get("state") == state:
                return st
            self.wait_states(1)
        raise AssertionError(f"state {state!r} not reached: {self.last_status()}")

    def last_status(self) -> dict[str, str]:
        with self.lock:
            return dict(self.status[-1]) if self.status else {}

    def close(self) -> None:
        import rclpy

        rclpy.shutdown(context=self.ctx)
        self.thread.join(timeout=2)
        self.node.destroy_node()


@pytest.fixture(scope="module")
def rig() -> Any:
    """A running bridge (sim, realtime 25 Hz, node defaults: direct input) and the test client."""
    from arm_description.rosenv import network_env_problem

    env = dict(os.environ)
    problem = network_env_problem(env)
    if problem is not None:
        pytest.fail(f"refusing to start a ROS process: {problem}", pytrace=False)
    env["PYTHONUNBUFFERED"] = "1"
    bridge = subprocess.Popen(
        [exe("arm_daq_bridge", "daq_bridge"), "--ros-args", "-p", "backend:=sim", "-p", "plant:=physics",
         "-p", "timing:=realtime", "-p", "status_every:=1"],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True,
    )
    client = StreamClient()
    try:
        client.wait_states(5, timeout=30)
        yield client
    finally:
        client.close()
        bridge.send_signal(2)
        try:
            out, _ = bridge.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            bridge.kill()
            out, _ = bridge.communicate()
        assert "outputs neutral" in out, out[-2000:]


def _inactive(c: StreamClient) -> None:
    """Bring the bridge to inactive (reset a latched e-stop with a zero command first)."""
    c.wait_states(2)  # a status of the current state (every sample publishes one)
    state = c.last_status().get("state")
    if state == "estop":
        if c.last_status().get("control") == "direct":
            c.set_mode("zero")
            c.wait_states(LEAD + 2)
        ok, msg = c.call("reset")
        assert ok, msg
    elif state in ("active", "watchdog"):
        ok, msg = c.call("deactivate")
        assert ok, msg
    c.set_mode("silent")
    c.wait_state("inactive", samples=5)


def _configure(c: StreamClient, **params: Any) -> None:
    """Inactive, then the run parameters (checked in /arm/status)."""
    _inactive(c)
    ok, why = c.set_params(**params)
    assert ok, why
    c.wait_states(2)
    st = c.last_status()
    for key in ("control", "feedforward"):
        if key in params:
            assert st.get(key) == params[key], st


def _arm(c: StreamClient) -> None:
    """Direct input: bring the bridge to active with valid commands flowing and applied."""
    _configure(c, control="direct")
    c.streams = ("command",)
    c.set_mode("good")
    ok, msg = c.call("activate")
    assert ok, msg
    applied = c.wait_states(8)
    assert any(e == GOOD for _, _, e in applied[2:]), f"valid commands were not applied: {applied}"


def _expected_servo_u(reference: list[float], theta: list[float]) -> list[float]:
    """u_k = clip(Kp T (r_k - theta_k), -100, 100): the servo with Ki = 0 and no feedforward."""
    u = KP * (T_MOTOR @ (np.asarray(reference) - np.asarray(theta)))
    return np.clip(u, -100.0, 100.0).tolist()


def _servo_run(c: StreamClient, feedforward: str = "none") -> None:
    """Servo (Kp = KP, Ki = 0): activate with references streamed ahead, applied at their samples."""
    _configure(c, control="servo", feedforward=feedforward, kp=[KP] * 4, ki=[0.0] * 4)
    with c.lock:
        c.base = np.asarray(c.states[-1][1])  # hold about where the arm is
        c.streams = ("reference",) if feedforward == "none" else ("reference", feedforward)
        c.sent = {s: {} for s in c.pubs}
    c.set_mode("good")
    ok, msg = c.call("activate")
    assert ok, msg
    run = c.wait_states(10)
    assert c.last_status().get("state") == "active", c.last_status()
    checked = _check_servo_outputs(c, run)
    assert checked >= 4, f"only {checked} samples applied a streamed reference: {run}"


def _check_servo_outputs(c: StreamClient, run: list[tuple[int, list[float], list[float]]],
                         held: dict[int, int] | None = None) -> int:
    """Every js(t_{k+1}) effort is the servo's u for the reference stamped t_k (or, per ``held``,
    for the one of another stamp); return how many were checked."""
    with c.lock:
        refs = dict(c.sent["reference"])
    n = 0
    for (t_k, theta, _e), (t_next, _p, effort) in itertools.pairwise(run):
        if t_next - t_k != PERIOD:
            continue
        r_stamp = (held or {}).get(t_k, t_k)
        if r_stamp not in refs or not any(effort):
            continue
        want = _expected_servo_u(refs[r_stamp], theta)
        assert np.allclose(effort, want, rtol=1e-9, atol=1e-9), (t_k, r_stamp, effort, want)
        n += 1
    return n


BAD = {
    "nan": (("command", {"values": [math.nan, 0.0, 0.0, 0.0]}), "NaN"),
    "out-of-range": (("command", {"values": [0.0, 150.0, 0.0, 0.0]}), "outside"),
    "misnamed": (("command", {"values": [0.0, 5.0, 0.0, 0.0],
                              "names": ["slew", "shoulder", "elbow", "wirst"]}), "names"),
    "too-few-efforts": (("command", {"values": [0.0, 5.0]}), "efforts"),
}


@pytest.mark.parametrize("fault", list(BAD))
def test_bad_command_latches_the_estop_and_outputs_go_neutral(rig: StreamClient, fault: str) -> None:
    """Expected: estop latched at once, reason in /arm/status, effort 0 from then on, reset needs u=0."""
    bad, why = BAD[fault]
    _arm(rig)
    rig.bad = bad
    rig.set_mode("bad")
    after = rig.wait_states(12)  # valid commands resume after the bad one: the latch must hold
    assert rig.mode == "good"
    st = rig.last_status()
    assert st.get("state") == "estop", st
    assert why in st.get("reason", ""), st
    assert "bad command" in st.get("reason", "") and "estop" in st.get("_message", ""), st
    # at most the sample in flight when the bad command arrived carries the old output
    assert all(e == [0.0] * 4 for _, _, e in after[2:]), after
    ok, msg = rig.call("reset")
    assert not ok and "not zero" in msg, msg
    rig.set_mode("zero")
    rig.wait_states(3)
    ok, msg = rig.call("reset")
    assert ok, msg
    rig.set_mode("silent")


def test_stale_commands_are_ignored_and_the_watchdog_goes_neutral(rig: StreamClient) -> None:
    """Expected: stale commands ignored, the last fresh one held 1 sample, watchdog at the 2nd;
    a fresh command re-arms."""
    _arm(rig)
    rig.wait_states(3)
    with rig.lock:
        rig.old_stamp = rig.states[-6][0]
        rig.mode = "stale"
        last_fresh = max(rig.sent["command"])
    before = int(rig.last_status().get("ignored_commands", "0"))
    after = rig.wait_states(10)
    st = rig.last_status()
    assert st.get("state") == "watchdog", st
    assert f"no command for {WATCHDOG_SAMPLES} samples" in st.get("reason", ""), st
    assert int(st.get("ignored_commands", "0")) >= before + 5, st
    # js(t) carries the output of the interval before t: last_fresh is applied, held one sample
    # (watchdog_samples - 1), then neutral from the watchdog_samples-th sample without a fresh one on
    with rig.lock:
        seen = {t: e for t, _, e in rig.states}
    neutral_from = last_fresh + (WATCHDOG_SAMPLES + 1) * PERIOD
    assert seen.get(last_fresh + PERIOD) == GOOD and seen.get(last_fresh + 2 * PERIOD) == GOOD, (
        last_fresh, sorted(seen.items())[-14:])
    assert all(e == [0.0] * 4 for t, _, e in after if t >= neutral_from), after
    assert any(t >= neutral_from for t, _, _ in after), after
    rig.set_mode("good")
    back = rig.wait_states(6)
    assert rig.last_status().get("state") == "active"
    assert any(e == GOOD for _, _, e in back[2:]), back
    rig.set_mode("silent")


def test_references_that_stop_mid_run_are_held_then_neutral_and_watchdog(rig: StreamClient) -> None:
    """Expected: u = Kp T (r_k - theta_k) while streamed; after the last reference one held sample
    (the last reference, not an older one replayed meanwhile), then neutral + watchdog."""
    _servo_run(rig)
    with rig.lock:
        rig.mode = "silent"  # the supervisor stops (killed, hung, network gone)
        last = max(rig.sent["reference"])
        older = min(rig.sent["reference"])
        # an older reference of this run replayed after the stop, with a value of its own: ignored
        rig.publish("reference", older, (rig.base + np.radians([10.0, 10.0, 0.0, 0.0])).tolist())
    rig.wait_states(LEAD + 8)
    st = rig.last_status()
    assert st.get("state") == "watchdog", st
    assert f"no reference for {WATCHDOG_SAMPLES} samples" in st.get("reason", ""), st
    with rig.lock:
        run = [s for s in rig.states if s[0] >= older - PERIOD]
    seen = {t: e for t, _, e in run}
    # the samples up to the last reference applied their own; the next one held the last reference
    assert _check_servo_outputs(rig, [s for s in run if s[0] <= last + PERIOD]) >= 4
    assert _check_servo_outputs(rig, [s for s in run if last <= s[0] <= last + 2 * PERIOD],
                                held={last + PERIOD: last}) == 2, [s for s in run if s[0] >= last]
    neutral_from = last + (WATCHDOG_SAMPLES + 1) * PERIOD
    later = [(t, e) for t, e in seen.items() if t >= neutral_from]
    assert len(later) >= 4 and all(e == [0.0] * 4 for _, e in later), later
    assert int(st.get("stale_commands", "0")) >= 1, st  # the replay refused as stale
    _inactive(rig)


@pytest.mark.parametrize("fault,stream,fields,why", [
    ("nan", "reference", {"values": [math.nan, 0.0, 0.0, 0.0]}, "non-finite"),
    ("outside-limits", "reference", {"values": [0.0, math.radians(160.0), 0.0, 0.0]},
     "outside the joint limits: shoulder 160.00 deg"),
    ("misnamed", "reference",
     {"values": [0.0, 0.0, 0.0, 0.0], "names": ["slew", "shoulder", "elbow", "wirst"]}, "['wrist'] missing"),
    ("two-points", "reference", {"values": [0.0, 0.0, 0.0, 0.0], "points": 2}, "one point per sample, got 2"),
    ("feedforward-out-of-range", "fem", {"values": [0.0, 150.0, 0.0, 0.0]}, "outside [-100, 100]"),
    ("unused-stream", "command", {"values": [math.nan, 0.0, 0.0, 0.0]}, ""),
])
def test_bad_reference_or_feedforward_latches_the_estop(rig: StreamClient, fault: str, stream: str,
                                                        fields: dict[str, Any], why: str) -> None:
    """Expected: bad data on a stream in use: estop at once (reason names it), effort 0 from then on
    although valid samples keep coming; on a stream not in use (/arm/command under the servo): ignored."""
    _servo_run(rig, feedforward="fem" if stream == "fem" else "none")
    values = fields["values"]
    if stream == "reference" and fault in ("misnamed", "two-points"):
        values = rig.base.tolist()  # well-formed values: the message's shape is the fault
    with rig.lock:
        rig.bad = (stream, fields | {"values": values})
        rig.mode = "bad"
    after = rig.wait_states(12)
    st = rig.last_status()
    if fault == "unused-stream":
        assert st.get("state") == "active", st
        assert _check_servo_outputs(rig, after) >= 8
        _inactive(rig)
        return
    assert st.get("state") == "estop", st
    assert f"bad {stream}" in st.get("reason", "") and why in st.get("reason", ""), st
    assert all(e == [0.0] * 4 for _, _, e in after[2:]), after
    ok, msg = rig.call("reset")  # no /arm/command since the latch: the reset rule is met
    assert ok, msg
    _inactive(rig)


@pytest.mark.parametrize("stream,bag_name",
                         [("command", "identify_physics"), ("reference", "paper_move_physics")])
def test_samples_replayed_from_an_old_bag_are_never_applied(rig: StreamClient, stream: str,
                                                            bag_name: str) -> None:
    """Expected: a freshly activated real-time bridge applies none of a bag's old samples."""
    topic = {"command": "/arm/command", "reference": "/arm/reference"}[stream]
    bag = BAGS / bag_name / "bag"
    recorded = read_bag(bag)[topic]
    assert len(recorded) > 100
    if stream == "command":
        assert max(max(abs(e) for e in m.effort) for _, m in recorded) > 50
        _configure(rig, control="direct")
    else:
        _configure(rig, control="servo", feedforward="none")
    ok, msg = rig.call("activate")  # nothing but the replay feeds the bridge
    assert ok, msg
    before = rig.wait_state("watchdog", samples=START_SAMPLES + 10)  # activated, nothing streamed
    assert f"no {stream} sample within {START_SAMPLES} samples of activation" in before.get("reason", ""), (
        before)
    with rig.lock:
        first, first_status = len(rig.states), len(rig.status)
    play = subprocess.run(
        [exe("arm_supervisor", "bag"), "play", str(bag), "--topics", topic,
         "--wait-for-subscribers", "1", "--wait-timeout", "10"],
        env=dict(os.environ), capture_output=True, text=True, timeout=60,
    )
    assert play.returncode == 0, play.stderr[-2000:]
    assert f"published {len(recorded)} messages" in play.stderr, play.stderr[-2000:]
    rig.wait_states(5)  # the last replayed samples have been handled
    with rig.lock:
        during = rig.states[first:]
        statuses = rig.status[first_status:]
    assert len(during) >= 20, f"only {len(during)} samples while the bag played"
    assert all(e == [0.0] * 4 for _, _, e in during), [e for _, _, e in during if any(e)][:5]
    # never re-armed by a replayed sample; and never e-stopped: late samples in watchdog (outputs
    # neutral) do not latch (a 310 ms stall of this bridge at the replay's start once did)
    assert statuses and all(st.get("state") == "watchdog" for st in statuses), statuses[-1]
    st = statuses[-1]
    stale = int(st.get("stale_commands", "0")) - int(before.get("stale_commands", "0"))
    assert stale == len(recorded), st
    assert int(st.get("commands", "0")) == int(before.get("commands", "0")), st
    # the stamps were the old run's: not one of them lies in this bridge's sample windows
    assert max(stamp(m) for _, m in recorded) < during[0][0] - 10**9
    _inactive(rig)


def test_samples_streamed_before_a_reactivation_and_replayed_after_it_are_ignored(rig: StreamClient) -> None:
    """Expected: the run's references replayed after deactivate + activate (stamps before the new
    floor, seconds old) are all stale: none applied, the bridge never starts (watchdog after 1 s)."""
    _servo_run(rig)
    rig.set_mode("silent")
    rig.wait_states(LEAD + 4)  # every streamed stamp is behind the bridge now (the floor will pass it)
    with rig.lock:
        replay = sorted(rig.sent["reference"].items())
    ok, msg = rig.call("deactivate")
    assert ok, msg
    ok, msg = rig.call("activate")
    assert ok, msg
    before = rig.last_status()
    with rig.lock:
        first = len(rig.states)
        for s, values in replay:
            rig.publish("reference", s, values)
    st = rig.wait_state("watchdog", samples=START_SAMPLES + 10)
    assert f"no reference sample within {START_SAMPLES} samples of activation" in st.get("reason", ""), st
    with rig.lock:
        during = rig.states[first:]
    assert len(during) >= START_SAMPLES and all(e == [0.0] * 4 for _, _, e in during), during
    assert int(st.get("stale_commands", "0")) - int(before.get("stale_commands", "0")) == len(replay), st
    assert int(st.get("commands", "0")) == int(before.get("commands", "0")), st
    _inactive(rig)


def test_run_parameters_change_only_while_inactive_and_are_checked(rig: StreamClient) -> None:
    """Expected: control/feedforward/kp/ki refused while active, bad values refused naming the key,
    every other parameter fixed at start; a good change shows in /arm/status."""
    _arm(rig)
    ok, why = rig.set_params(control="servo")
    assert not ok and "deactivate it first" in why, why
    assert rig.last_status().get("control") == "direct"
    _inactive(rig)
    refused: list[tuple[dict[str, Any], str]] = [
        ({"kp": [-1.0, 300.0, 600.0, 120.0]}, "kp"),
        ({"ki": [math.nan, 400.0, 1200.0, 200.0]}, "ki"),
        ({"kp": [300.0, 300.0]}, "kp: expected 4 values"),
        ({"control": "bogus"}, "control: must be one of servo|open_loop|direct"),
        ({"feedforward": "bogus"}, "feedforward: must be one of none|fem|dbm"),
        ({"control": "open_loop", "feedforward": "none"}, "feedforward must be fem or dbm"),
        ({"rate": 50.0}, "rate: fixed at start"),
        ({"watchdog_samples": 1000}, "watchdog_samples: fixed at start"),
    ]
    for params, want in refused:
        ok, why = rig.set_params(**params)
        assert not ok and want in why, (params, why)
    rig.wait_states(2)
    assert rig.last_status().get("control") == "direct"
    ok, why = rig.set_params(control="open_loop", feedforward="dbm")
    assert ok, why
    rig.wait_states(2)
    st = rig.last_status()
    assert st.get("control") == "open_loop" and st.get("feedforward") == "dbm", st
    assert "dbm:0" in st.get("buffered", "") and "reference" not in st.get("buffered", ""), st
    ok, why = rig.set_params(control="direct", feedforward="none")
    assert ok, why
