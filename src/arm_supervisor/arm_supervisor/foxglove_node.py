"""``ros2 run arm_supervisor foxglove_bridge``: the live view of a running graph in the Foxglove app.

Subscribes (raw CDR) to armlab's topics and ``/robot_description`` and serves them, the arm's
frame transforms computed from ``/joint_states`` and the URDF as an asset over the Foxglove
WebSocket protocol (:class:`arm_supervisor.foxglove_view.LiveView`, the official foxglove-sdk).
``graph --foxglove`` starts it beside the other nodes. Open it in the Foxglove app with
"Open connection" -> Foxglove WebSocket -> ``ws://localhost:8765``.

Parameters: ``host`` (string, default 127.0.0.1; loopback addresses only), ``port`` (int,
default 8765; 0 = any free port). Prints ``foxglove: serving ws://localhost:PORT`` when ready.
Exit status 0 after SIGINT/SIGTERM, 2 for a bad parameter or a port that cannot be bound.
"""

from __future__ import annotations

import sys
from typing import Any

from rclpy.node import Node

from arm_description.cli_help import print_help
from arm_description.interfaces import DESCRIPTION_TOPIC_TYPES, ROBOT_DESCRIPTION, TOPIC_TYPES
from arm_description.ros_common import ParameterFailure, declare, qos_for, run_node

from .foxglove_view import DEFAULT_HOST, DEFAULT_PORT, LiveView, LiveViewError, view_topics
from .recorder_node import message_class

NODE = "foxglove_bridge"
#: the node's parameters and their defaults: declared from here and printed by ``--help``
PARAMETERS: dict[str, Any] = {"host": DEFAULT_HOST, "port": DEFAULT_PORT}


class FoxgloveBridge(Node):  # type: ignore[misc]
    """Raw subscriptions -> LiveView."""

    def __init__(self) -> None:
        super().__init__(NODE)
        host = str(declare(self, "host", PARAMETERS["host"]))
        port = int(declare(self, "port", PARAMETERS["port"]))
        desc_type = DESCRIPTION_TOPIC_TYPES[ROBOT_DESCRIPTION][0]
        ns = self.get_namespace()
        topics = view_topics(TOPIC_TYPES, [(ROBOT_DESCRIPTION, desc_type)], ns)
        try:
            self.view = LiveView(topics, host=host, port=port, namespace=ns)
        except LiveViewError as exc:
            raise ParameterFailure(NODE, str(exc)) from None
        from arm_description.ros_common import latched_qos

        self.subs = []
        for topic, msgtype in topics.items():
            qos = latched_qos() if topic == self.view.description_topic else qos_for(topic)
            self.subs.append(self.create_subscription(message_class(msgtype), topic,
                                                      self._callback(topic), qos, raw=True))
        self.create_timer(0.5, self.view.tick)
        print(f"foxglove: serving {self.view.url()}", flush=True)
        self.get_logger().info(f"serving {len(topics)} topics and /tf on {self.view.url()}")

    def _callback(self, topic: str) -> Any:
        def cb(data: bytes) -> None:
            self.view.feed(topic, data)
        return cb


def _finish(node: FoxgloveBridge, _executor: Any, _stop: Any, _status: int) -> None:
    """Close the WebSocket server (the context is still valid here)."""
    node.view.close()


def main(args: list[str] | None = None) -> int:
    """Run the bridge until SIGINT/SIGTERM (``run_node``); exit status 2 on a bad parameter."""
    notes = {"host": "loopback addresses only", "port": "0: any free port"}
    return run_node(NODE, args, lambda _stop: FoxgloveBridge(), finish=_finish,
                    help=lambda: print_help(NODE, __doc__, parameters=PARAMETERS, notes=notes))


if __name__ == "__main__":
    sys.exit(main())
