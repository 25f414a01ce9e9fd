"""The installed dbm_feedforward node: one feedforward per reference, stamps matching."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytestmark = pytest.mark.ros


def test_feedforward_node(
    ros2_exe: Callable[[str, str], str], ros_process: Callable[..., Any], rclpy_context: Any
) -> None:
    import rclpy
    from builtin_interfaces.msg import Duration
    from rclpy.executors import SingleThreadedExecutor
    from sensor_msgs.msg import JointState
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    from arm_dbm_model.feedforward import FeedforwardPlanner
    from arm_dbm_model.models_io import load_models
    from arm_dbm_model.tf import TransferFunction
    from arm_description.interfaces import DBM_FEEDFORWARD, JOINT_NAMES, PLANNED_TRAJECTORY, REFERENCE
    from arm_description.ros_common import control_qos, latched_qos, ns_to_time

    proc = ros_process([ros2_exe("arm_dbm_model", "dbm_feedforward")])
    node = rclpy.create_node("dbm_ff_test", context=rclpy_context)
    ex = SingleThreadedExecutor(context=rclpy_context)
    ex.add_node(node)
    got: list[JointState] = []
    node.create_subscription(JointState, DBM_FEEDFORWARD, got.append, control_qos())
    plan_pub = node.create_publisher(JointTrajectory, PLANNED_TRAJECTORY, latched_qos())
    ref_pub = node.create_publisher(JointTrajectory, REFERENCE, control_qos())

    n = 21
    s = np.linspace(0, 1, n)
    q0 = np.radians([0.0, -5.8, -62.5, -19.2])
    q1 = np.radians([-30.0, 20.0, -50.0, -30.0])
    q = q0 + np.outer(10 * s**3 - 15 * s**4 + 6 * s**5, q1 - q0)

    def point(k: int, t: float) -> JointTrajectoryPoint:
        pt = JointTrajectoryPoint()
        pt.positions = [float(v) for v in q[k]]
        pt.velocities = [0.0] * 4
        ns = round(t * 1e9)
        pt.time_from_start = Duration(sec=ns // 10**9, nanosec=ns % 10**9)
        return pt

    plan = JointTrajectory()
    plan.joint_names = list(JOINT_NAMES)
    plan.points = [point(k, 0.04 * k) for k in range(n)]
    plan_pub.publish(plan)
    deadline = time.monotonic() + 20
    while (
        ref_pub.get_subscription_count() < 1 or node.count_publishers(DBM_FEEDFORWARD) < 1
    ) and time.monotonic() < deadline:
        ex.spin_once(timeout_sec=0.05)
    assert ref_pub.get_subscription_count() >= 1, "dbm_feedforward did not start"
    ex.spin_once(timeout_sec=0.5)  # let the latched plan arrive
    stamps = []
    seq = [0, 0, 0] + list(range(n)) + [n - 1] * 3  # hold start, move, hold goal
    for i, k in enumerate(seq):
        ref = JointTrajectory()
        ref.joint_names = list(JOINT_NAMES)
        ref.header.stamp = ns_to_time(5_000_000_000 + 40_000_000 * i)
        ref.points = [point(k, 0.04 * k)]
        stamps.append(5_000_000_000 + 40_000_000 * i)
        ref_pub.publish(ref)
        ex.spin_once(timeout_sec=0.01)
    bad = JointTrajectory()  # a NaN reference is rejected: no output
    bad.joint_names = list(JOINT_NAMES)
    bad.header.stamp = ns_to_time(9_000_000_000)
    bad.points = [point(3, 0.12)]
    bad.points[0].positions = [math.nan] * 4
    ref_pub.publish(bad)
    deadline = time.monotonic() + 10
    while len(got) < len(seq) and time.monotonic() < deadline:
        ex.spin_once(timeout_sec=0.05)
    end = time.monotonic() + 0.5
    while time.monotonic() < end:
        ex.spin_once(timeout_sec=0.05)
    assert len(got) == len(seq), proc.stdout.read() if proc.poll() is not None else ""
    assert [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in got] == stamps
    assert list(got[0].name) == list(JOINT_NAMES)
    # the same numbers as the ROS-free planner
    planner = FeedforwardPlanner(load_models())
    planner.set_plan(JOINT_NAMES, 0.04 * np.arange(n), q)
    expect = [planner.lookup(JOINT_NAMES, 0.04 * k, q[k])[0] for k in seq]
    assert np.allclose(np.array([m.effort for m in got]), np.array(expect), atol=1e-9)
    # deviation form: the start hold is at rest (u = 0); the goal hold gets the model's holding input
    for m in got[:4]:
        assert list(m.effort) == [0.0] * 4
    models = load_models()
    dq = np.degrees(q[-1] - q[0])
    for c, j in enumerate(JOINT_NAMES):
        mdl = models.model(j)
        assert isinstance(mdl, TransferFunction)  # the default kind is the linear model
        hold = 0.0 if mdl.is_integrator() else mdl.a_at_one() * dq[c] / mdl.b_at_one()
        assert got[-1].effort[c] == pytest.approx(hold, abs=1e-9)
    assert all(abs(v) <= 100 for m in got for v in m.effort)
    node.destroy_node()


@pytest.mark.parametrize(
    "param, match",
    [
        ("models_file:=/nonexistent/models.yaml", "cannot read model file"),
        ("model:=quadratic", "expected 'linear' or 'sdp'"),
    ],
)
def test_node_bad_parameters(
    ros2_exe: Callable[[str, str], str], ros_process: Callable[..., Any], param: str, match: str
) -> None:
    proc = ros_process([ros2_exe("arm_dbm_model", "dbm_feedforward"), "--ros-args", "-p", param])
    out, _ = proc.communicate(timeout=30)
    assert proc.returncode == 2
    assert "error: dbm_feedforward:" in out and match in out


@pytest.mark.parametrize("case", ["no_slew", "wirst"])
def test_node_refuses_a_models_file_without_all_four_joints(
    ros2_exe: Callable[[str, str], str], ros_process: Callable[..., Any], tmp_path: Path, case: str
) -> None:
    """A models file without ``slew`` (or with ``wirst`` for ``wrist``): exit 2 naming the joint."""
    import yaml

    from arm_dbm_model.models_io import default_models_path

    raw = yaml.safe_load(default_models_path().read_text())
    if case == "no_slew":
        del raw["joints"]["slew"]
        match = "joints: no models for 'slew'"
    else:
        raw["joints"]["wirst"] = raw["joints"].pop("wrist")
        match = "'wirst' not a joint of the arm (valid names: slew, shoulder, elbow, wrist)"
    models = tmp_path / f"{case}.yaml"
    models.write_text(yaml.safe_dump(raw))
    proc = ros_process([ros2_exe("arm_dbm_model", "dbm_feedforward"), "--ros-args", "-p",
                        f"models_file:={models}"])
    out, _ = proc.communicate(timeout=30)
    assert proc.returncode == 2, out
    assert "error: dbm_feedforward:" in out and match in out and "Traceback" not in out


def test_node_warns_about_flagged_models(
    ros2_exe: Callable[[str, str], str], ros_process: Callable[..., Any], tmp_path: Any
) -> None:
    import signal
    import time

    from arm_dbm_model.models_io import JointModels, ModelSet, save_models
    from arm_dbm_model.opinput import sanity_flags
    from arm_dbm_model.tf import TransferFunction

    r = 1.00083  # issue 13's shoulder: complex poles outside the unit circle
    shoulder = TransferFunction((-2 * r * 0.99875, r * r), (0.01, 0.01), 1)
    flags, _ = sanity_flags("shoulder", shoulder)
    path = tmp_path / "flagged.yaml"
    from arm_dbm_model.models_io import load_models

    table2 = load_models()  # the node needs all four joints: Table 2's, with a flagged shoulder
    joints = {j: JointModels(linear=m.linear) for j, m in table2.joints.items()}
    joints["shoulder"] = JointModels(linear=shoulder, linear_stats={"flags": flags})
    save_models(ModelSet(joints), path)
    proc = ros_process([ros2_exe("arm_dbm_model", "dbm_feedforward"), "--ros-args",
                        "-p", f"models_file:={path}"])
    lines = []  # until the warning (or 60 s: a loaded machine starts the node slowly)
    end = time.monotonic() + 60.0
    assert proc.stdout is not None
    while time.monotonic() < end:
        line = proc.stdout.readline()
        if not line:
            break
        lines.append(line)
        if "complex pole" in line:
            break
    proc.send_signal(signal.SIGINT)
    rest, _ = proc.communicate(timeout=30)
    out = "".join(lines) + rest
    assert "model of 'shoulder' flagged by its identification" in out and "complex pole" in out
