"""The supervisor's logic without ROS: plan refusal, the sample timeline, the summary metrics."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from arm_description import kinematics as kin
from arm_description.params import load_arm
from arm_description.trajectory import PlanError, plan_paper_move
from arm_description.trajectory_file import save_trajectory
from arm_supervisor.supervisor import (
    MoveRequest,
    MoveSequencer,
    check_motor_speeds,
    no_load_speeds,
    plan_move,
    start_error,
    summarise,
    write_summary,
)

ARM = load_arm()
DT_NS = 40_000_000


def test_default_request_is_the_paper_move() -> None:
    req = MoveRequest()
    assert req.is_paper_move and "paper" in req.describe()
    traj = plan_move(req, ARM)
    ref = plan_paper_move(ARM)
    assert traj.n_samples == 81
    np.testing.assert_allclose(traj.q, ref.q)
    np.testing.assert_allclose(np.degrees(traj.q[-1]), [-90.0, 76.685, -32.945, -47.741], atol=1e-3)


@pytest.mark.parametrize(("change", "kind", "text"), [
    ({"goal_xyz": (0.0, 1.5, 0.0)}, "reach", "out of reach"),
    ({"duration": 0.8}, "velocity", "velocity limit"),
    ({"goal_xyz": (0.35, 0.02, 0.0), "goal_pitch": 0.0}, "position", "shoulder.*below its lower limit"),
    ({"law": "sinusoid"}, None, "time_law"),
    ({"space": "polar"}, None, "space"),
    ({"duration": 3.21}, None, "whole number of sample intervals"),
])
def test_bad_plans_are_refused_with_a_reason(change: dict[str, object], kind: str | None, text: str) -> None:
    req = replace(MoveRequest(), **change)  # type: ignore[arg-type]
    with pytest.raises(PlanError, match=text) as info:
        plan_move(req, ARM)
    if kind is not None:
        assert info.value.kind == kind


def test_motor_speed_check_uses_the_no_load_speed_of_eq19() -> None:
    speeds = no_load_speeds(ARM)
    m = ARM.motors[0]
    assert speeds[0] == pytest.approx(ARM.supply_voltage * (m.K_m / m.R * m.r) / m.damping)
    traj = plan_move(MoveRequest(), ARM)
    check_motor_speeds(traj, ARM, 0.9)  # the paper's move is feasible
    peak = np.abs(kin.motor_rates(traj.qd)).max(axis=0) / speeds
    tight = float(peak.max()) * 0.99  # a margin just below the worst joint's need
    with pytest.raises(PlanError, match="no-load speed"):
        check_motor_speeds(traj, ARM, tight)
    with pytest.raises(PlanError, match="speed_margin"):
        check_motor_speeds(traj, ARM, 1.5)


def test_lower_supply_voltage_makes_the_paper_move_infeasible() -> None:
    with pytest.raises(PlanError, match="motor would have to turn"):
        plan_move(MoveRequest(), ARM.with_supply_voltage(4.0))


def test_trajectory_file_is_planned_and_checked(tmp_path: Path) -> None:
    path = save_trajectory(plan_paper_move(ARM), tmp_path / "move.csv")
    traj = plan_move(MoveRequest(trajectory_file=str(path)), ARM)
    assert traj.n_samples == 81
    with pytest.raises(PlanError, match="not found"):
        plan_move(MoveRequest(trajectory_file=str(tmp_path / "none.csv")), ARM)


def test_start_error_names_the_worst_joint() -> None:
    j, err = start_error(np.array([0.0, 0.1, 0.0, -0.3]), np.zeros(4))
    assert (j, err) == (3, pytest.approx(0.3))


def make_seq(hold_start: int = 3, hold_goal: int = 5) -> MoveSequencer:
    return MoveSequencer(plan_paper_move(ARM), 0.04, hold_start=hold_start, hold_goal=hold_goal)


def test_sequencer_timeline_hold_move_hold() -> None:
    seq = make_seq()
    tr = seq.trajectory
    phases = []
    for k in range(seq.total + 4):
        p = seq.on_sample(1_000 + k * DT_NS, np.zeros(4))
        if p is not None:
            phases.append(p.phase)
            if p.phase == "move":
                np.testing.assert_array_equal(p.positions, tr.q[p.index - 3])
                assert p.time_from_start == pytest.approx(0.04 * (p.index - 3))
            elif p.phase == "hold_goal":
                np.testing.assert_array_equal(p.positions, tr.q[-1])
                np.testing.assert_array_equal(p.velocities, np.zeros(4))
                assert p.time_from_start == pytest.approx(3.2)
    assert phases == ["hold_start"] * 3 + ["move"] * 81 + ["hold_goal"] * 5
    assert seq.done and seq.progress == 1.0


def test_sequencer_ignores_duplicates_and_counts_skipped_samples() -> None:
    seq = make_seq(hold_start=0)
    assert seq.on_sample(0, np.zeros(4)) is not None
    assert seq.on_sample(0, np.zeros(4)) is None  # duplicate
    p = seq.on_sample(3 * DT_NS, np.zeros(4))  # samples 1 and 2 not seen
    assert p is not None and p.index == 3 and seq.skipped == 2
    assert seq.on_sample(2 * DT_NS, np.zeros(4)) is None  # old


def test_summary_metrics_from_a_known_error() -> None:
    seq = make_seq(hold_start=2, hold_goal=4)
    offset = np.radians([1.0, -2.0, 0.5, 0.0])
    for k in range(seq.total):
        ref = seq.point(k).positions
        # a constant error during the move and a small final error
        meas = ref - offset if k < seq.total - 1 else ref - np.radians([0.0, 0.0, 0.0, 0.1])
        seq.on_sample(k * DT_NS, meas)
    s = summarise(seq, ARM, completed=True)
    np.testing.assert_allclose(s.tracking_rms_deg, [1.0, 2.0, 0.5, 0.0], atol=1e-9)
    np.testing.assert_allclose(s.tracking_max_deg, [1.0, 2.0, 0.5, 0.0], atol=1e-9)
    assert s.move_samples == 81
    np.testing.assert_allclose(s.final_joint_error_deg, [0, 0, 0, 0.1], atol=1e-9)
    assert s.goal_pitch_error_deg == pytest.approx(-0.1, abs=1e-9)
    # the wrist turned by 0.1 deg moves the end effector along a circle of radius a4
    chord_mm = 1000 * 2 * ARM.a4 * math.sin(math.radians(0.05))
    assert s.goal_position_error_mm == pytest.approx(chord_mm, rel=1e-6)
    assert s.within(5.0, 0.5) and not s.within(5.0, 0.05)
    assert "wrist" in s.text() and "position error" in s.text()


def test_incomplete_run_is_reported(tmp_path: Path) -> None:
    seq = make_seq()
    for k in range(20):
        seq.on_sample(k * DT_NS, seq.point(k).positions)
    s = summarise(seq, ARM, completed=False, failure="bridge died")
    assert not s.within(1e9, 1e9)
    assert "INCOMPLETE: bridge died" in s.text()
    path = write_summary(s, tmp_path / "s.json", {"extra": 1})
    data = json.loads(path.read_text())
    assert data["completed"] is False and data["failure"] == "bridge died" and data["extra"] == 1
    assert data["samples_seen"] == 20


def test_summary_of_no_samples() -> None:
    s = summarise(make_seq(), ARM, completed=False, failure="no data")
    assert s.samples_seen == 0 and math.isnan(s.goal_position_error_mm)
