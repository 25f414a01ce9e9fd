"""``topic`` tool: the message -> YAML converter, field selection, and list/echo against a live graph."""

from __future__ import annotations

import time
from typing import Any

import pytest
import yaml
from rostest_util import Lines, Spinner, wait_until

from arm_supervisor.topic_cli import TopicError, message_to_yaml, select_field


def test_yaml_layout_like_ros2_topic_echo() -> None:
    from sensor_msgs.msg import JointState

    m = JointState()
    m.header.stamp.sec, m.header.stamp.nanosec = 12, 40000000
    m.name = ["slew", "shoulder"]
    m.position = [0.5, -1.25]
    assert message_to_yaml(m) == (
        "header:\n  stamp:\n    sec: 12\n    nanosec: 40000000\n  frame_id: ''\n"
        "name:\n- slew\n- shoulder\nposition:\n- 0.5\n- -1.25\nvelocity: []\neffort: []\n")


def test_nested_sequences_bytes_and_truncation() -> None:
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    d = DiagnosticArray(status=[DiagnosticStatus(level=b"\x02", name="bridge",
                                                 values=[KeyValue(key="state", value="estop")])])
    doc = yaml.safe_load(message_to_yaml(d))
    assert doc["status"][0]["level"] == "\x02"
    assert doc["status"][0]["values"] == [{"key": "state", "value": "estop"}]
    t = JointTrajectory(points=[JointTrajectoryPoint(positions=[float(i) for i in range(200)])])
    doc = yaml.safe_load(message_to_yaml(t))
    pos = doc["points"][0]["positions"]
    assert len(pos) == 129 and pos[-1] == "..." and pos[127] == 127.0
    doc = yaml.safe_load(message_to_yaml(t, truncate=None))
    assert len(doc["points"][0]["positions"]) == 200
    assert doc["points"][0]["time_from_start"] == {"sec": 0, "nanosec": 0}
    doc = yaml.safe_load(message_to_yaml(t.points[0], no_arr=True))
    assert doc["positions"] == "<sequence type: double, length: 200>"  # ros2cli: the IDL type name


def test_select_field() -> None:
    from sensor_msgs.msg import JointState

    m = JointState(name=["a", "b"], position=[1.0, 2.0])
    m.header.stamp.sec = 7
    assert select_field(m, "header.stamp.sec") == 7
    assert select_field(m, "position.1") == 2.0
    assert message_to_yaml(select_field(m, "header.stamp.sec")) == "7\n"
    with pytest.raises(TopicError, match="no field 'stampp'"):
        select_field(m, "header.stampp")
    with pytest.raises(TopicError, match="not an index"):
        select_field(m, "position.5")
    from diagnostic_msgs.msg import DiagnosticArray

    from arm_supervisor.topic_cli import check_field_path

    check_field_path(DiagnosticArray(), "status.0.message")  # empty default sequence: index not checked
    with pytest.raises(TopicError, match="has no field 'stat'"):
        check_field_path(DiagnosticArray(), "stat")
    with pytest.raises(TopicError, match="'x' is not an index"):
        check_field_path(DiagnosticArray(), "status.x")


def _chatter(ctx: Any, topic: str) -> tuple[Any, Any]:
    import rclpy
    from std_msgs.msg import String

    node = rclpy.create_node("topic_test_pub", context=ctx)
    pub = node.create_publisher(String, topic, 10)
    return node, pub


@pytest.mark.ros
def test_list_sees_a_publisher(ros_process: Any, ros2_exe: Any, rclpy_context: Any) -> None:
    node, _pub = _chatter(rclpy_context, "/armlab_topic_list_test")
    spin = Spinner(node, rclpy_context)
    try:
        proc = ros_process([ros2_exe("arm_supervisor", "topic"), "list", "-t", "--spin-time", "4"])
        out, _ = proc.communicate(timeout=30)
    finally:
        spin.stop()
    assert proc.returncode == 0, out
    assert "/armlab_topic_list_test [std_msgs/msg/String]" in out.splitlines()


@pytest.mark.ros
def test_echo_resolves_type_and_prints_yaml(ros_process: Any, ros2_exe: Any, rclpy_context: Any) -> None:
    from std_msgs.msg import String

    node, pub = _chatter(rclpy_context, "/armlab_echo_test")
    spin = Spinner(node, rclpy_context)
    topic = ros2_exe("arm_supervisor", "topic")
    try:
        full = ros_process([topic, "echo", "/armlab_echo_test", "--count", "3"])
        field = ros_process([topic, "echo", "/armlab_echo_test", "std_msgs/msg/String", "--once",
                             "--field", "data"])
        lf, lfield = Lines(full), Lines(field)
        k = 0
        end = time.monotonic() + 30
        while (full.poll() is None or field.poll() is None) and time.monotonic() < end:
            pub.publish(String(data=f"hello {k}"))
            k += 1
            time.sleep(0.05)
        assert full.wait(timeout=5) == 0 and field.wait(timeout=5) == 0
    finally:
        spin.stop()
    text = "\n".join(x for x in lf.text().splitlines() if not x.startswith("WARNING:"))
    docs = [d for d in text.split("---") if d.strip()]
    assert len(docs) == 3
    values = [yaml.safe_load(d)["data"] for d in docs]
    ints = [int(v.split()[1]) for v in values]
    assert ints == sorted(ints) and all(v.startswith("hello ") for v in values)
    assert lf.text().rstrip().endswith("---")
    out = [x for x in lfield.text().splitlines() if x]
    assert out[-1] == "---" and out[-2].startswith("hello ")


@pytest.mark.ros
def test_echo_bad_field_is_a_usage_error(ros_process: Any, ros2_exe: Any) -> None:
    proc = ros_process([ros2_exe("arm_supervisor", "topic"), "echo", "/nothing", "std_msgs/msg/String",
                        "--field", "dta"])
    out, _ = proc.communicate(timeout=30)
    assert proc.returncode == 2
    assert "error: --field dta: String has no field 'dta'" in out and "Traceback" not in out
    proc = ros_process([ros2_exe("arm_supervisor", "topic"), "echo", "/nothing", "nope_msgs/msg/X"])
    out, _ = proc.communicate(timeout=30)
    assert proc.returncode == 2 and "not installed" in out
    assert wait_until(lambda: True, 0)


def test_fixed_size_arrays_become_lists() -> None:
    from sensor_msgs.msg import Imu

    m = Imu()
    m.orientation_covariance[4] = 2.5
    doc = yaml.safe_load(message_to_yaml(m))
    assert doc["orientation_covariance"] == [0.0] * 4 + [2.5] + [0.0] * 4
    assert doc["orientation"] == {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}
