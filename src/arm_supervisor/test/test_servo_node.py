"""The servo node in-process with real rclpy: joins by stamp, never commands on bad data."""

from __future__ import annotations

import math
import time
from typing import Any

import pytest

pytestmark = pytest.mark.ros


def _spin_until(executor: Any, cond: Any, timeout: float = 5.0) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.02)
        if cond():
            return True
    return cond()


@pytest.fixture
def graph(rclpy_context: Any) -> Any:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import JointState
    from trajectory_msgs.msg import JointTrajectory

    from arm_description.interfaces import COMMAND, DBM_FEEDFORWARD, JOINT_STATES, REFERENCE
    from arm_description.ros_common import control_qos
    from arm_supervisor.servo_node import ServoNode

    servo = ServoNode(context=rclpy_context, parameter_overrides=[
        Parameter("feedforward", value="dbm"), Parameter("kp", value=[10.0, 10.0, 10.0, 10.0]),
        Parameter("ki", value=[0.0, 0.0, 0.0, 0.0]), Parameter("joint_state_timeout", value=1.0)])
    peer = rclpy.create_node("servo_test_peer", context=rclpy_context)
    qos = control_qos()
    pubs = {"ref": peer.create_publisher(JointTrajectory, REFERENCE, qos),
            "js": peer.create_publisher(JointState, JOINT_STATES, qos),
            "ff": peer.create_publisher(JointState, DBM_FEEDFORWARD, qos)}
    got: list[JointState] = []
    peer.create_subscription(JointState, COMMAND, got.append, qos)
    ex = SingleThreadedExecutor(context=rclpy_context)
    ex.add_node(servo)
    ex.add_node(peer)
    assert _spin_until(ex, lambda: all(p.get_subscription_count() >= 1 for p in pubs.values())
                       and peer.count_publishers(COMMAND) >= 1)
    yield ex, servo, pubs, got
    ex.shutdown()
    servo.destroy_node()
    peer.destroy_node()


def _ref(stamp_ns: int, q: list[float]) -> Any:
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    from arm_description.interfaces import JOINT_NAMES
    from arm_description.ros_common import ns_to_time

    msg = JointTrajectory()
    msg.header.stamp = ns_to_time(stamp_ns)
    msg.joint_names = list(JOINT_NAMES)
    msg.points = [JointTrajectoryPoint(positions=q, velocities=[0.0] * 4, accelerations=[0.0] * 4)]
    return msg


def _js(stamp_ns: int, position: list[float] = (), effort: list[float] = (),  # type: ignore[assignment]
        names: tuple[str, ...] | None = None) -> Any:
    from arm_description.interfaces import JOINT_NAMES
    from arm_description.ros_common import joint_state

    return joint_state(names or JOINT_NAMES, stamp_ns, position=position, effort=effort)


def test_command_carries_the_stamp_of_the_joined_sample(graph: Any) -> None:
    ex, _servo, pubs, got = graph
    t = 1_000_000_000
    pubs["js"].publish(_js(t, position=[0.0, 0.0, 0.0, 0.0]))
    pubs["ref"].publish(_ref(t, [0.1, 0.0, 0.0, 0.0]))
    # no feedforward for t yet: no command
    _spin_until(ex, lambda: bool(got), timeout=0.3)
    assert got == []
    pubs["ff"].publish(_js(t, effort=[1.0, 2.0, 3.0, 4.0]))
    assert _spin_until(ex, lambda: bool(got))
    cmd = got[0]
    assert (cmd.header.stamp.sec, cmd.header.stamp.nanosec) == (1, 0)
    assert list(cmd.name) == ["slew", "shoulder", "elbow", "wrist"]
    # motor coordinates: e_q = T e_theta = [0.1, 0, 0, 0]; u = ff + 10 e_q
    assert list(cmd.effort) == pytest.approx([2.0, 2.0, 3.0, 4.0])


def test_mismatched_stamps_and_nan_data_never_produce_a_command(graph: Any) -> None:
    ex, _servo, pubs, got = graph
    t = 2_000_000_000
    pubs["js"].publish(_js(t, position=[0.0] * 4))
    pubs["ref"].publish(_ref(t + 40_000_000, [0.1, 0.0, 0.0, 0.0]))  # another sample
    pubs["ff"].publish(_js(t, effort=[0.0] * 4))
    _spin_until(ex, lambda: bool(got), timeout=0.3)
    assert got == []
    t2 = t + 80_000_000
    pubs["js"].publish(_js(t2, position=[0.0, math.nan, 0.0, 0.0]))
    pubs["ref"].publish(_ref(t2, [0.1, 0.0, 0.0, 0.0]))
    pubs["ff"].publish(_js(t2, effort=[0.0] * 4))
    _spin_until(ex, lambda: bool(got), timeout=0.3)
    assert got == []
    t3 = t2 + 40_000_000
    pubs["js"].publish(_js(t3, position=[0.0] * 4, names=("slew", "shoulder", "elbow", "hand")))
    pubs["ref"].publish(_ref(t3, [0.1, 0.0, 0.0, 0.0]))
    pubs["ff"].publish(_js(t3, effort=[math.inf, 0.0, 0.0, 0.0]))
    _spin_until(ex, lambda: bool(got), timeout=0.3)
    assert got == []
    # a good sample afterwards is commanded
    t4 = t3 + 40_000_000
    pubs["js"].publish(_js(t4, position=[0.0] * 4))
    pubs["ref"].publish(_ref(t4, [0.0] * 4))
    pubs["ff"].publish(_js(t4, effort=[0.5] * 4))
    assert _spin_until(ex, lambda: bool(got))
    assert (got[0].header.stamp.sec, got[0].header.stamp.nanosec) == (2, 160_000_000)


def test_stops_commanding_when_joint_states_stop(graph: Any) -> None:
    ex, servo, pubs, got = graph
    t = 3_000_000_000
    for k in range(3):
        s = t + k * 40_000_000
        pubs["js"].publish(_js(s, position=[0.0] * 4))
        pubs["ref"].publish(_ref(s, [0.0] * 4))
        pubs["ff"].publish(_js(s, effort=[0.0] * 4))
    assert _spin_until(ex, lambda: len(got) == 3)
    # references (and feedforward) keep coming but the bridge went silent
    for k in range(3, 8):
        s = t + k * 40_000_000
        pubs["ref"].publish(_ref(s, [0.0] * 4))
        pubs["ff"].publish(_js(s, effort=[0.0] * 4))
    assert _spin_until(ex, lambda: servo.stalled, timeout=3.0)
    assert len(got) == 3
