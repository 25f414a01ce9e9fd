"""The joint servo node (``ros2 run arm_supervisor servo``): reference + measured angles -> /arm/command.

Per sample (docs/DESIGN.md section 2, the runtime protocol) it joins ``/arm/reference``,
``/joint_states`` and, with ``feedforward:=fem|dbm``, ``/arm/fem/feedforward`` or
``/arm/dbm/feedforward`` by ``header.stamp`` and publishes ``/arm/command`` stamped with that same
sample's stamp (``effort`` = u in [-100, 100]). The maths is :mod:`arm_supervisor.servo`.

It never publishes on stale, mismatched (wrong joint names or lengths) or non-finite data: such a
message is dropped with a (throttled) warning and that sample gets no command, which a lockstep
bridge answers with its watchdog. When ``/joint_states`` stop for ``joint_state_timeout`` s it
stops commanding (no sample can complete), forgets its integrators and says so once.

ROS parameters:
  feedforward (string, none|fem|dbm, default none), kp, ki (double[4], u/rad and u/(rad s)),
  sample_time (double, s, 0.04), u_limit (double, 100), joint_state_timeout (double, s, 1.0),
  reset_gap (double, s, 1.0: a gap this long between samples starts a new run: integrators reset).
  Each number must be finite and inside its range (:data:`arm_supervisor.servo.BOUNDS`, e.g.
  u_limit in (0, 100]); otherwise the node exits 2 naming the key and the range.
"""

from __future__ import annotations

import math
import sys
import time
from typing import Any

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from arm_description.interfaces import (
    COMMAND,
    DBM_FEEDFORWARD,
    FEM_FEEDFORWARD,
    JOINT_NAMES,
    JOINT_STATES,
    REFERENCE,
)
from arm_description.ros_common import (
    ParameterFailure,
    control_qos,
    declare,
    init_ros,
    joint_state,
    parameter_errors,
    time_to_ns,
)

from .servo import (
    BOUNDS,
    DEFAULT_KI,
    DEFAULT_KP,
    U_LIMIT,
    PIServo,
    ServoError,
    StampJoiner,
    gains_from_parameters,
    reorder,
    validate_feedforward,
)

FEEDFORWARD_TOPICS = {"fem": FEM_FEEDFORWARD, "dbm": DBM_FEEDFORWARD}


class ServoNode(Node):
    """Thin ROS shell around :class:`PIServo` and :class:`StampJoiner`."""

    def __init__(self, **kwargs: Any) -> None:
        """Declare parameters, validate them, create the subscriptions and the publisher."""
        super().__init__("servo", **kwargs)
        for name, default in (("feedforward", "none"), ("kp", list(DEFAULT_KP)), ("ki", list(DEFAULT_KI)),
                              ("sample_time", 0.04), ("u_limit", U_LIMIT), ("joint_state_timeout", 1.0),
                              ("reset_gap", 1.0)):
            declare(self, name, default, bound=BOUNDS.get(name))  # bounded knobs: exit 2 naming the range
        p = self.get_parameter
        self.feedforward = validate_feedforward(str(p("feedforward").value))
        gains = gains_from_parameters({"kp": _floats(p("kp")), "ki": _floats(p("ki"))}, len(JOINT_NAMES))
        self.servo = PIServo(gains, float(p("sample_time").value), float(p("u_limit").value))
        self.js_timeout = _positive("joint_state_timeout", p("joint_state_timeout").value)
        self.reset_gap_ns = int(_positive("reset_gap", p("reset_gap").value) * 1e9)
        self.joiner = StampJoiner(need_feedforward=self.feedforward != "none")
        self.last_js_wall: float | None = None
        self.last_js_stamp: int | None = None
        self.last_cmd_stamp: int | None = None
        self.stalled = False
        self.commands = 0
        qos = control_qos()
        self.pub = self.create_publisher(JointState, COMMAND, qos)
        self.create_subscription(JointTrajectory, REFERENCE, self.on_reference, qos)
        self.create_subscription(JointState, JOINT_STATES, self.on_joint_states, qos)
        if self.feedforward != "none":
            topic = FEEDFORWARD_TOPICS[self.feedforward]
            self.create_subscription(JointState, topic, self.on_feedforward, qos)
        self.create_timer(0.1, self.check_stall)
        self.get_logger().info(
            f"servo: feedforward={self.feedforward}, kp={list(gains.kp)} u/rad, ki={list(gains.ki)} "
            f"u/(rad s), u_limit=+-{self.servo.u_limit:g}, joint_state_timeout={self.js_timeout:g} s")

    # ---------------------------------------------------------------- inputs
    def _warn(self, text: str) -> None:
        self.get_logger().warning(text, throttle_duration_sec=2.0)

    def on_reference(self, msg: JointTrajectory) -> None:
        """Store the reference of one sample (exactly one point)."""
        if len(msg.points) != 1:
            self._warn(f"/arm/reference with {len(msg.points)} points ignored (expected exactly one)")
            return
        try:
            values = reorder(list(msg.joint_names), list(msg.points[0].positions), JOINT_NAMES,
                             "/arm/reference")
        except ServoError as exc:
            self._warn(f"dropping reference: {exc}")
            return
        self._add("reference", time_to_ns(msg.header.stamp), values)

    def on_joint_states(self, msg: JointState) -> None:
        """Store the measured angles of one sample."""
        stamp = time_to_ns(msg.header.stamp)
        self.last_js_wall = time.monotonic()
        if self.stalled:
            self.get_logger().info("/joint_states resumed")
            self.stalled = False
        if self.last_js_stamp is not None and stamp < self.last_js_stamp:
            self.get_logger().warning("/joint_states stamp went backwards (bridge reset): starting afresh")
            self._reset()
        self.last_js_stamp = stamp
        try:
            values = reorder(list(msg.name), list(msg.position), JOINT_NAMES, "/joint_states")
        except ServoError as exc:
            self._warn(f"dropping joint state: {exc}")
            return
        self._add("state", stamp, values)

    def on_feedforward(self, msg: JointState) -> None:
        """Store the chosen model's feedforward of one sample."""
        try:
            values = reorder(list(msg.name), list(msg.effort), JOINT_NAMES, "feedforward")
        except ServoError as exc:
            self._warn(f"dropping feedforward: {exc}")
            return
        self._add("feedforward", time_to_ns(msg.header.stamp), values)

    # ---------------------------------------------------------------- output
    def _add(self, stream: str, stamp: int, values: tuple[float, ...]) -> None:
        joined = self.joiner.add(stream, stamp, values)
        if joined is None:
            return
        dt = None
        if self.last_cmd_stamp is not None:
            gap = joined.stamp_ns - self.last_cmd_stamp
            if gap > self.reset_gap_ns:
                self.servo.reset()
            else:
                dt = gap * 1e-9
        try:
            u = self.servo.step(joined.reference, joined.measured, joined.feedforward, dt=dt)
        except ServoError as exc:  # cannot happen after reorder's checks; never command on it
            self._warn(f"no command for sample {joined.stamp_ns}: {exc}")
            return
        if not all(math.isfinite(float(v)) for v in u):
            self._warn(f"no command for sample {joined.stamp_ns}: non-finite output")
            return
        self.last_cmd_stamp = joined.stamp_ns
        self.pub.publish(joint_state(JOINT_NAMES, joined.stamp_ns, effort=[float(v) for v in u]))
        self.commands += 1

    def _reset(self) -> None:
        self.joiner.reset()
        self.servo.reset()
        self.last_cmd_stamp = None

    def check_stall(self) -> None:
        """Stop commanding (forget everything) when /joint_states stop."""
        if self.last_js_wall is None or self.stalled:
            return
        if time.monotonic() - self.last_js_wall > self.js_timeout:
            self.stalled = True
            self._reset()
            self.get_logger().warning(
                f"/joint_states stopped for more than {self.js_timeout:g} s: not commanding "
                f"({self.commands} commands so far)")


def _floats(param: Parameter) -> list[float]:
    value = param.value
    if not isinstance(value, (list, tuple)) and not hasattr(value, "__len__"):
        raise ServoError(f"{param.name}: expected a list of numbers, got {value!r}")
    return [float(v) for v in value]


def _positive(name: str, value: Any) -> float:
    v = float(value)
    if not math.isfinite(v) or v <= 0.0:
        raise ServoError(f"{name}: must be > 0, got {value!r}")
    return v


def main(args: list[str] | None = None) -> None:
    """Run the servo until SIGINT/SIGTERM."""
    try:
        init_ros(args, "servo")
    except ParameterFailure as exc:
        sys.exit(exc.report())
    node: ServoNode | None = None
    code = 0
    try:
        with parameter_errors("servo"):
            node = ServoNode()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ParameterFailure as exc:
        code = exc.report()
    except (ServoError, ValueError, TypeError) as exc:
        print(f"error: servo: {exc}", file=sys.stderr)
        code = 2
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    if code:
        sys.exit(code)


if __name__ == "__main__":
    main()
