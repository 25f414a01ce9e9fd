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
from typing import Any

from rclpy.node import Node

from .cli_help import print_help
from .interfaces import ROBOT_DESCRIPTION
from .ros_common import ParameterFailure, declare, latched_qos, run_node
from .urdf import robot_description

#: the node's parameters and their defaults: declared from here and printed by ``--help``
PARAMETERS: dict[str, Any] = {"urdf_file": ""}


class DescriptionPublisher(Node):  # type: ignore[misc]
    """Publish the URDF once, transient local."""

    def __init__(self) -> None:
        super().__init__("description_publisher")
        path = str(declare(self, "urdf_file", PARAMETERS["urdf_file"]))
        try:
            self.text, self.source = robot_description(path or None)
        except ValueError as exc:
            raise ParameterFailure("description_publisher", f"parameter {exc}") from None
        from std_msgs.msg import String

        self.pub = self.create_publisher(String, ROBOT_DESCRIPTION, latched_qos())
        self.pub.publish(String(data=self.text))
        self.get_logger().info(f"published {ROBOT_DESCRIPTION} ({len(self.text)} bytes, {self.source})")


def main(args: list[str] | None = None) -> int:
    """Run the node until SIGINT/SIGTERM (:func:`.ros_common.run_node`); exit status 2 on a bad parameter."""
    return run_node("description_publisher", args, lambda _stop: DescriptionPublisher(),
                    help=lambda: print_help("description_publisher", __doc__, parameters=PARAMETERS,
                                            notes={"urdf_file": "'': the installed URDF"}))


if __name__ == "__main__":
    sys.exit(main())
