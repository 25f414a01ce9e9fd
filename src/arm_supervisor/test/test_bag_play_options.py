"""rosbag2's ``bag play`` --start-offset/--playback-duration/--exclude-topics/--remap, ``bag info -t/-v``."""

from __future__ import annotations

import time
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


@pytest.mark.ros
def test_play_clock_drops_a_namespaced_bags_clock_and_publishes_rosbag2s_clock(
    tmp_path: Path, ros_process: Any, ros2_exe: Any, rclpy_context: Any
) -> None:
    """A ``graph --namespace arm1`` bag (its clock /arm1/clock, simulated time) with ``--clock``.

    The recorded clock is recognised by its type and not replayed (said on stderr); the bag time is
    published on rosbag2's absolute /clock, also by a player put under /arm1 (``--remap
    __ns:=/arm1``: the clock publisher is its node's, the name absolute); ``--remap
    /clock:=/arm1/clock`` moves it there. The other topics play byte-identical.
    """
    import rclpy
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from trajectory_msgs.msg import JointTrajectory

    from arm_description.ros_common import clock_qos, qos_for

    n = 26
    bag = tmp_path / "run"
    written = S.write_namespaced_bag(bag, "/arm1", n)
    log = [s for msgs in written.values() for s, _ in msgs]
    recorded_clock = {S.SIM0 + k * S.DT for k in range(n)}
    node = rclpy.create_node("ns_clock_test", context=rclpy_context)
    clocks: dict[str, list[int]] = {"/clock": [], "/arm1/clock": []}
    for topic, got in clocks.items():
        node.create_subscription(
            Clock, topic, lambda m, g=got: g.append(m.clock.sec * 10**9 + m.clock.nanosec), clock_qos())
    js: list[bytes] = []
    node.create_subscription(JointState, "/arm1/joint_states", js.append, qos_for("joint_states"), raw=True)
    node.create_subscription(JointTrajectory, "/arm1/arm/reference", lambda _m: None,
                             qos_for("arm/reference"))
    spin = Spinner(node, rclpy_context)
    try:
        play = ros_process([ros2_exe("arm_supervisor", "bag"), "play", str(bag), "--clock", "100",
                            "--wait-for-subscribers", "1", "--remap", "__ns:=/arm1"])
        out = Lines(play)
        assert wait_until(lambda: len(js) >= 1, 30), out.text()
        # the player is /arm1/bag_player, and /clock's publisher is that node
        owners = {(i.node_namespace, i.node_name) for i in node.get_publishers_info_by_topic("/clock")}
        assert play.wait(timeout=60) == 0, out.text()
        assert wait_until(lambda: len(js) == n, 5), len(js)
        assert js == [d for _s, d in written["/arm1/joint_states"]]  # exactly the recorded payloads
        first = {k: list(v) for k, v in clocks.items()}
        for v in clocks.values():
            v.clear()
        play = ros_process([ros2_exe("arm_supervisor", "bag"), "play", str(bag), "--clock", "100",
                            "--wait-for-subscribers", "1", "--remap", "/clock:=/arm1/clock"])
        out2 = Lines(play)
        assert play.wait(timeout=60) == 0, out2.text()
        time.sleep(0.2)
    finally:
        spin.stop()
    assert owners == {("/arm1", "bag_player")}, owners
    for text in (out.text(), out2.text()):
        assert ("bag play: --clock publishes /clock; the recorded /arm1/clock is not replayed "
                "(rosgraph_msgs/msg/Clock: two clocks would disagree); to publish the bag time on "
                "/arm1/clock: --remap /clock:=/arm1/clock") in text, text
        assert f"published {2 * n} messages" in text, text  # joint_states + reference, not the clock
    # first play: the bag time on the global /clock only; nothing on /arm1/clock (recorded one dropped)
    assert len(first["/clock"]) >= 20 and first["/arm1/clock"] == []
    assert first["/clock"] == sorted(first["/clock"]) and min(log) <= first["/clock"][0]
    assert first["/clock"][-1] <= max(log)
    # second play: the bag time moved to /arm1/clock by the remap; none of the recorded values
    assert clocks["/clock"] == [] and len(clocks["/arm1/clock"]) >= 20
    assert all(min(log) <= c <= max(log) for c in clocks["/arm1/clock"])
    assert not set(clocks["/arm1/clock"]) & recorded_clock
