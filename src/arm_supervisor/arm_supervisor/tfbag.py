"""``/tf`` and ``/tf_static`` synthesised into the bag from ``/joint_states`` (REP 103 frames).

tf2_msgs is on no package registry here, so no node can publish tf2_msgs/msg/TFMessage over DDS.
What robot_state_publisher would publish is a pure function of the measured joint angles, so the
recorder computes it as it records: for every ``/joint_states`` message one ``/tf`` message with
the four revolute joints' transforms (:func:`arm_description.frames.link_transforms`, the chain
of eq. (1)), stamped with the joint state's header stamp and written with its log and publish
times; before the first of them, one ``/tf_static`` message with the fixed joints
(``base_link -> paper_world``, ``wrist_link -> payload``, ``payload -> tool0``).

The MCAP schema is what rosbag2 writes for tf2_msgs/msg/TFMessage: the .msg text of tf2_msgs
(shipped in this package, ``TFMESSAGE_MSG``: tf2_msgs/msg/TFMessage.msg of ros2/geometry2,
jazzy, BSD licence), then each dependency from the installed geometry_msgs/std_msgs/
builtin_interfaces .msg files after the 80-``=`` separator, as :func:`arm_supervisor.bag.msgdefs.
message_definition` does for installed types. The channel's QoS metadata are what rosbag2 records
for tf2_ros' broadcasters as the graph reports them (history unknown, depth 0, reliable;
volatile for /tf, transient local for /tf_static; infinite durations; liveliness automatic).
Messages are serialised with the rosbags type store (jazzy). This module knows nothing of ROS.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from arm_description.frames import Transform, link_transforms, static_transforms
from arm_description.interfaces import JOINT_STATES, TF, TF_STATIC, resolve
from arm_description.params import ArmParams, load_arm

from .bag.errors import BagError
from .bag.msgdefs import SEPARATOR, interface_file, jazzy_typestore, msg_dependencies, split_type
from .bag.qos import QosProfile

TFMESSAGE = "tf2_msgs/msg/TFMessage"
#: tf2_msgs/msg/TFMessage.msg, byte for byte (ros2/geometry2, jazzy branch).
TFMESSAGE_MSG = "geometry_msgs/TransformStamped[] transforms\n"
#: RIHS01 type hash of tf2_msgs/msg/TFMessage in jazzy (the rosbags type store computes the same).
TFMESSAGE_HASH = "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087"

_INFINITE = (9223372036, 854775807)


def _offered(durability: str) -> QosProfile:
    return QosProfile(history="unknown", depth=0, reliability="reliable", durability=durability,
                      deadline=_INFINITE, lifespan=_INFINITE, liveliness="automatic",
                      liveliness_lease_duration=_INFINITE)


TF_QOS = _offered("volatile")
TF_STATIC_QOS = _offered("transient_local")


def tfmessage_definition() -> tuple[str, str]:
    """Return ``("ros2msg", text)``: rosbag2's concatenated schema of tf2_msgs/msg/TFMessage.

    Raises :class:`arm_supervisor.bag.errors.BagError` when geometry_msgs' .msg files are not installed.
    """
    seen: set[str] = set()

    def rec(text: str, pkg: str, depth: int) -> str:
        if depth <= 0:
            raise BagError(f"{TFMESSAGE}: message definitions nest too deep")
        result = text
        for dep in msg_dependencies(text, pkg):
            if dep in seen:
                continue
            seen.add(dep)
            dpkg, ns, name = split_type(dep)
            path = interface_file(dpkg, ns, name, ".msg")
            if path is None:
                raise BagError(f"{TFMESSAGE}: the definition of {dep} is not installed")
            body = rec(path.read_text(encoding="utf-8"), dpkg, depth - 1)
            result += "\n" + SEPARATOR + f"MSG: {dep}\n" + body
        return result

    return "ros2msg", rec(TFMESSAGE_MSG, "tf2_msgs", 50)


def serialize_tfmessage(transforms: Sequence[Transform], stamp: tuple[int, int]) -> bytes:
    """CDR bytes of a tf2_msgs/msg/TFMessage holding ``transforms`` stamped ``(sec, nanosec)``."""
    ts = jazzy_typestore()
    t = ts.types
    Time = t["builtin_interfaces/msg/Time"]
    Header = t["std_msgs/msg/Header"]
    out = []
    for tr in transforms:
        out.append(t["geometry_msgs/msg/TransformStamped"](
            header=Header(stamp=Time(sec=int(stamp[0]), nanosec=int(stamp[1])), frame_id=tr.parent),
            child_frame_id=tr.child,
            transform=t["geometry_msgs/msg/Transform"](
                translation=t["geometry_msgs/msg/Vector3"](*(float(v) for v in tr.translation)),
                rotation=t["geometry_msgs/msg/Quaternion"](*(float(v) for v in tr.rotation)))))
    return bytes(ts.serialize_cdr(t[TFMESSAGE](transforms=out), TFMESSAGE))


def transforms_of_joint_state(msg: Any, arm: ArmParams) -> list[Transform]:
    """Return the /tf transforms of a decoded sensor_msgs/JointState (``ValueError`` if unusable)."""
    names = [str(n) for n in msg.name]
    pos = list(msg.position)
    if len(pos) != len(names):
        raise ValueError(f"{len(pos)} positions for {len(names)} names")
    return link_transforms(pos, arm, names)


class TfSynthesizer:
    """Write /tf (and once /tf_static) into a :class:`~arm_supervisor.bag.writer.BagWriter` per joint state.

    Call :meth:`on_message` with every message the recorder writes; it acts on ``/joint_states``
    only. A joint state it cannot use (missing joint, length mismatch, non-finite angle,
    undecodable bytes) gets no /tf message and is counted in ``skipped`` (``last_problem`` says why);
    the joint state itself is recorded regardless.
    """

    def __init__(self, writer: Any, arm: ArmParams | None = None, source_topic: str = JOINT_STATES,
                 namespace: str = "/") -> None:
        """Write to ``writer``; the topics (``source_topic``, tf, tf_static) resolved in ``namespace``."""
        self.writer = writer
        self.arm = arm if arm is not None else load_arm()
        self.source_topic = resolve(source_topic, namespace)
        self.tf_topic, self.tf_static_topic = resolve(TF, namespace), resolve(TF_STATIC, namespace)
        self.written = 0
        self.skipped = 0
        self.last_problem = ""
        self._static_done = False
        self._msgdef: tuple[str, str] | None = None

    def _add(self, topic: str, qos: QosProfile) -> None:
        if self._msgdef is None:
            self._msgdef = tfmessage_definition()
        self.writer.add_topic(topic, TFMESSAGE, offered_qos_profiles=[qos],
                              type_description_hash=TFMESSAGE_HASH, msgdef=self._msgdef)

    def on_message(self, topic: str, log_time: int, data: bytes, publish_time: int | None = None) -> bool:
        """Synthesise the transforms of one recorded message; True when a /tf message was written."""
        if topic != self.source_topic:
            return False
        try:
            msg = jazzy_typestore().deserialize_cdr(bytes(data), "sensor_msgs/msg/JointState")
            transforms = transforms_of_joint_state(msg, self.arm)
        except Exception as exc:  # bad bytes or bad content: record the joint state, no /tf
            self.skipped += 1
            self.last_problem = f"{type(exc).__name__}: {exc}"
            return False
        stamp = (int(msg.header.stamp.sec), int(msg.header.stamp.nanosec))
        if not self._static_done:
            self._add(self.tf_static_topic, TF_STATIC_QOS)
            self.writer.write(self.tf_static_topic, log_time,
                              serialize_tfmessage(static_transforms(self.arm), stamp), publish_time)
            self._add(self.tf_topic, TF_QOS)
            self._static_done = True
        self.writer.write(self.tf_topic, log_time, serialize_tfmessage(transforms, stamp), publish_time)
        self.written += 1
        return True
