"""Fault test: the wall clock jumps (NTP step, an operator setting the date) while the bridge runs.

The level: the bridge node's sample loop (``arm_daq_bridge.node.DaqBridgeNode._loop``) is where time
is read; the ROS-free cycle (:class:`arm_daq_bridge.bridge.Bridge`) takes stamps as arguments and
reads no clock at all. So the node runs in this process with its ``time`` module replaced by one
whose wall clock (``time``, ``time_ns``) jumps +1 h after 0.6 s and -2 h after 1.2 s while the
monotonic clocks run true; the node's own rclpy machinery is untouched. Expected:

* real time: the sample period stays 40 ms (no stall for an hour after a backward jump, no burst
  of catch-up samples after a forward one: deadlines come from the monotonic clock), and the
  /joint_states stamps advance by exactly one period per sample across both jumps (stamps are
  t0 + k T, not re-read from the wall clock);
* lockstep: the stamps are the simulated time 1 s + k T whatever the wall clock does.
"""

from __future__ import annotations

import threading
import time
import types
from typing import Any

import numpy as np
import pytest

pytestmark = pytest.mark.ros

PERIOD_NS = 40_000_000


class JumpingClock(types.SimpleNamespace):
    """A stand-in for the ``time`` module: wall clock jumps, monotonic clocks are real."""

    def __init__(self) -> None:
        super().__init__()
        self.t_start = time.monotonic()
        for name in ("monotonic", "monotonic_ns", "perf_counter", "perf_counter_ns", "sleep"):
            setattr(self, name, getattr(time, name))

    def offset_ns(self) -> int:
        dt = time.monotonic() - self.t_start
        if dt < 0.6:
            return 0
        if dt < 1.2:
            return 3600 * 10**9
        return -3600 * 10**9

    def time_ns(self) -> int:
        return time.time_ns() + self.offset_ns()

    def time(self) -> float:
        return self.time_ns() / 1e9


def _run_bridge(
    rclpy_context: Any, monkeypatch: pytest.MonkeyPatch, timing: str, seconds: float = 2.0
) -> list[tuple[int, float]]:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from sensor_msgs.msg import JointState

    from arm_daq_bridge import node as bridge_node
    from arm_description.ros_common import control_qos

    fake = JumpingClock()
    monkeypatch.setattr(bridge_node, "time", fake)
    from rclpy.parameter import Parameter

    node = bridge_node.DaqBridgeNode(
        context=rclpy_context,
        parameter_overrides=[
            Parameter("backend", value="sim"),
            Parameter("timing", value=timing),
            Parameter("plant", value="table2"),
            Parameter("discovery_wait", value=0.1),  # the one-bridge check: not the subject here
        ],
    )
    listener = rclpy.create_node("clock_listener", context=rclpy_context)
    got: list[tuple[int, float]] = []
    lock = threading.Lock()

    def on_js(msg: Any) -> None:
        with lock:
            got.append((msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec, time.monotonic()))

    listener.create_subscription(JointState, "/joint_states", on_js, control_qos())
    ex = SingleThreadedExecutor(context=rclpy_context)
    ex.add_node(node)
    ex.add_node(listener)
    end = time.monotonic() + seconds + 1.0
    try:
        while time.monotonic() < end:
            ex.spin_once(timeout_sec=0.01)
    finally:
        node.shutdown()
        node.destroy_node()
        listener.destroy_node()
    return got


@pytest.mark.quiet_machine  # a real-time bridge (conftest._machine_share)
def test_realtime_bridge_keeps_its_period_across_wall_clock_jumps(
    rclpy_context: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Expected: 40 ms periods across +1 h / -2 h jumps; stamps advance by one period per sample."""
    got = _run_bridge(rclpy_context, monkeypatch, "realtime")
    assert len(got) >= 50, f"only {len(got)} samples in 3 s: the loop stalled"
    stamps = np.array([s for s, _ in got])
    recv = np.array([t for _, t in got])
    assert np.all(np.diff(stamps) == PERIOD_NS), "stamps jumped with the wall clock"
    span = recv[-1] - recv[0]
    assert abs(span - (len(got) - 1) * 0.04) < 0.25, f"{len(got)} samples in {span:.2f} s: not 25 Hz"
    assert np.max(np.diff(recv)) < 0.2, "a stall"


def test_lockstep_stamps_are_simulated_time(rclpy_context: Any, monkeypatch: pytest.MonkeyPatch) -> None:
    """Expected: stamps 1 s + k T exactly, whatever the wall clock does."""
    got = _run_bridge(rclpy_context, monkeypatch, "lockstep")
    stamps = np.array([s for s, _ in got])
    assert len(stamps) >= 50
    assert np.all((stamps - 10**9) % PERIOD_NS == 0) and np.all(np.diff(stamps) == PERIOD_NS)
    assert stamps[0] < 10**9 + 5 * PERIOD_NS
