"""Two-process test of the installed ``fem_feedforward`` node (needs ``make build``)."""

from __future__ import annotations

import subprocess
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from arm_description.interfaces import FEM_FEEDFORWARD, FEM_TORQUE, JOINT_NAMES, REFERENCE, stamp_to_ns
from arm_fem_model.feedforward import FemFeedforward

pytestmark = pytest.mark.ros


def _spin_until(executor: Any, cond: Callable[[], bool], timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        executor.spin_once(timeout_sec=0.02)
    return cond()


Point = tuple[list[float], list[float], list[float]]


def _reference(stamp_ns: int, names: list[str], points: list[Point]) -> Any:
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    from arm_description.ros_common import ns_to_time

    msg = JointTrajectory()
    msg.header.stamp = ns_to_time(stamp_ns)
    msg.joint_names = names
    for pos, vel, acc in points:
        pt = JointTrajectoryPoint()
        pt.positions = pos
        pt.velocities = vel
        pt.accelerations = acc
        msg.points.append(pt)
    return msg


def test_node_outputs_every_sample_and_rejects_bad(  # type: ignore[no-untyped-def]
        ros_process, ros2_exe, rclpy_context, arm, paper_move, tmp_path: Path) -> None:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from sensor_msgs.msg import JointState
    from trajectory_msgs.msg import JointTrajectory

    from arm_description.ros_common import qos_for

    params = tmp_path / "fem.yaml"
    params.write_text("fem_feedforward:\n  ros__parameters:\n    torque_constant: printed\n"
                      "    supply_voltage: 24.0\n    payload_mass: 0.3\n", encoding="utf-8")
    proc = ros_process([ros2_exe("arm_fem_model", "fem_feedforward"), "--ros-args",
                        "--params-file", str(params)])
    expect = FemFeedforward(arm, torque_constant="printed", supply_voltage=24.0, payload_mass=0.3)

    node = rclpy.create_node("test_fem_client", context=rclpy_context)
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(node)
    got: dict[str, dict[int, Any]] = {"tq": {}, "ff": {}}
    order: list[int] = []
    node.create_subscription(JointState, FEM_TORQUE, lambda m: got["tq"].__setitem__(
        stamp_to_ns(m.header.stamp.sec, m.header.stamp.nanosec), m), qos_for(FEM_TORQUE))

    def on_ff(m: Any) -> None:
        ns = stamp_to_ns(m.header.stamp.sec, m.header.stamp.nanosec)
        got["ff"][ns] = m
        order.append(ns)

    node.create_subscription(JointState, FEM_FEEDFORWARD, on_ff, qos_for(FEM_FEEDFORWARD))
    pub = node.create_publisher(JointTrajectory, REFERENCE, qos_for(REFERENCE))
    try:
        assert _spin_until(executor, lambda: pub.get_subscription_count() >= 1
                           and node.count_publishers(FEM_TORQUE) >= 1
                           and node.count_publishers(FEM_FEEDFORWARD) >= 1, 20.0), "node did not come up"
        time.sleep(0.3)  # let discovery settle both ways
        names = list(JOINT_NAMES)
        base = 1_000_000_000_000
        stamps = []
        for k in range(0, 81, 2):  # 41 samples of the paper move, stamped 80 ms apart, sent in lockstep
            ns = base + k * 40_000_000
            stamps.append(ns)
            pub.publish(_reference(ns, names, [(paper_move.q[k].tolist(), paper_move.qd[k].tolist(),
                                                paper_move.qdd[k].tolist())]))
            assert _spin_until(executor, lambda ns=ns: ns in got["ff"] and ns in got["tq"], 5.0), \
                f"no output for sample {k} (received {len(got['tq'])} torque / {len(got['ff'])} feedforward)"
        assert sorted(got["tq"]) == stamps and sorted(got["ff"]) == stamps
        for idx, ns in enumerate(stamps):
            k = 2 * idx
            s = expect.sample(paper_move.q[k].tolist(), paper_move.qd[k].tolist(), paper_move.qdd[k].tolist())
            tq, ff = got["tq"][ns], got["ff"][ns]
            assert list(tq.name) == names and list(ff.name) == names
            assert np.allclose(tq.effort, s.torque_q, rtol=1e-12, atol=1e-12)
            assert np.allclose(tq.position, paper_move.q[k], rtol=0, atol=0)
            assert np.allclose(tq.velocity, paper_move.qd[k], rtol=0, atol=0)
            assert np.allclose(ff.effort, s.u, rtol=1e-12, atol=1e-10)
        # printed K_m saturates the shoulder
        assert any(max(abs(x) for x in got["ff"][ns].effort) == 100.0 for ns in stamps)

        # bad references: no output for any of them; a good sentinel after them proves the order
        good = (paper_move.q[10].tolist(), paper_move.qd[10].tolist(), paper_move.qdd[10].tolist())
        nan_pt = ([0.1, float("nan"), 0.0, 0.0], good[1], good[2])
        bad = [
            _reference(base + 10_000_000_001, names, [nan_pt]),
            _reference(base + 10_000_000_002, ["slew", "shoulder", "elbow", "gripper"], [good]),
            _reference(base + 10_000_000_003, names, [good, good]),
            _reference(base + 10_000_000_004, names, []),
            _reference(base + 10_000_000_005, names, [(good[0], good[1], [])]),
        ]
        for msg in bad:
            pub.publish(msg)
        sentinel = base + 10_000_000_100
        pub.publish(_reference(sentinel, names[::-1], [tuple(v[::-1] for v in good)]))  # reordered names
        assert _spin_until(executor, lambda: sentinel in got["ff"] and sentinel in got["tq"], 10.0)
        time.sleep(0.2)
        executor.spin_once(timeout_sec=0.05)
        assert not [ns for ns in got["ff"] if base + 10_000_000_000 < ns < sentinel]
        assert not [ns for ns in got["tq"] if base + 10_000_000_000 < ns < sentinel]
        s = expect.sample(*good)
        assert np.allclose(got["tq"][sentinel].effort, s.torque_q, rtol=1e-12, atol=1e-12)
    finally:
        executor.shutdown()
        node.destroy_node()
    proc.send_signal(2)
    out, _ = proc.communicate(timeout=10)
    assert proc.returncode == 0, out
    assert "K_m=printed" in out and "V_s=24 V" in out and "payload=0.3 kg" in out
    for reason in ("must be finite", "joint_names", "exactly one trajectory point, got 2",
                   "exactly one trajectory point, got 0", "point.accelerations: expected 4"):
        assert reason in out, reason
    assert "42 samples out, 5 rejected" in out
    assert "saturated" in out


def test_node_bad_parameter_exits_2(ros_process, ros2_exe) -> None:  # type: ignore[no-untyped-def]
    proc = ros_process([ros2_exe("arm_fem_model", "fem_feedforward"), "--ros-args",
                        "-p", "torque_constant:=nominal"])
    try:
        out, _ = proc.communicate(timeout=20)
    except subprocess.TimeoutExpired:
        proc.kill()
        raise
    assert proc.returncode == 2
    assert "error:" in out and "torque_constant" in out and "nominal" in out
