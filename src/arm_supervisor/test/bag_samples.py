"""Sample messages for the bag tests, serialized by rosbags (no ROS needed)."""

from __future__ import annotations

from typing import Any

import numpy as np
from rosbags.typesys import Stores, get_typestore

from arm_supervisor.bag.qos import QosProfile
from arm_supervisor.bag.writer import BagWriter

STORE = get_typestore(Stores.ROS2_JAZZY)
T0 = 1_700_000_000_000_000_000  # ns, an arbitrary epoch time
DT = 40_000_000  # 25 Hz

CONTROL = QosProfile(history="keep_last", depth=10, reliability="reliable", durability="volatile")
LATCHED = QosProfile(history="keep_last", depth=1, reliability="reliable", durability="transient_local")
GRAPH = QosProfile(history="unknown", depth=0, reliability="reliable", durability="volatile",
                   deadline=(9223372036, 854775807), lifespan=(9223372036, 854775807), liveliness="automatic",
                   liveliness_lease_duration=(9223372036, 854775807))


def _t(ns: int) -> Any:
    return STORE.types["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)


def _h(ns: int) -> Any:
    return STORE.types["std_msgs/msg/Header"](stamp=_t(ns), frame_id="")


def joint_state(k: int) -> Any:
    """Build a JointState with sample-dependent content."""
    return STORE.types["sensor_msgs/msg/JointState"](
        header=_h(T0 + k * DT), name=["slew", "shoulder", "elbow", "wrist"],
        position=np.array([0.01 * k, -0.1, 0.2 + k, 1e-3]), velocity=np.array([0.5, 0.0, -0.5, 0.25]),
        effort=np.array([float(k % 7), -100.0, 100.0, 0.0]))


def trajectory(k: int) -> Any:
    """Build a one-point JointTrajectory (like /arm/reference)."""
    ts = STORE.types
    pt = ts["trajectory_msgs/msg/JointTrajectoryPoint"](
        positions=np.array([k * 0.1, 0.2, 0.3, 0.4]), velocities=np.array([1.0, 2.0, 3.0, 4.0]),
        accelerations=np.array([0.0, 0.0, 0.0, -9.81]), effort=np.array([], dtype=np.float64),
        time_from_start=ts["builtin_interfaces/msg/Duration"](sec=k // 25, nanosec=(k % 25) * DT))
    return ts["trajectory_msgs/msg/JointTrajectory"](header=_h(T0 + k * DT),
                                                     joint_names=["slew", "shoulder", "elbow", "wrist"],
                                                     points=[pt])


def diagnostics(k: int) -> Any:
    """Build a DiagnosticArray with a byte level and key/values."""
    ts = STORE.types
    st = ts["diagnostic_msgs/msg/DiagnosticStatus"](
        level=k % 3, name="bridge", message=f"sample {k}", hardware_id="sim",
        values=[ts["diagnostic_msgs/msg/KeyValue"](key="state", value="active")])
    return ts["diagnostic_msgs/msg/DiagnosticArray"](header=_h(T0 + k * DT), status=[st])


def clock(k: int) -> Any:
    """Build a rosgraph Clock."""
    return STORE.types["rosgraph_msgs/msg/Clock"](clock=_t(T0 + k * DT))


SAMPLES = {
    "/joint_states": ("sensor_msgs/msg/JointState", joint_state, CONTROL),
    "/arm/reference": ("trajectory_msgs/msg/JointTrajectory", trajectory, CONTROL),
    "/arm/status": ("diagnostic_msgs/msg/DiagnosticArray", diagnostics, GRAPH),
    "/clock": ("rosgraph_msgs/msg/Clock", clock, CONTROL),
    "/arm/planned_trajectory": ("trajectory_msgs/msg/JointTrajectory", trajectory, LATCHED),
    "/arm/fem/feedforward": ("sensor_msgs/msg/JointState", joint_state, CONTROL),
    "/arm/dbm/feedforward": ("sensor_msgs/msg/JointState", joint_state, CONTROL),
}


def cdr(topic: str, k: int) -> bytes:
    """CDR bytes of sample ``k`` of ``topic``."""
    msgtype, make, _ = SAMPLES[topic]
    return bytes(STORE.serialize_cdr(make(k), msgtype))


def write_bag(path: Any, topics: dict[str, int], **kw: Any) -> dict[str, list[tuple[int, bytes]]]:
    """Write a bag with ``n`` messages per topic, interleaved at 25 Hz; returns what was written."""
    written: dict[str, list[tuple[int, bytes]]] = {t: [] for t in topics}
    with BagWriter(path, **kw) as w:
        for t in topics:
            w.add_topic(t, SAMPLES[t][0], offered_qos_profiles=[SAMPLES[t][2]])
        for k in range(max(topics.values(), default=0)):
            for j, (t, n) in enumerate(topics.items()):
                if k < n:
                    stamp = T0 + k * DT + j * 1000
                    data = cdr(t, k)
                    w.write(t, stamp, data)
                    written[t].append((stamp, data))
    return written


#: simulated time of a lockstep run's first sample (ns): far from the log times (T0), so a recorded
#: sim-time clock and a clock published from the bag time cannot be mistaken for each other
SIM0 = 5_000_000_000


def write_namespaced_bag(path: Any, namespace: str, n: int) -> dict[str, list[tuple[int, bytes]]]:
    """Write a bag like ``graph --namespace``'s; returns what was written.

    Topics /NS/joint_states, /NS/arm/reference and the remapped clock /NS/clock (lockstep: simulated
    time SIM0 + k DT, logged at the receive time T0 + k DT + ...), ``n`` messages each.
    """
    ns = namespace.rstrip("/")
    written: dict[str, list[tuple[int, bytes]]] = {}
    with BagWriter(path) as w:
        for t in ("/joint_states", "/arm/reference", "/clock"):
            w.add_topic(ns + t, SAMPLES[t][0], offered_qos_profiles=[SAMPLES[t][2]])
            written[ns + t] = []
        for k in range(n):
            for j, t in enumerate(("/joint_states", "/arm/reference", "/clock")):
                stamp = T0 + k * DT + j * 1000
                msg = (STORE.types["rosgraph_msgs/msg/Clock"](clock=_t(SIM0 + k * DT)) if t == "/clock"
                       else SAMPLES[t][1](k))
                data = bytes(STORE.serialize_cdr(msg, SAMPLES[t][0]))
                w.write(ns + t, stamp, data)
                written[ns + t].append((stamp, data))
    return written
