"""The live view: the running graph served over the Foxglove WebSocket protocol (foxglove-sdk).

:class:`LiveView` owns a ``foxglove.start_server`` WebSocket server (bound to loopback; the
Foxglove app connects to ``ws://localhost:PORT``) and these channels:

* every armlab topic it is fed (``/joint_states``, ``/arm/reference``, ``/arm/command`` = the
  applied input, ``/arm/fem/feedforward`` and ``/arm/dbm/feedforward`` = the predicted inputs,
  ``/arm/status``, ``/arm/planned_trajectory``, ``/arm/fem/joint_torque``, ``/robot_description``)
  as the CDR bytes received from ROS, with the ``ros2msg`` schema rosbag2 would store
  (:func:`arm_supervisor.bag.msgdefs.message_definition`), so the app decodes them as it decodes a bag;
* ``/tf`` as ``foxglove.FrameTransforms``: for every joint state, the transforms of every link
  (the four joints from the measured angles, eq. (1), and the fixed ones; REP 103 frames,
  :mod:`arm_description.frames`) -- computed from the joint states exactly like the bag's /tf
  (:mod:`arm_supervisor.tfbag`), since tf2_msgs cannot be published over DDS here;
* the URDF as an asset: ``package://arm_description/urdf/armlab_arm.urdf`` (any file of an
  installed package's share directory under ``package://<pkg>/<path>``), and
  ``/robot_description`` as a channel (re-sent every second, since the protocol has no latching).

The server also broadcasts the joint states' stamp as its time (``Capability.Time``), so in
lockstep the app's clock is the simulated time the stamps are in. This module imports no ROS.
"""

from __future__ import annotations

import ipaddress
import os
import threading
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from arm_description.frames import Transform, static_transforms
from arm_description.interfaces import JOINT_STATES, ROBOT_DESCRIPTION, TF, resolve
from arm_description.params import ArmParams, load_arm

from .bag.msgdefs import jazzy_typestore, message_definition
from .tfbag import transforms_of_joint_state

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8765
DESCRIPTION_RESEND = 1.0  # s between re-sends of /robot_description


class LiveViewError(RuntimeError):
    """The live view cannot start (bad host, port in use, foxglove-sdk missing); says why."""


def check_host(host: str) -> str:
    """Return ``host`` if it is a loopback address or ``localhost``, else raise LiveViewError."""
    if host == "localhost":
        return host
    try:
        addr = ipaddress.ip_address(host)
    except ValueError:
        raise LiveViewError(f"host {host!r}: not an IP address (use 127.0.0.1)") from None
    if not addr.is_loopback:
        raise LiveViewError(f"host {host!r}: the live view serves loopback only (127.0.0.0/8, ::1)")
    return host


def check_port(port: int) -> int:
    """Return ``port`` if it lies in 0..65535 (0: any free port), else raise LiveViewError."""
    if not 0 <= int(port) <= 65535:
        raise LiveViewError(f"port {port}: must lie in 0..65535")
    return int(port)


def package_asset(uri: str, env: Mapping[str, str] | None = None) -> bytes | None:
    """Bytes of ``package://<pkg>/<path>`` from the first ament prefix with ``share/<pkg>``, else None."""
    if not uri.startswith("package://"):
        return None
    pkg, _, rel = uri[len("package://"):].partition("/")
    if not pkg or not rel or ".." in Path(rel).parts:
        return None
    env = os.environ if env is None else env
    for prefix in env.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        share = Path(prefix) / "share" / pkg if prefix else None
        if share is not None and share.is_dir():
            cand = share / rel
            return cand.read_bytes() if cand.is_file() else None
    return None


def _fg_transform(tr: Transform, stamp: tuple[int, int]) -> Any:
    import foxglove.messages as fm

    return fm.FrameTransform(
        timestamp=fm.Timestamp(int(stamp[0]), int(stamp[1])), parent_frame_id=tr.parent,
        child_frame_id=tr.child, translation=fm.Vector3(x=tr.translation[0], y=tr.translation[1],
                                                        z=tr.translation[2]),
        rotation=fm.Quaternion(x=tr.rotation[0], y=tr.rotation[1], z=tr.rotation[2], w=tr.rotation[3]))


class LiveView:
    """A Foxglove WebSocket server fed with armlab's raw messages (see the module docstring)."""

    def __init__(self, topics: Mapping[str, str], *, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT,
                 arm: ArmParams | None = None, name: str = "armlab", namespace: str = "/") -> None:
        try:
            import foxglove
            import foxglove.channels as fc
            from foxglove.websocket import Capability
        except ImportError as exc:
            raise LiveViewError(f"foxglove-sdk is not installed ({exc}); pip install foxglove-sdk") from None
        self.arm = arm if arm is not None else load_arm()
        self.ctx = foxglove.Context()
        self.channels: dict[str, Any] = {}
        for topic, msgtype in topics.items():
            encoding, text = message_definition(msgtype)
            schema = foxglove.Schema(name=msgtype, encoding=encoding, data=text.encode("utf-8"))
            self.channels[topic] = foxglove.Channel(topic, schema=schema, message_encoding="cdr",
                                                    context=self.ctx)
        # the arm's own names: /joint_states, or /arm1/joint_states under a namespace
        self.description_topic = resolve(ROBOT_DESCRIPTION, namespace)
        self.joint_states_topic = resolve(JOINT_STATES, namespace)
        self.tf = fc.FrameTransformsChannel(resolve(TF, namespace), context=self.ctx)
        self._static = static_transforms(self.arm)
        self._description: bytes | None = None
        self._last_description = 0.0
        self._lock = threading.Lock()
        self.joint_states = 0
        self.tf_messages = 0
        self.skipped = 0
        try:
            self.server = foxglove.start_server(
                name=name, host=check_host(host), port=check_port(port), context=self.ctx,
                capabilities=[Capability.Time], asset_handler=package_asset)
        except LiveViewError:
            raise
        except Exception as exc:  # the SDK raises its own error for a port in use
            raise LiveViewError(f"cannot serve on {host}:{port}: {exc}") from None

    @property
    def port(self) -> int:
        """Return the port the server listens on."""
        return int(self.server.port)

    def url(self) -> str:
        """``ws://localhost:PORT``, what to open in the Foxglove app."""
        return f"ws://localhost:{self.port}"

    def feed(self, topic: str, data: bytes, log_time: int | None = None) -> None:
        """Forward one raw (CDR) message of ``topic``; a joint state also yields a /tf message."""
        log_time = time.time_ns() if log_time is None else int(log_time)
        with self._lock:
            ch = self.channels.get(topic)
            if ch is not None:
                ch.log(bytes(data), log_time=log_time)
            if topic == self.description_topic:
                self._description = bytes(data)
                self._last_description = time.monotonic()
            elif topic == self.joint_states_topic:
                self._joint_state(data, log_time)
            self._resend_description(log_time)

    def _joint_state(self, data: bytes, log_time: int) -> None:
        import foxglove.messages as fm

        self.joint_states += 1
        try:
            msg = jazzy_typestore().deserialize_cdr(bytes(data), "sensor_msgs/msg/JointState")
            moving = transforms_of_joint_state(msg, self.arm)
        except Exception:  # a joint state without the four joints: forwarded, no transforms
            self.skipped += 1
            return
        stamp = (int(msg.header.stamp.sec), int(msg.header.stamp.nanosec))
        transforms = [_fg_transform(t, stamp) for t in [*self._static, *moving]]
        self.tf.log(fm.FrameTransforms(transforms=transforms), log_time=log_time)
        self.tf_messages += 1
        self.server.broadcast_time(stamp[0] * 1_000_000_000 + stamp[1])

    def _resend_description(self, log_time: int) -> None:
        ch = self.channels.get(self.description_topic)
        if ch is None or self._description is None:
            return
        now = time.monotonic()
        if now - self._last_description >= DESCRIPTION_RESEND:
            ch.log(self._description, log_time=log_time)
            self._last_description = now

    def tick(self) -> None:
        """Re-send /robot_description when due (call periodically when no messages flow)."""
        with self._lock:
            self._resend_description(time.time_ns())

    def close(self) -> None:
        """Stop the server."""
        self.server.stop()


def view_topics(topic_types: Mapping[str, tuple[str, str]], extra: Sequence[tuple[str, str]] = (),
                namespace: str = "/") -> dict[str, str]:
    """Topic -> message type of what the live view forwards: all of ``topic_types`` but /clock.

    Names resolved in ``namespace`` (``/joint_states``, or ``/arm1/joint_states``).
    """
    out = {resolve(t, namespace): ty for t, (ty, kind) in topic_types.items() if kind != "clock"}
    out.update({resolve(t, namespace): ty for t, ty in extra})
    return out
