"""The ``description_publisher`` node: the arm's URDF on ``/robot_description``.

Publishes the installed REP 103 URDF (``share/arm_description/urdf/armlab_arm.urdf``,
:mod:`arm_description.urdf`) once as std_msgs/String with reliable, transient-local QoS (depth
1, like robot_state_publisher), so late subscribers (RViz, Foxglove, the recorder) get it, then
idles until SIGINT/SIGTERM. The graph starts it; the recorder records it.

Parameters: ``urdf_file`` (string, default '': the installed file, else generated from
config/arm.yaml). Exit status 0 after SIGINT/SIGTERM, 2 for a bad parameter (unreadable file).
"""

from __future__ import annotations

import sys

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from .cli_help import print_help, wants_help
from .interfaces import ROBOT_DESCRIPTION
from .ros_common import ParameterFailure, declare, init_ros, latched_qos, parameter_errors
from .urdf import robot_description


class DescriptionPublisher(Node):  # type: ignore[misc]
    """Publish the URDF once, transient local."""

    def __init__(self) -> None:
        super().__init__("description_publisher")
        path = str(declare(self, "urdf_file", ""))
        try:
            self.text, self.source = robot_description(path or None)
        except ValueError as exc:
            raise ParameterFailure("description_publisher", f"parameter {exc}") from None
        from std_msgs.msg import String

        self.pub = self.create_publisher(String, ROBOT_DESCRIPTION, latched_qos())
        self.pub.publish(String(data=self.text))
        self.get_logger().info(f"published {ROBOT_DESCRIPTION} ({len(self.text)} bytes, {self.source})")


def main(args: list[str] | None = None) -> int:
    """Run the node until SIGINT/SIGTERM; exit status 2 on a bad parameter."""
    if wants_help(args):  # before rclpy.init: print the usage and the parameters, start nothing
        return print_help("description_publisher", __doc__, parameters={"urdf_file": ""},
                          notes={"urdf_file": "'': the installed URDF"})
    try:
        init_ros(args, "description_publisher")
    except ParameterFailure as exc:
        return exc.report()
    try:
        with parameter_errors("description_publisher"):
            node = DescriptionPublisher()
    except ParameterFailure as exc:
        rclpy.try_shutdown()
        return exc.report()
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
