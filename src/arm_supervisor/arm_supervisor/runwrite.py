"""Synthetic runs with known truth: arrays written as a run bag that ``runio.load_run`` reads back.

Written with the ``rosbags`` writer (not armlab's), so that a test of the reader does not read
what the code under test wrote.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from arm_description.interfaces import (
    CLOCK,
    COMMAND,
    DBM_FEEDFORWARD,
    FEM_FEEDFORWARD,
    FEM_TORQUE,
    JOINT_NAMES,
    JOINT_STATES,
    PLANNED_TRAJECTORY,
    REFERENCE,
    STATUS,
    TOPIC_TYPES,
    clock_topic,
    resolve,
)

from .runio import FloatArray, IntArray, Planned


def _typestore() -> Any:
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def write_run(
    path: str | Path,
    stamp_ns: IntArray,
    ref_q: FloatArray,
    *,
    ref_qd: FloatArray | None = None,
    ref_qdd: FloatArray | None = None,
    measured_q: FloatArray | None = None,
    applied_u: FloatArray | None = None,
    command_u: FloatArray | None = None,
    fem_u: FloatArray | None = None,
    fem_torque: FloatArray | None = None,
    dbm_u: FloatArray | None = None,
    planned: Planned | None = None,
    status: dict[str, str] | None = None,
    namespace: str = "/",
) -> Path:
    """Write arrays as a run bag (rosbag2 version 9, MCAP) that :func:`load_run` reads back.

    The inverse of :func:`load_run` for synthetic runs with known truth (tests, examples):
    ``/joint_states`` gets one message per reference stamp plus one more a sample later, with
    ``effort`` following :data:`APPLIED_U_CONVENTION` (message k+1 carries ``applied_u[k]``, the
    first carries zeros). Arrays left ``None`` leave their topic out of the bag. The topics are
    armlab's names resolved in ``namespace`` (``/joint_states``, or ``/arm1/joint_states``), as
    the recorder of a graph in that namespace writes them.
    """
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys.stores.ros2_jazzy import builtin_interfaces__msg__Duration as Duration
    from rosbags.typesys.stores.ros2_jazzy import builtin_interfaces__msg__Time as Time
    from rosbags.typesys.stores.ros2_jazzy import diagnostic_msgs__msg__DiagnosticArray as DiagnosticArray
    from rosbags.typesys.stores.ros2_jazzy import diagnostic_msgs__msg__DiagnosticStatus as DiagnosticStatus
    from rosbags.typesys.stores.ros2_jazzy import diagnostic_msgs__msg__KeyValue as KeyValue
    from rosbags.typesys.stores.ros2_jazzy import sensor_msgs__msg__JointState as JointState
    from rosbags.typesys.stores.ros2_jazzy import std_msgs__msg__Header as Header
    from rosbags.typesys.stores.ros2_jazzy import trajectory_msgs__msg__JointTrajectory as JointTrajectory
    from rosbags.typesys.stores.ros2_jazzy import (
        trajectory_msgs__msg__JointTrajectoryPoint as JointTrajectoryPoint,
    )

    ts = _typestore()
    p = Path(path)
    stamps = np.asarray(stamp_ns, dtype=np.int64)
    n = stamps.shape[0]
    names = list(JOINT_NAMES)
    dt = int(stamps[1] - stamps[0]) if n > 1 else 40_000_000

    def header(ns: int) -> Any:
        return Header(stamp=Time(sec=int(ns) // 1_000_000_000, nanosec=int(ns) % 1_000_000_000), frame_id="")

    def arr(a: FloatArray | None, k: int) -> NDArray[np.float64]:
        if a is None:
            return np.zeros(0, dtype=np.float64)
        return np.ascontiguousarray(a[k], dtype=np.float64)

    def jstate(ns: int, pos: Any, vel: Any, eff: Any) -> Any:
        f64 = np.float64
        return JointState(header=header(ns), name=names, position=np.asarray(pos, dtype=f64),
                          velocity=np.asarray(vel, dtype=f64), effort=np.asarray(eff, dtype=f64))

    def point(q: Any, qd: Any, qdd: Any, t: float) -> Any:
        sec = math.floor(t)
        return JointTrajectoryPoint(
            positions=np.asarray(q, dtype=np.float64), velocities=np.asarray(qd, dtype=np.float64),
            accelerations=np.asarray(qdd, dtype=np.float64), effort=np.zeros(0, dtype=np.float64),
            time_from_start=Duration(sec=int(sec), nanosec=round((t - sec) * 1e9)))

    zeros = np.zeros((n, len(names)))
    qd_ = ref_qd if ref_qd is not None else zeros
    qdd_ = ref_qdd if ref_qdd is not None else zeros
    with Writer(p, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conns: dict[str, Any] = {}
        for topic, (msgtype, _) in TOPIC_TYPES.items():
            name = clock_topic(namespace) if topic == CLOCK else resolve(topic, namespace)
            conns[topic] = writer.add_connection(name, msgtype, typestore=ts)

        def put(topic: str, ns: int, msg: Any) -> None:
            writer.write(conns[topic], int(ns), ts.serialize_cdr(msg, TOPIC_TYPES[topic][0]))

        if planned is not None:
            traj = JointTrajectory(header=header(planned.stamp_ns), joint_names=names, points=[
                point(planned.q[i], planned.qd[i], planned.qdd[i], float(planned.t[i]))
                for i in range(planned.q.shape[0])])
            put(PLANNED_TRAJECTORY, int(stamps[0]) if n else 0, traj)
        meas = measured_q if measured_q is not None else ref_q
        for k in range(n + 1):
            ns = int(stamps[k]) if k < n else int(stamps[-1]) + dt
            kk = min(k, n - 1)
            eff = np.zeros(len(names)) if k == 0 or applied_u is None else applied_u[k - 1]
            put(JOINT_STATES, ns, jstate(ns, meas[kk], np.zeros(len(names)), eff))
            if k == n:
                break
            put(REFERENCE, ns, JointTrajectory(header=header(ns), joint_names=names,
                                               points=[point(ref_q[k], qd_[k], qdd_[k], 0.0)]))
            for topic, a in ((FEM_TORQUE, fem_torque), (FEM_FEEDFORWARD, fem_u), (DBM_FEEDFORWARD, dbm_u),
                             (COMMAND, command_u)):
                if a is not None:
                    pos = ref_q[k] if topic in (FEM_TORQUE, FEM_FEEDFORWARD) else np.zeros(0)
                    vel = qd_[k] if topic in (FEM_TORQUE, FEM_FEEDFORWARD) else np.zeros(0)
                    put(topic, ns, jstate(ns, pos, vel, arr(a, k)))
        if status:
            kv = [KeyValue(key=str(key), value=str(val)) for key, val in status.items()]
            msg = DiagnosticArray(header=header(int(stamps[-1]) if n else 0), status=[DiagnosticStatus(
                level=0, name="daq_bridge", message="", hardware_id="sim", values=kv)])
            put(STATUS, int(stamps[-1]) if n else 0, msg)
    return p
