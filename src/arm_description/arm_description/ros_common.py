"""Small rclpy helpers shared by armlab's nodes: QoS profiles and message conversion.

This is the only module of arm_description that imports rclpy; the maths modules do not.
"""

from __future__ import annotations

from collections.abc import Sequence

from builtin_interfaces.msg import Time
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from .interfaces import TOPIC_TYPES, ns_to_stamp, stamp_to_ns


def control_qos() -> QoSProfile:
    """Control topics: reliable, keep_last 10, volatile (DESIGN.md section 2)."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                      reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)


def latched_qos() -> QoSProfile:
    """/arm/planned_trajectory: reliable, transient-local, depth 1."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def clock_qos() -> QoSProfile:
    """/clock as rosgraph publishes it: best effort would drop lockstep ticks, so reliable."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                      reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)


def qos_for(topic: str) -> QoSProfile:
    """Return the QoS profile of one of armlab's topics."""
    kind = TOPIC_TYPES[topic][1]
    return {"control": control_qos, "latched": latched_qos, "clock": clock_qos}[kind]()


def time_to_ns(t: Time) -> int:
    """Nanoseconds of a builtin_interfaces/Time."""
    return stamp_to_ns(t.sec, t.nanosec)


def ns_to_time(ns: int) -> Time:
    """builtin_interfaces/Time of nanoseconds."""
    sec, nsec = ns_to_stamp(ns)
    return Time(sec=sec, nanosec=nsec)


def joint_state(names: Sequence[str], stamp_ns: int, position: Sequence[float] = (),
                velocity: Sequence[float] = (), effort: Sequence[float] = ()):  # type: ignore[no-untyped-def]
    """Build a sensor_msgs/JointState."""
    from sensor_msgs.msg import JointState

    msg = JointState()
    msg.header.stamp = ns_to_time(stamp_ns)
    msg.name = list(names)
    msg.position = [float(x) for x in position]
    msg.velocity = [float(x) for x in velocity]
    msg.effort = [float(x) for x in effort]
    return msg
