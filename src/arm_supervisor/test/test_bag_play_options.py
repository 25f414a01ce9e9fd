"""rosbag2's ``bag play`` --start-offset/--playback-duration/--exclude-topics/--remap, ``bag info -t/-v``."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import bag_samples as S
import pytest
from rostest_util import Lines, Spinner, wait_until

from arm_supervisor import bag_cli


def test_info_topic_names_and_verbose(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    S.write_bag(tmp_path / "run", {"/joint_states": 5, "/arm/reference": 3})
    assert bag_cli.main(["info", str(tmp_path / "run"), "-t"]) == 0
    assert sorted(capsys.readouterr().out.splitlines()) == ["/arm/reference", "/joint_states"]
    assert bag_cli.main(["info", str(tmp_path / "run"), "-v"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert "Messages:          8" in out
    assert out[-2:] == ["Service:           0", "Service information: "]  # rosbag2's verbose tail
    assert bag_cli.main(["info", str(tmp_path / "run"), "-v", "-t"]) == 0
    assert capsys.readouterr().out.startswith("Warning! You have set both the '-t' and '-v' parameters.")


def test_service_event_topics_are_recognised_like_rosbag2() -> None:
    assert bag_cli.is_service_event_topic("/arm/estop/_service_event", "std_srvs/srv/Trigger_Event")
    assert not bag_cli.is_service_event_topic("/arm/estop", "std_srvs/srv/Trigger_Event")
    assert not bag_cli.is_service_event_topic("/x/_service_event", "std_msgs/msg/String")


@pytest.mark.ros
def test_play_offset_duration_exclude_remap(
    tmp_path: Path, ros_process: Any, ros2_exe: Any, rclpy_context: Any
) -> None:
    import rclpy
    from trajectory_msgs.msg import JointTrajectory

    from arm_description.ros_common import qos_for

    written = S.write_bag(tmp_path / "run", {"/arm/reference": 26, "/joint_states": 26})
    t0 = min(s for msgs in written.values() for s, _ in msgs)  # the bag's starting time
    want = [d for s, d in written["/arm/reference"] if t0 + 400_000_000 <= s <= t0 + 800_000_000]
    assert 8 <= len(want) <= 11
    node = rclpy.create_node("play_opts_test", context=rclpy_context)
    got: list[bytes] = []
    node.create_subscription(
        JointTrajectory, "/armlab_remapped", got.append, qos_for("/arm/reference"), raw=True
    )
    spin = Spinner(node, rclpy_context)
    try:
        play = ros_process(
            [
                ros2_exe("arm_supervisor", "bag"),
                "play",
                str(tmp_path / "run"),
                "--start-offset",
                "0.4",
                "--playback-duration",
                "0.4",
                "--exclude-topics",
                "/joint_states",
                "--remap",
                "/arm/reference:=/armlab_remapped",
                "--wait-for-subscribers",
                "1",
            ]
        )
        out = Lines(play)
        assert play.wait(timeout=60) == 0, out.text()
        assert wait_until(lambda: len(got) == len(want), 5), (len(got), len(want))
        assert node.count_publishers("/joint_states") == 0 and node.count_publishers("/arm/reference") == 0
    finally:
        spin.stop()
    assert got == want  # exactly the recorded payloads of the window, byte-identical
    assert f"published {len(want)} messages" in out.text()


def test_play_refuses_bad_window_options(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    for opts, text in (
        (["--start-offset", "-1"], "must be a finite number"),
        (["--playback-duration", "nan"], "must be a finite number of seconds"),
        (["--remap", "/a:=b c"], "expected old_topic:=new_topic"),
    ):
        try:
            code = bag_cli.main(["play", str(tmp_path), *opts])
        except SystemExit as exc:
            code = int(exc.code or 0)
        assert code == 2 and text in capsys.readouterr().err, opts
