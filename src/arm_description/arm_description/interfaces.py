"""Names of armlab's ROS interfaces (docs/DESIGN.md section 2), without importing ROS.

One place for topic and service names, the joint order and the stamp arithmetic; the QoS
profiles themselves are built by :mod:`arm_description.ros_common`, which does import rclpy.

Names follow the ROS convention: topics and services are *relative* (``joint_states``,
``arm/reference``, ``arm/activate``), so a node started with ``--ros-args -r __ns:=/arm1`` uses
``/arm1/joint_states``; in the default namespace ``/`` every name resolves to exactly what armlab
always used (``/joint_states``, ``/arm/reference``). ``tf``, ``tf_static`` and
``robot_description`` are relative too (as robot_state_publisher and Nav2's multi-robot launch
do). Two names stay global: ``/clock`` (a graph with a namespace remaps it to ``/NS/clock``, so two
simulations in one domain keep their own clocks: ``arm_supervisor.graph``) and ``/diagnostics``
(the aggregator's convention; the status names say which arm). :func:`resolve` is the resolution
(without remapping) for code that has no node, e.g. the bag readers; :func:`bag_namespace` finds a
recorded arm's namespace from a bag's topic names.
"""

from __future__ import annotations

import re
from collections.abc import Iterable

JOINT_NAMES: tuple[str, ...] = ("slew", "shoulder", "elbow", "wrist")

JOINT_STATES = "joint_states"
PLANNED_TRAJECTORY = "arm/planned_trajectory"
REFERENCE = "arm/reference"
FEM_TORQUE = "arm/fem/joint_torque"
FEM_FEEDFORWARD = "arm/fem/feedforward"
DBM_FEEDFORWARD = "arm/dbm/feedforward"
#: the model nodes by their short name (``move``'s ``models``, a summary's ``models``) -> their output
MODEL_TOPICS: dict[str, str] = {"fem": FEM_FEEDFORWARD, "dbm": DBM_FEEDFORWARD}
COMMAND = "arm/command"
STATUS = "arm/status"
#: the bridge's status also where ROS tools look for it (rqt_robot_monitor, diagnostic_aggregator);
#: the same messages as STATUS, so the recorder does not record it twice (not in TOPIC_TYPES)
DIAGNOSTICS = "/diagnostics"
#: global: in a namespace the graph remaps it to /NS/clock (:func:`clock_topic`)
CLOCK = "/clock"
#: the recorder's report of its subscriptions (diagnostic_msgs/DiagnosticArray, latched): one key per
#: topic it records, the value the number of publishers its subscription has matched. ``move`` and
#: ``identify`` wait until the recorder has matched every publisher they depend on (discovery is
#: pairwise: that they see the recorder's subscription does not mean the recorder sees the
#: publisher, and a lockstep run is over in a second). Not recorded itself (not in TOPIC_TYPES).
RECORDER_STATUS = "recorder/status"

# Bridge services (std_srvs/srv/Trigger).
SRV_ACTIVATE = "arm/activate"
SRV_DEACTIVATE = "arm/deactivate"
SRV_ESTOP = "arm/estop"
SRV_RESET = "arm/reset"

#: A lockstep bridge's answer to SRV_ACTIVATE ends with this: the stamp of the first sample a
#: stream may begin with (every later sample waits for its values; earlier ones are stepped
#: neutral, without waiting). A client whose newest /joint_states is stale (a backlog on a loaded
#: machine) starts from it instead of from a sample the bridge has already stepped.
ACTIVATED_FROM = "; streams from stamp {stamp} ns"
_ACTIVATED_FROM_RE = re.compile(r"; streams from stamp (\d+) ns$")


def activated_from(message: str) -> int | None:
    """Return the stamp an activation answer names (:data:`ACTIVATED_FROM`), None if it names none."""
    m = _ACTIVATED_FROM_RE.search(message)
    return int(m.group(1)) if m else None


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
ROBOT_DESCRIPTION = "robot_description"
TF = "tf"
TF_STATIC = "tf_static"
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


#: a ROS namespace as ``graph --namespace`` takes it: one or more name tokens (a letter or ``_``
#: first, then letters, digits, ``_``), separated by single ``/``; an optional leading ``/``
_NAMESPACE_RE = re.compile(r"/?[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*")


class InterfaceNameError(ValueError):
    """A namespace or topic name that is not a valid ROS name; the message names it."""


def normalize_namespace(namespace: str) -> str:
    """Return the absolute form of a ROS namespace (``arm1`` -> ``/arm1``; ``/`` and ``''`` -> ``/``).

    Raises :class:`InterfaceNameError` for a name rcl would refuse (empty token, ``//``, a trailing
    ``/``, a token starting with a digit, characters other than letters, digits, ``_``, a ``~`` or
    substitution).
    """
    if namespace in ("", "/"):
        return "/"
    if not _NAMESPACE_RE.fullmatch(namespace) or "__" in namespace:
        raise InterfaceNameError(f"{namespace!r} is not a ROS namespace: tokens of letters, digits and "
                                 "'_' (not starting with a digit, no '__') separated by single '/', "
                                 "e.g. arm1 or lab/arm1")
    return namespace if namespace.startswith("/") else "/" + namespace


def resolve(name: str, namespace: str = "/") -> str:
    """Resolve a topic or service name in ``namespace`` as rcl does (absolute names stay; no remaps).

    ``resolve("joint_states", "/arm1") == "/arm1/joint_states"``; ``resolve("/clock", "/arm1") ==
    "/clock"``; in the default namespace ``resolve(JOINT_STATES) == "/joint_states"``.
    """
    if name.startswith("/"):
        return name
    ns = normalize_namespace(namespace)
    return ("" if ns == "/" else ns) + "/" + name


def clock_topic(namespace: str = "/") -> str:
    """Return the simulated clock of an arm in ``namespace``: ``/clock``, or ``/NS/clock`` in a namespace."""
    ns = normalize_namespace(namespace)
    return CLOCK if ns == "/" else ns + CLOCK


def topic_types(namespace: str = "/") -> dict[str, tuple[str, str]]:
    """:data:`TOPIC_TYPES` with every name resolved in ``namespace`` (the clock: :func:`clock_topic`)."""
    return {(clock_topic(namespace) if t == CLOCK else resolve(t, namespace)): v
            for t, v in TOPIC_TYPES.items()}


def topic_kind(topic: str) -> str:
    """Return the QoS kind of one of armlab's topics, given relative or resolved in any namespace.

    ``topic_kind("/arm1/joint_states") == "control"``, ``topic_kind("/arm1/clock") == "clock"``;
    raises ``KeyError`` naming the topic for a name armlab does not publish.
    """
    table = {**TOPIC_TYPES, **DESCRIPTION_TOPIC_TYPES}
    if topic in table:
        return table[topic][1]
    for rel, (_, kind) in table.items():
        if topic.endswith("/" + rel.lstrip("/")):
            return kind
    raise KeyError(f"{topic!r} is not one of armlab's topics")


def bag_namespace(topics: Iterable[str]) -> str:
    """Return the namespace of the arm whose topics a bag holds (``/`` for armlab's classic bags).

    Found from where ``joint_states`` (else ``arm/reference``, else any other relative name of
    :data:`TOPIC_TYPES`) lies: ``/arm1/joint_states`` -> ``/arm1``. ``/`` when none is there.
    Raises :class:`InterfaceNameError` when the bag holds the topics of several arms (two namespaces).
    """
    names = set(topics)
    for rel in (JOINT_STATES, REFERENCE, *(t for t in TOPIC_TYPES if not t.startswith("/"))):
        found = sorted(n[: -len(rel) - 1] or "/" for n in names if n == "/" + rel or n.endswith("/" + rel))
        if len(found) > 1:
            raise InterfaceNameError(f"the bag holds {rel} of several arms ({', '.join(found)}); "
                                     "armlab reads one arm per bag")
        if found:
            return found[0]
    return "/"


def status_name(namespace: str = "/") -> str:
    """Return the bridge's DiagnosticStatus name: ``arm_daq_bridge``, or ``arm1/arm_daq_bridge`` in ``/arm1``.

    /diagnostics is global (the aggregator's convention), so the name says which arm a status is of.
    """
    ns = normalize_namespace(namespace)
    return "arm_daq_bridge" if ns == "/" else ns[1:] + "/arm_daq_bridge"
