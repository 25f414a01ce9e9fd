"""Message definitions as rosbag2's MCAP plugin writes them."""

from __future__ import annotations

import sys
from pathlib import Path

from rosbags.typesys import get_types_from_msg

from arm_supervisor.bag.msgdefs import message_definition


def test_schema_text_is_rosbag2_concatenation() -> None:
    enc, text = message_definition("trajectory_msgs/msg/JointTrajectory")
    assert enc == "ros2msg"
    sep = "\n" + "=" * 80 + "\n"
    parts = text.split(sep)
    assert [p.split("\n", 1)[0] for p in parts[1:]] == [
        "MSG: std_msgs/Header", "MSG: builtin_interfaces/Time", "MSG: trajectory_msgs/JointTrajectoryPoint",
        "MSG: builtin_interfaces/Duration"]
    share = Path(sys.prefix) / "share" / "trajectory_msgs" / "msg" / "JointTrajectory.msg"
    if share.is_file():  # the installed .msg text, comments and all, comes first
        assert parts[0] == share.read_text()
    types = get_types_from_msg(text, "trajectory_msgs/msg/JointTrajectory")
    assert "trajectory_msgs/msg/JointTrajectoryPoint" in types
    # DiagnosticStatus' dependency comes depth-first, before std_msgs/Header
    _, diag = message_definition("diagnostic_msgs/msg/DiagnosticArray")
    heads = [p.split("\n", 1)[0] for p in diag.split(sep)[1:]]
    assert heads == ["MSG: diagnostic_msgs/DiagnosticStatus", "MSG: diagnostic_msgs/KeyValue",
                     "MSG: std_msgs/Header", "MSG: builtin_interfaces/Time"]
