"""Fault tests: bad commands sent to a running ``daq_bridge`` (simulated physics arm, real time, 25 Hz).

One bridge process for the module; an in-process test node plays the servo: it activates the
bridge and answers every ``/joint_states`` sample with a valid command (u = 5 on the shoulder),
checks that the bridge applies it (the ``effort`` of the next ``/joint_states``), then injects one
fault. Expected behaviour per fault:

* NaN, out of range (|u| > 100) or misnamed joints: the e-stop latches at once (``/arm/status``
  state ``estop``, the reason names the fault), the outputs are neutral from the next sample on
  (``/joint_states`` effort all zero) and stay neutral although valid commands keep coming
  (latched); ``/arm/reset`` is refused while the latest command is non-zero and accepted after a
  zero command.
* Stale commands (stamped with an old sample, the servo otherwise silent): ignored (counted in
  ``ignored_commands``), the watchdog trips after ``watchdog_samples`` (2) samples: state
  ``watchdog``, reason "no valid command for 2 samples", outputs neutral; a fresh command
  re-arms it (not a latch: a late network packet must not need a human to reset).
* Old commands replayed from a bag (``bag play`` of the shipped paper move's ``/arm/command``,
  142 commands up to u = 98) into the freshly activated bridge: none is applied (every
  ``/joint_states`` effort stays 0, each counted in ``stale_commands``), the watchdog stays tripped.
"""

from __future__ import annotations

import math
import os
import subprocess
import threading
import time
from pathlib import Path
from typing import Any

import pytest
from systest import exe, read_bag, stamp

pytestmark = pytest.mark.ros

JOINTS = ["slew", "shoulder", "elbow", "wrist"]
GOOD = [0.0, 5.0, 0.0, 0.0]


class FakeServo:
    """In-process node: answers /joint_states with a command chosen by ``mode``; records what it saw."""

    def __init__(self) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from sensor_msgs.msg import JointState
        from std_srvs.srv import Trigger

        from arm_description.ros_common import control_qos

        self.ctx = Context()
        rclpy.init(context=self.ctx)
        self.node = rclpy.create_node("fault_servo", context=self.ctx)
        qos = control_qos()
        self.pub = self.node.create_publisher(JointState, "/arm/command", qos)
        self.lock = threading.Lock()
        self.states: list[tuple[int, list[float]]] = []  # (stamp ns, effort)
        self.status: list[dict[str, str]] = []
        self.mode = "silent"
        self.bad: tuple[list[str], list[float]] | None = None
        self.old_stamp = 0
        self.node.create_subscription(JointState, "/joint_states", self._on_js, qos)
        self.node.create_subscription(DiagnosticArray, "/arm/status", self._on_status, qos)
        self.clients = {n: self.node.create_client(Trigger, f"/arm/{n}") for n in ("activate", "reset")}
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

    def _send(self, stamp: int, names: list[str], effort: list[float]) -> None:
        from arm_description.ros_common import joint_state

        msg = joint_state(names, stamp, effort=effort)
        self.pub.publish(msg)

    def _on_js(self, msg: Any) -> None:
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        with self.lock:
            self.states.append((stamp, list(msg.effort)))
            mode = self.mode
        if mode == "good":
            self._send(stamp, JOINTS, GOOD)
        elif mode == "zero":
            self._send(stamp, JOINTS, [0.0] * 4)
        elif mode == "bad" and self.bad is not None:
            self._send(stamp, *self.bad)
            with self.lock:
                self.mode = "good"  # one bad command, then valid ones again: the latch must hold
        elif mode == "stale":
            self._send(self.old_stamp, JOINTS, GOOD)

    def _on_status(self, msg: Any) -> None:
        for st in msg.status:
            with self.lock:
                self.status.append({kv.key: kv.value for kv in st.values} | {"_message": st.message})

    def call(self, name: str, timeout: float = 10.0) -> tuple[bool, str]:
        cli = self.clients[name]
        assert cli.wait_for_service(timeout_sec=timeout), f"/arm/{name} not available"
        fut = cli.call_async(self.Trigger.Request())
        end = time.monotonic() + timeout
        while not fut.done() and time.monotonic() < end:
            time.sleep(0.01)
        assert fut.done(), f"/arm/{name} did not answer"
        res = fut.result()
        return bool(res.success), str(res.message)

    def wait_states(self, n: int, timeout: float = 10.0) -> list[tuple[int, list[float]]]:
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
    """A running bridge (sim, realtime 25 Hz) and the fake servo."""
    from arm_description.rosenv import network_env_problem

    env = dict(os.environ)
    problem = network_env_problem(env)
    if problem is not None:
        pytest.fail(f"refusing to start a ROS process: {problem}", pytrace=False)
    env["PYTHONUNBUFFERED"] = "1"
    bridge = subprocess.Popen(
        [
            exe("arm_daq_bridge", "daq_bridge"),
            "--ros-args",
            "-p",
            "backend:=sim",
            "-p",
            "plant:=physics",
            "-p",
            "timing:=realtime",
            "-p",
            "status_every:=1",
        ],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
    )
    servo = FakeServo()
    try:
        servo.wait_states(5, timeout=30)
        yield servo
    finally:
        servo.close()
        bridge.send_signal(2)
        try:
            out, _ = bridge.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            bridge.kill()
            out, _ = bridge.communicate()
        assert "outputs neutral" in out, out[-2000:]


def _arm(servo: FakeServo) -> None:
    """Bring the bridge to active with valid commands flowing and applied."""
    if servo.last_status().get("state") == "estop":
        servo.mode = "zero"
        servo.wait_states(3)
        ok, msg = servo.call("reset")
        assert ok, msg
    servo.mode = "good"
    ok, msg = servo.call("activate")
    assert ok, msg
    applied = servo.wait_states(8)
    assert any(e == GOOD for _, e in applied[2:]), f"valid commands were not applied: {applied}"


BAD = {
    "nan": ((JOINTS, [math.nan, 0.0, 0.0, 0.0]), "NaN"),
    "out-of-range": ((JOINTS, [0.0, 150.0, 0.0, 0.0]), "outside"),
    "misnamed": ((["slew", "shoulder", "elbow", "wirst"], [0.0, 5.0, 0.0, 0.0]), "names"),
    "too-few-efforts": ((JOINTS, [0.0, 5.0]), "efforts"),
}


@pytest.mark.parametrize("fault", list(BAD))
def test_bad_command_latches_the_estop_and_outputs_go_neutral(rig: FakeServo, fault: str) -> None:
    """Expected: estop latched at once, reason in /arm/status, effort 0 from then on, reset needs u=0."""
    (names, effort), why = BAD[fault]
    _arm(rig)
    rig.bad = (names, effort)
    rig.mode = "bad"
    after = rig.wait_states(12)  # valid commands resume after the bad one: the latch must hold
    assert rig.mode == "good"
    st = rig.last_status()
    assert st.get("state") == "estop", st
    assert why in st.get("reason", ""), st
    assert "bad command" in st.get("reason", "") and "estop" in st.get("_message", ""), st
    # at most the sample in flight when the bad command arrived carries the old output
    assert all(e == [0.0] * 4 for _, e in after[2:]), after
    ok, msg = rig.call("reset")
    assert not ok and "not zero" in msg, msg
    rig.mode = "zero"
    rig.wait_states(3)
    ok, msg = rig.call("reset")
    assert ok, msg


def test_stale_commands_are_ignored_and_the_watchdog_goes_neutral(rig: FakeServo) -> None:
    """Expected: stale commands ignored, watchdog after 2 samples, outputs neutral, fresh re-arms."""
    _arm(rig)
    with rig.lock:
        rig.old_stamp = rig.states[-6][0]
    before = int(rig.last_status().get("ignored_commands", "0"))
    rig.mode = "stale"
    after = rig.wait_states(10)
    st = rig.last_status()
    assert st.get("state") == "watchdog", st
    assert "no valid command" in st.get("reason", ""), st
    assert int(st.get("ignored_commands", "0")) >= before + 5, st
    assert all(e == [0.0] * 4 for _, e in after[4:]), after
    rig.mode = "good"
    back = rig.wait_states(6)
    assert rig.last_status().get("state") == "active"
    assert any(e == GOOD for _, e in back[2:]), back
    rig.mode = "silent"


def test_commands_replayed_from_an_old_bag_are_never_applied(rig: FakeServo) -> None:
    """Expected: a freshly activated real-time bridge applies none of a bag's old commands."""
    bag = Path(__file__).resolve().parents[1] / "bags" / "paper_move_physics" / "bag"
    recorded = read_bag(bag)["/arm/command"]
    assert len(recorded) > 100 and max(max(abs(e) for e in m.effort) for _, m in recorded) > 50
    if rig.last_status().get("state") == "estop":
        _arm(rig)
    rig.mode = "silent"  # nothing but the replay commands the bridge
    ok, msg = rig.call("activate")
    assert ok, msg
    rig.wait_states(4)
    before = rig.last_status()
    assert before.get("state") == "watchdog", before  # activated, no command yet
    with rig.lock:
        first, first_status = len(rig.states), len(rig.status)
    play = subprocess.run(
        [exe("arm_supervisor", "bag"), "play", str(bag), "--topics", "/arm/command",
         "--wait-for-subscribers", "1", "--wait-timeout", "10"],
        env=dict(os.environ), capture_output=True, text=True, timeout=60,
    )
    assert play.returncode == 0, play.stderr[-2000:]
    assert f"published {len(recorded)} messages" in play.stderr, play.stderr[-2000:]
    rig.wait_states(5)  # the last replayed commands have been handled
    with rig.lock:
        during = rig.states[first:]
        statuses = rig.status[first_status:]
    assert len(during) >= 20, f"only {len(during)} samples while the bag played"
    assert all(e == [0.0] * 4 for _, e in during), [e for _, e in during if any(e)][:5]
    # never re-armed by a replayed command (on a loaded machine an overrun e-stop may also latch)
    assert statuses and all(st.get("state") in ("watchdog", "estop") for st in statuses), statuses[-1]
    assert all(st.get("state") == "watchdog" or "overruns" in st.get("reason", "") for st in statuses)
    st = statuses[-1]
    stale = int(st.get("stale_commands", "0")) - int(before.get("stale_commands", "0"))
    assert stale == len(recorded), st
    assert int(st.get("commands", "0")) == int(before.get("commands", "0")), st
    # the stamps were the old run's: not one of them lies in this bridge's sample windows
    assert max(stamp(m) for _, m in recorded) < during[0][0] - 10**9
