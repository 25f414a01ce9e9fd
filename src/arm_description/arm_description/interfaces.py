"""Names of armlab's ROS interfaces (docs/DESIGN.md section 2), without importing ROS.

One place for topic and service names, the joint order and the stamp arithmetic; the QoS
profiles themselves are built by :mod:`arm_description.ros_common`, which does import rclpy.
"""

from __future__ import annotations

JOINT_NAMES: tuple[str, ...] = ("slew", "shoulder", "elbow", "wrist")

JOINT_STATES = "/joint_states"
PLANNED_TRAJECTORY = "/arm/planned_trajectory"
REFERENCE = "/arm/reference"
FEM_TORQUE = "/arm/fem/joint_torque"
FEM_FEEDFORWARD = "/arm/fem/feedforward"
DBM_FEEDFORWARD = "/arm/dbm/feedforward"
COMMAND = "/arm/command"
STATUS = "/arm/status"
#: the bridge's status also where ROS tools look for it (rqt_robot_monitor, diagnostic_aggregator);
#: the same messages as STATUS, so the recorder does not record it twice (not in TOPIC_TYPES)
DIAGNOSTICS = "/diagnostics"
CLOCK = "/clock"

# Bridge services (std_srvs/srv/Trigger).
SRV_ACTIVATE = "/arm/activate"
SRV_DEACTIVATE = "/arm/deactivate"
SRV_ESTOP = "/arm/estop"
SRV_RESET = "/arm/reset"

#: topic -> (message type as "pkg/msg/Name", QoS kind: "control" or "latched" or "clock")
TOPIC_TYPES: dict[str, tuple[str, str]] = {
    JOINT_STATES: ("sensor_msgs/msg/JointState", "control"),
    PLANNED_TRAJECTORY: ("trajectory_msgs/msg/JointTrajectory", "latched"),
    REFERENCE: ("trajectory_msgs/msg/JointTrajectory", "control"),
    FEM_TORQUE: ("sensor_msgs/msg/JointState", "control"),
    FEM_FEEDFORWARD: ("sensor_msgs/msg/JointState", "control"),
    DBM_FEEDFORWARD: ("sensor_msgs/msg/JointState", "control"),
    COMMAND: ("sensor_msgs/msg/JointState", "control"),
    STATUS: ("diagnostic_msgs/msg/DiagnosticArray", "control"),
    CLOCK: ("rosgraph_msgs/msg/Clock", "clock"),
}

#: The arm in ROS tools (REP 103 frames, arm_description.frames): the URDF (std_msgs/String,
#: reliable + transient local, published by arm_description's ``description_publisher``) and the
#: link transforms, which the recorder synthesises into the bag from /joint_states (tf2_msgs is
#: not installable here, so nothing publishes them over DDS; the Foxglove bridge serves them live).
ROBOT_DESCRIPTION = "/robot_description"
TF = "/tf"
TF_STATIC = "/tf_static"
DESCRIPTION_TOPIC_TYPES: dict[str, tuple[str, str]] = {
    ROBOT_DESCRIPTION: ("std_msgs/msg/String", "latched"),
    TF: ("tf2_msgs/msg/TFMessage", "tf"),
    TF_STATIC: ("tf2_msgs/msg/TFMessage", "tf_static"),
}

U_LIMIT = 100.0  # the normalized motor input u lies in [-100, 100]


def stamp_to_ns(sec: int, nanosec: int) -> int:
    """Integer nanoseconds of a builtin_interfaces/Time (sec, nanosec)."""
    return int(sec) * 1_000_000_000 + int(nanosec)


def ns_to_stamp(ns: int) -> tuple[int, int]:
    """(sec, nanosec) of integer nanoseconds."""
    return int(ns) // 1_000_000_000, int(ns) % 1_000_000_000
