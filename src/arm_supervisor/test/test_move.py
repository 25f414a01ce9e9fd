"""The move supervisor: configuration, messages, and the executable's refusals."""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
import pytest

from arm_description.trajectory import plan_paper_move
from arm_supervisor.bridge_client import UsageError, status_values
from arm_supervisor.move_config import PARAMETERS, build_config
from arm_supervisor.move_node import planned_message, reference_message
from arm_supervisor.supervisor import MoveSequencer


def test_defaults_are_the_paper_move() -> None:
    cfg = build_config(dict(PARAMETERS), [])
    assert cfg.request.is_paper_move
    assert cfg.models == ("fem", "dbm") and cfg.wait_for_nodes == ()
    assert (cfg.goal_tolerance_mm, cfg.goal_tolerance_deg) == (5.0, 0.5)


def test_arguments_override_parameters() -> None:
    cfg = build_config(dict(PARAMETERS), ["--goal", "0.1", "0.6", "0.2", "--goal-pitch", "10",
                                          "--duration", "4",
                                          "--law", "septic", "--space", "task", "--hold-goal", "1.5",
                                          "--summary", "s.json", "--from-current"])
    r = cfg.request
    assert r.goal_xyz == (0.1, 0.6, 0.2) and r.goal_pitch == pytest.approx(math.radians(10))
    assert (r.duration, r.law, r.space) == (4.0, "septic", "task")
    assert cfg.hold_goal == 1.5 and cfg.summary_file == "s.json" and cfg.from_current
    assert not r.is_paper_move


@pytest.mark.parametrize(("change", "argv", "text"), [
    ({"duration": -1.0}, [], "duration: must be > 0"),
    ({"goal_xyz": [0.0, 0.7]}, [], "goal_xyz: expected 3 coordinates"),
    ({"start_pitch_deg": math.nan}, [], "start_pitch_deg: must be finite"),
    ({"models": ["fem", "lstm"]}, [], "models: each entry must be one of"),
    ({"hold_goal": -0.1}, [], "hold_goal: must be >= 0"),
    ({}, ["--duration", "abc"], "bad command-line arguments"),
])
def test_bad_configuration_is_named(change: dict[str, Any], argv: list[str], text: str) -> None:
    params = dict(PARAMETERS)
    params.update(change)
    with pytest.raises(UsageError, match=text):
        build_config(params, argv)


def test_reference_message_has_one_point_with_the_sample_stamp() -> None:
    seq = MoveSequencer(plan_paper_move(), 0.04, hold_start=2, hold_goal=2)
    point = seq.point(10)
    msg = reference_message(point, 1_234_000_000_567)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (1234, 567)
    assert list(msg.joint_names) == ["slew", "shoulder", "elbow", "wrist"]
    assert len(msg.points) == 1
    pt = msg.points[0]
    np.testing.assert_allclose(pt.positions, point.positions)
    np.testing.assert_allclose(pt.velocities, point.velocities)
    np.testing.assert_allclose(pt.accelerations, point.accelerations)
    assert pt.time_from_start.sec + pt.time_from_start.nanosec * 1e-9 == pytest.approx(0.32)


def test_planned_message_has_every_sample() -> None:
    traj = plan_paper_move()
    msg = planned_message(traj, 5)
    assert len(msg.points) == 81
    last = msg.points[-1]
    assert last.time_from_start.sec == 3 and last.time_from_start.nanosec == pytest.approx(2e8, abs=2)
    np.testing.assert_allclose(last.positions, traj.q[-1])
    np.testing.assert_allclose(msg.points[40].accelerations, traj.qdd[40])


def test_bridge_state_from_status() -> None:
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    msg = DiagnosticArray()
    assert status_values(msg).get("state") is None
    st = DiagnosticStatus(name="arm_daq_bridge", values=[KeyValue(key="backend", value="sim"),
                                                         KeyValue(key="state", value="EStop ")])
    msg.status = [st]
    assert status_values(msg)["state"] == "estop"


# ------------------------------------------------------------------ the executable

@pytest.mark.ros
def test_unreachable_goal_is_refused_before_anything_moves(ros_process: Any, ros2_exe: Any) -> None:
    t0 = time.monotonic()
    proc = ros_process([ros2_exe("arm_supervisor", "move"), "--goal", "0", "1.5", "0"])
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 2, out
    assert "error: move refused before anything moved" in out and "out of reach" in out
    assert "waiting" not in out  # it never looked for the graph
    assert time.monotonic() - t0 < 30


@pytest.mark.ros
def test_limit_violating_plan_is_refused(ros_process: Any, ros2_exe: Any) -> None:
    proc = ros_process([ros2_exe("arm_supervisor", "move"), "--duration", "0.8"])
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 2, out
    assert "velocity limit" in out and "use a duration of at least" in out


@pytest.mark.ros
def test_bad_parameter_is_a_usage_error(ros_process: Any, ros2_exe: Any) -> None:
    proc = ros_process([ros2_exe("arm_supervisor", "move"), "--ros-args", "-p", "time_law:=linear"])
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 2, out
    assert "time_law" in out and "linear" in out


@pytest.mark.ros
def test_missing_graph_times_out_with_what_is_missing(ros_process: Any, ros2_exe: Any) -> None:
    proc = ros_process([ros2_exe("arm_supervisor", "move"), "--wait-timeout", "1.5"])
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 1, out
    assert "not ready after 1.5 s" in out
    assert "a publisher of /joint_states (daq_bridge)" in out and "/arm/activate" in out
