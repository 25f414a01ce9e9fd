"""ROS 2 node ``fem_feedforward``: /arm/reference -> /arm/fem/joint_torque + /arm/fem/feedforward.

For every reference sample (a trajectory_msgs/JointTrajectory with exactly one point) it publishes,
stamped with the reference's ``header.stamp`` (docs/DESIGN.md §2):

* ``/arm/fem/joint_torque`` (sensor_msgs/JointState): ``effort`` = motor-side torques T_q (N m),
  ``position``/``velocity`` = the reference;
* ``/arm/fem/feedforward`` (sensor_msgs/JointState): ``effort`` = u = clip(100 V/V_s, ±100) of
  eq. (19).

A reference with a NaN/inf, wrong joint names, missing velocities/accelerations or not exactly
one point is rejected: a warning names the reason and nothing is published for it. Saturated u is
reported (throttled warning naming the joints and voltages). The constants in use are logged at
start-up.

Parameters (``--ros-args -p name:=value`` or ``--params-file FILE``):

* ``arm_file`` (string, default '' = the shipped arm file of arm_description)
* ``payload_mass`` (double, kg; default from the arm file)
* ``supply_voltage`` (double, V_s in V; default from the arm file)
* ``torque_constant`` (string, ``printed`` | ``corrected``; default from the arm file)

A bad parameter stops the node with ``error: ...`` on stderr and exit status 2.
"""

from __future__ import annotations

import statistics
import sys
import time
from typing import Any

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from arm_description.cli_help import print_help
from arm_description.interfaces import FEM_FEEDFORWARD, FEM_TORQUE, JOINT_NAMES, REFERENCE
from arm_description.params import ParameterError, load_arm
from arm_description.ros_common import flush_publishers, qos_for, run_node

from .feedforward import FemFeedforward, ReferenceError
from .reference import parse_reference


class FemFeedforwardNode(Node):
    """The FEM feedforward node (see the module docstring)."""

    def __init__(self, **kwargs: Any) -> None:
        """Declare parameters, build the model and the topics; raises ParameterError on bad values."""
        super().__init__("fem_feedforward", **kwargs)
        dyn = ParameterDescriptor(dynamic_typing=True)  # accept 1 as well as 1.0; checked below
        arm_file = self.declare_parameter("arm_file", "", dyn).value
        if not isinstance(arm_file, str):
            raise ParameterError(f"parameter arm_file: must be a string (path), got {arm_file!r}")
        arm = load_arm(arm_file or None)
        payload = self.declare_parameter("payload_mass", arm.payload_mass, dyn).value
        volts = self.declare_parameter("supply_voltage", arm.supply_voltage, dyn).value
        choice = self.declare_parameter("torque_constant", arm.torque_constant, dyn).value
        for name, value in (("payload_mass", payload), ("supply_voltage", volts)):
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ParameterError(f"parameter {name}: must be a number, got {value!r}")
        self.ff = FemFeedforward(arm, payload_mass=float(payload), supply_voltage=float(volts),
                                 torque_constant=str(choice))
        self.pub_torque = self.create_publisher(JointState, FEM_TORQUE, qos_for(FEM_TORQUE))
        self.pub_ff = self.create_publisher(JointState, FEM_FEEDFORWARD, qos_for(FEM_FEEDFORWARD))
        self.sub = self.create_subscription(JointTrajectory, REFERENCE, self._on_reference,
                                            qos_for(REFERENCE))
        self.compute_s: list[float] = []  # parse + model + motor, per sample
        self.total_s: list[float] = []    # ... + building and publishing both messages
        self.n_out = 0
        self.n_rejected = 0
        self.n_saturated = 0
        self.get_logger().info(f"fem_feedforward: {self.ff.describe_text()}")

    def _on_reference(self, msg: JointTrajectory) -> None:
        t0 = time.perf_counter()
        try:
            th, w, al = parse_reference(msg.joint_names, msg.points)
            out = self.ff.sample(th, w, al)
            t1 = time.perf_counter()
        except ReferenceError as exc:
            self.n_rejected += 1
            st = msg.header.stamp
            self.get_logger().warning(f"rejected reference stamped {st.sec}.{st.nanosec:09d}: {exc}")
            return
        names = list(JOINT_NAMES)
        torque = JointState()
        torque.header.stamp = msg.header.stamp
        torque.name = names
        torque.position = th
        torque.velocity = w
        torque.effort = list(out.torque_q)
        ff = JointState()
        ff.header.stamp = msg.header.stamp
        ff.name = names
        ff.effort = list(out.u)
        self.pub_torque.publish(torque)
        self.pub_ff.publish(ff)
        self.compute_s.append(t1 - t0)
        self.total_s.append(time.perf_counter() - t0)
        if len(self.compute_s) > 100_000:
            del self.compute_s[:50_000]
            del self.total_s[:50_000]
        self.n_out += 1
        if any(out.saturated):
            self.n_saturated += 1
            sat = ", ".join(f"{n} {v:.2f} V" for n, v, s in zip(names, out.voltage, out.saturated) if s)
            self.get_logger().warning(
                f"u saturated at ±100 (V_s = {self.ff.motors.supply_voltage:g} V): {sat}",
                throttle_duration_sec=1.0)

    def summary(self) -> str:
        """Return the counts and per-sample times (compute; compute + publish), for the shutdown log."""
        text = f"{self.n_out} samples out, {self.n_rejected} rejected, {self.n_saturated} with saturated u"
        for label, values in (("compute", self.compute_s), ("compute+publish", self.total_s)):
            if values:
                us = sorted(1e6 * x for x in values)
                text += (f"; {label} per sample: median {statistics.median(us):.1f} µs, "
                         f"p99 {us[int(0.99 * (len(us) - 1))]:.1f} µs, max {us[-1]:.1f} µs")
        return text


def help_parameters() -> dict[str, Any]:
    """Return the node's parameters and their defaults (from the shipped arm file), for ``--help``."""
    arm = load_arm(None)
    return {"arm_file": "", "payload_mass": arm.payload_mass, "supply_voltage": arm.supply_voltage,
            "torque_constant": arm.torque_constant}


def _finish(node: FemFeedforwardNode, _executor: Any, _stop: Any, _status: int) -> None:
    """Log how many references were answered and how fast; let the subscribers take the last outputs.

    The context is still valid here. A reliable writer that is destroyed takes its unacknowledged
    samples along: a recorder a few samples behind would lose the run's last outputs.
    """
    node.get_logger().info(f"fem_feedforward: {node.summary()}")
    flush_publishers(node, 2.0)


def main(args: list[str] | None = None) -> int:
    """Run the node until SIGINT/SIGTERM; exit status 2 on a bad parameter."""
    return run_node("fem_feedforward", args, lambda _stop: FemFeedforwardNode(),
                    help=lambda: print_help("fem_feedforward", __doc__, parameters=help_parameters),
                    finish=_finish, errors={ParameterError: 2, ValueError: 2})


if __name__ == "__main__":
    sys.exit(main())
