"""``bag`` tool: info/reindex exit codes, and replay -> echo round trips with byte-identical payloads."""

from __future__ import annotations

import subprocess
import time
from pathlib import Path
from typing import Any

import bag_samples as S
import pytest
import yaml
from rostest_util import Lines, Spinner, wait_until

from arm_supervisor import bag_cli


def test_info_and_reindex_exit_codes(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    S.write_bag(tmp_path / "run", {"/joint_states": 20, "/arm/reference": 20})
    assert bag_cli.main(["info", str(tmp_path / "run")]) == 0
    out = capsys.readouterr().out
    assert "Messages:          40" in out and "compression zstd" in out
    mcap = tmp_path / "run" / "run_0.mcap"
    mcap.write_bytes(mcap.read_bytes()[:-100])
    assert bag_cli.main(["info", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "truncated" in err and "reindex" in err
    assert bag_cli.main(["reindex", str(tmp_path / "run")]) == 0
    assert "repaired" in capsys.readouterr().out
    assert bag_cli.main(["info", str(tmp_path / "run")]) == 0
    assert bag_cli.main(["info", str(tmp_path / "nope")]) == 2
    assert "no such bag directory" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        bag_cli.main(["play", str(tmp_path / "run"), "--rate", "0"])
    assert exc.value.code == 2 and "must be a finite number > 0" in capsys.readouterr().err
    assert bag_cli.main(["play", str(tmp_path / "run"), "--topics", "/missing"]) == 2
    assert "topics not in" in capsys.readouterr().err


def test_installed_bag_info_has_no_traceback(tmp_path: Path, ros2_exe: Any) -> None:
    S.write_bag(tmp_path / "run", {"/clock": 3})
    (tmp_path / "run" / "metadata.yaml").write_text("rosbag2_bagfile_information: {version: 9}\n")
    res = subprocess.run([ros2_exe("arm_supervisor", "bag"), "info", str(tmp_path / "run")],
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 2 and "key 'storage_identifier' missing" in res.stderr
    assert "Traceback" not in res.stderr


def _raw_collector(node: Any, topic: str, msg_cls: Any, qos: Any) -> list[tuple[float, bytes]]:
    got: list[tuple[float, bytes]] = []
    node.create_subscription(msg_cls, topic, lambda data: got.append((time.monotonic(), data)), qos, raw=True)
    return got


@pytest.mark.ros
def test_replay_echo_round_trip(tmp_path: Path, ros_process: Any, ros2_exe: Any, rclpy_context: Any) -> None:
    """Play (installed `bag`) -> `topic echo --count N` and an in-process raw subscriber."""
    import rclpy
    from sensor_msgs.msg import JointState
    from trajectory_msgs.msg import JointTrajectory

    from arm_description.ros_common import qos_for

    n = 25
    written = S.write_bag(tmp_path / "run", {"/joint_states": n, "/arm/reference": n})
    node = rclpy.create_node("replay_test", context=rclpy_context)
    js = _raw_collector(node, "/joint_states", JointState, qos_for("/joint_states"))
    ref = _raw_collector(node, "/arm/reference", JointTrajectory, qos_for("/arm/reference"))
    typed: list[Any] = []
    node.create_subscription(JointTrajectory, "/arm/reference", typed.append, qos_for("/arm/reference"))
    spin = Spinner(node, rclpy_context)
    try:
        # echo started before any publisher takes ros2cli's default, sensor_data (best effort, depth
        # 5): it lost samples when the loaded machine held it up (CI, once). Reliable and deep
        # enough for the whole replay; --delay gives its reader the time to match play's writers
        # (play sees the subscriptions first, the reader may not yet know the writer).
        echo = ros_process([ros2_exe("arm_supervisor", "topic"), "echo", "/joint_states",
                            "sensor_msgs/msg/JointState", "--count", str(n), "--qos-reliability", "reliable",
                            "--qos-depth", "100"])
        lines = Lines(echo)
        assert wait_until(lambda: node.count_subscribers("/joint_states") >= 2, 20)
        play = ros_process([ros2_exe("arm_supervisor", "bag"), "play", str(tmp_path / "run"),
                            "--wait-for-subscribers", "2", "--delay", "1"])
        pout = Lines(play)
        assert play.wait(timeout=60) == 0, pout.text()
        assert echo.wait(timeout=20) == 0, lines.text()
        assert wait_until(lambda: len(js) == n and len(ref) == n, 5)
    finally:
        spin.stop()
    assert [d for _t, d in js] == [d for _s, d in written["/joint_states"]]  # byte-identical
    assert [d for _t, d in ref] == [d for _s, d in written["/arm/reference"]]
    assert [round(m.points[0].positions[0] * 10) for m in typed] == list(range(n))
    span = js[-1][0] - js[0][0]  # recorded span: 24 x 40 ms
    assert 0.7 < span < 2.5, span
    docs = [yaml.safe_load(d) for d in lines.text().split("---") if d.strip()]
    assert len(docs) == n
    for k, doc in enumerate(docs):
        ref_msg = S.joint_state(k)
        assert doc["header"]["stamp"] == {"sec": ref_msg.header.stamp.sec,
                                          "nanosec": ref_msg.header.stamp.nanosec}
        assert doc["position"] == pytest.approx(list(ref_msg.position))
        assert doc["name"] == ["slew", "shoulder", "elbow", "wrist"]
    assert "published 50 messages" in pout.text()


@pytest.mark.ros
def test_play_rate_clock_and_topic_filter(tmp_path: Path, ros_process: Any, ros2_exe: Any,
                                          rclpy_context: Any) -> None:
    import rclpy
    from rosgraph_msgs.msg import Clock
    from trajectory_msgs.msg import JointTrajectory

    from arm_description.ros_common import clock_qos, qos_for

    n = 26  # 1.0 s recorded
    written = S.write_bag(tmp_path / "run", {"/arm/reference": n, "/joint_states": n, "/clock": n})
    node = rclpy.create_node("rate_test", context=rclpy_context)
    ref = _raw_collector(node, "/arm/reference", JointTrajectory, qos_for("/arm/reference"))
    clocks: list[int] = []
    node.create_subscription(Clock, "/clock", lambda m: clocks.append(m.clock.sec * 10**9 + m.clock.nanosec),
                             clock_qos())
    spin = Spinner(node, rclpy_context)
    try:
        play = ros_process([ros2_exe("arm_supervisor", "bag"), "play", str(tmp_path / "run"), "--rate", "2",
                            "--clock", "100", "--topics", "/arm/reference", "/clock",
                            "--wait-for-subscribers", "1"])
        pout = Lines(play)
        assert play.wait(timeout=60) == 0, pout.text()
        assert wait_until(lambda: len(ref) == n, 5)
    finally:
        spin.stop()
    assert node.count_publishers("/joint_states") == 0  # filtered out
    assert [d for _t, d in ref] == [d for _s, d in written["/arm/reference"]]
    span = ref[-1][0] - ref[0][0]  # 1.0 s recorded at rate 2
    assert 0.3 < span < 1.2, span
    first, last = written["/arm/reference"][0][0], written["/arm/reference"][-1][0]
    assert len(clocks) >= 20  # ~0.5 s at 100 Hz
    assert clocks == sorted(clocks) and first <= clocks[0] and clocks[-1] <= last
    assert "recorded /clock is not replayed" in pout.text()
