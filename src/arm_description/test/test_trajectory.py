"""Trajectory planning (the paper's move, laws, limits, task-space lines) and the trajectory file."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from arm_description import kinematics as kin
from arm_description import timelaw as tl
from arm_description import trajectory as tr
from arm_description import trajectory_file as tf
from arm_description.params import ArmParams, JointLimit, load_arm

PAPER_POINTS = ((0.3, 0.02, 0.0), (0.0, 0.73, 0.35))


@pytest.fixture(scope="module")
def arm() -> ArmParams:
    return load_arm()


@pytest.fixture(scope="module")
def paper(arm: ArmParams) -> tr.Trajectory:
    return tr.plan_paper_move(arm)


# ----------------------------------------------------------------------------- the paper's move


def test_paper_move_samples_and_endpoints(arm: ArmParams, paper: tr.Trajectory) -> None:
    assert paper.n_samples == len(paper) == 81
    np.testing.assert_allclose(paper.t, np.arange(81) * 0.04, atol=1e-15)
    assert paper.duration == pytest.approx(3.2, abs=1e-12)
    assert paper.dt == pytest.approx(arm.sample_time, abs=1e-15)
    assert paper.joint_names == ("slew", "shoulder", "elbow", "wrist")
    xyz, pitch = paper.tool_path(arm)
    assert np.linalg.norm(xyz[0] - PAPER_POINTS[0]) < 1e-9
    assert np.linalg.norm(xyz[-1] - PAPER_POINTS[1]) < 1e-9
    assert math.degrees(pitch[0]) == pytest.approx(-87.5, abs=1e-9)
    assert math.degrees(pitch[-1]) == pytest.approx(-4.0, abs=1e-9)
    for k in (0, -1):  # at rest at both ends
        np.testing.assert_array_equal(paper.qd[k], 0.0)
        np.testing.assert_allclose(paper.qdd[k], 0.0, atol=1e-15)


def test_paper_move_ranges_as_design_section_4(paper: tr.Trajectory) -> None:
    deg = np.degrees(paper.q)
    np.testing.assert_allclose(deg[0], (0.0, -5.79, -62.46, -19.25), atol=0.01)
    np.testing.assert_allclose(deg[-1], (-90.0, 76.69, -32.94, -47.74), atol=0.01)
    lo, hi = deg.min(axis=0), deg.max(axis=0)
    np.testing.assert_allclose(lo, (-90.0, -5.8, -62.5, -47.7), atol=0.05)
    np.testing.assert_allclose(hi, (0.0, 76.7, -32.9, -19.2), atol=0.05)
    assert np.all(deg[:, 2] < 0.0)  # elbow up all the way: no flip
    assert np.all(np.diff(deg, axis=0) * np.sign(deg[-1] - deg[0]) >= 0.0)  # monotone per joint
    assert paper.meta["space"] == "joint" and paper.meta["law"] == "quintic" and paper.meta["elbow"] == "up"


def test_paper_move_is_the_quintic_between_the_ik_solutions(arm: ArmParams, paper: tr.Trajectory) -> None:
    th0 = kin.ik(PAPER_POINTS[0], math.radians(-87.5), arm)
    th1 = kin.ik(PAPER_POINTS[1], math.radians(-4.0), arm)
    T = 3.2
    tau = paper.t / T
    d = th1 - th0
    np.testing.assert_allclose(paper.q, th0 + np.outer(10 * tau**3 - 15 * tau**4 + 6 * tau**5, d), atol=1e-15)
    np.testing.assert_allclose(
        paper.qd, np.outer((30 * tau**2 - 60 * tau**3 + 30 * tau**4) / T, d), atol=1e-14
    )
    np.testing.assert_allclose(
        paper.qdd, np.outer((60 * tau - 180 * tau**2 + 120 * tau**3) / T**2, d), atol=1e-14
    )
    q, qd, _qdd = paper.motor()
    np.testing.assert_allclose(q, kin.motor_angles(paper.q))
    np.testing.assert_allclose(qd[:, 3], paper.qd[:, 1:].sum(axis=1))


@pytest.mark.parametrize("law", sorted(tr.LAWS))
def test_rates_are_the_derivatives_of_the_positions(arm: ArmParams, law: str) -> None:
    """Velocities and accelerations against central differences of a finely sampled plan."""
    th0, th1 = np.radians([0.0, 10, -40, 5]), np.radians([60.0, 40, -20, -30])
    fine = tr.plan_joint(th0, th1, 2.0, 1e-4, arm=arm, law=law)
    h = 1e-4
    fd_v = (fine.q[2:] - fine.q[:-2]) / (2 * h)
    fd_a = (fine.qd[2:] - fine.qd[:-2]) / (2 * h)
    np.testing.assert_allclose(fine.qd[1:-1], fd_v, atol=1e-6)
    np.testing.assert_allclose(fine.qdd[1:-1], fd_a, atol=1e-5)
    np.testing.assert_allclose(fine.qd[[0, -1]], 0.0, atol=1e-15)
    if law != "cubic":
        np.testing.assert_allclose(fine.qdd[[0, -1]], 0.0, atol=1e-12)
    # The declared peak of s' is the real one (the velocity-limit check relies on it).
    tl = tr.LAWS[law]
    tau = np.linspace(0, 1, 100001)
    assert float(tl.ds(tau).max()) == pytest.approx(tl.peak_ds, rel=1e-9)
    assert np.all(np.diff(tl.s(tau)) >= -1e-13)  # monotone (up to rounding)


@pytest.mark.parametrize(
    ("duration", "dt", "n"), [(3.2, 0.04, 81), (1.0, 0.1, 11), (0.04, 0.04, 2), (2.0, 0.001, 2001)]
)
def test_sample_count(arm: ArmParams, duration: float, dt: float, n: int) -> None:
    traj = tr.plan_joint_quintic(np.zeros(4), np.radians([1.0, 1.0, 1.0, 1.0]), duration, dt, arm=arm)
    assert traj.n_samples == n == round(duration / dt) + 1
    assert traj.t[-1] == pytest.approx(duration, abs=1e-12)


@pytest.mark.parametrize(
    ("duration", "dt", "match"),
    [
        (1.0, 0.3, "whole number of sample intervals"),
        (0.0, 0.04, "duration: must be a finite number > 0"),
        (float("nan"), 0.04, "duration: must be a finite number > 0"),
        (1.0, -0.04, "dt: must be a finite number > 0"),
        (0.01, 0.04, "at least one sample interval"),
    ],
)
def test_bad_timing_is_refused(arm: ArmParams, duration: float, dt: float, match: str) -> None:
    with pytest.raises(tr.PlanError, match=match):
        tr.plan_joint_quintic(np.zeros(4), np.zeros(4), duration, dt, arm=arm)


def test_bad_law_space_and_elbow(arm: ArmParams) -> None:
    with pytest.raises(
        tr.PlanError, match=r"law: must be one of \['cubic', 'quintic', 'septic'\], got 'linear'"
    ):
        tr.plan_joint(np.zeros(4), np.zeros(4), 1.0, 0.1, arm=arm, law="linear")
    with pytest.raises(tr.PlanError, match="space: must be one of"):
        tr.plan_paper_move(arm, space="cartesian")
    with pytest.raises(tr.PlanError, match="elbow: must be one of"):
        tr.plan_paper_move(arm, elbow="left")
    with pytest.raises(tr.PlanError, match="start_theta: expected 4 finite"):
        tr.plan_joint([0.0, 0.0, float("nan"), 0.0], np.zeros(4), 1.0, 0.1, arm=arm)


# ----------------------------------------------------------------------------- limits before planning


@pytest.fixture
def no_sampling(monkeypatch: pytest.MonkeyPatch) -> None:
    """Make producing any sample an error: the checks must refuse the move before that."""

    def boom(t: np.ndarray) -> np.ndarray:
        raise AssertionError("a sample was produced before the limits were checked")

    for name, law in list(tr.LAWS.items()):
        monkeypatch.setitem(tr.LAWS, name, tl.TimeLaw(name, boom, boom, boom, law.peak_ds))


def test_goal_beyond_a_position_limit_is_refused_before_sampling(arm: ArmParams, no_sampling: None) -> None:
    goal = np.radians([0.0, 0.0, -155.0, 0.0])
    with pytest.raises(tr.PlanError) as info:
        tr.plan_joint_quintic(np.zeros(4), goal, 3.2, 0.04, arm=arm)
    err = info.value
    assert (err.kind, err.joint, err.time) == ("position", "elbow", 3.2)
    assert math.degrees(err.amount or 0.0) == pytest.approx(5.0, abs=1e-9)
    assert "goal (t = 3.2 s): joint 'elbow': -155.0000 deg is 5.0000 deg below its lower limit" in str(err)


def test_start_beyond_a_position_limit_is_refused(arm: ArmParams, no_sampling: None) -> None:
    with pytest.raises(
        tr.PlanError, match=r"start \(t = 0 s\): joint 'slew': 175.0000 deg is 5.0000 deg above"
    ):
        tr.plan_joint_quintic(np.radians([175.0, 0, 0, 0]), np.zeros(4), 3.2, 0.04, arm=arm)


def test_too_fast_a_move_is_refused_before_sampling(arm: ArmParams, no_sampling: None) -> None:
    with pytest.raises(tr.PlanError) as info:
        tr.plan_pose_move(
            tr.PAPER_START.xyz, tr.PAPER_START.pitch, tr.PAPER_GOAL.xyz, tr.PAPER_GOAL.pitch, 1.0, 0.04, arm
        )
    err = info.value
    # Slew: 90 deg in 1 s with the quintic's peak 15/8 -> 168.75 deg/s against 120 deg/s.
    assert (err.kind, err.joint, err.time) == ("velocity", "slew", 0.5)
    assert math.degrees(err.amount or 0.0) == pytest.approx(90 * 15 / 8 - 120, abs=1e-9)
    assert "168.7500 deg/s at t = 0.5 s, 48.7500 deg/s above its velocity limit 120 deg/s" in str(err)
    assert "at least 1.406 s" in str(err)


def test_unreachable_goal_is_refused_with_its_distance(arm: ArmParams, no_sampling: None) -> None:
    with pytest.raises(tr.PlanError) as info:
        tr.plan_pose_move(tr.PAPER_START.xyz, tr.PAPER_START.pitch, (0.0, 1.2, 0.35), 0.0, 3.2, 0.04, arm)
    err = info.value
    with pytest.raises(kin.UnreachableError) as direct:
        kin.ik((0.0, 1.2, 0.35), 0.0, arm)
    assert err.kind == "reach"
    assert err.amount == pytest.approx(direct.value.distance_out_of_reach, abs=1e-15)
    assert (
        f"goal (t = 3.2 s): target (0, 1.2, 0.35) m with pitch 0 deg is out of reach by {err.amount:.6g} m"
        in str(err)
    )
    assert isinstance(err, ValueError)


# ----------------------------------------------------------------------------- task-space lines


def test_task_space_line_of_the_paper_poses(arm: ArmParams) -> None:
    traj = tr.plan_pose_move(
        tr.PAPER_START.xyz,
        tr.PAPER_START.pitch,
        tr.PAPER_GOAL.xyz,
        tr.PAPER_GOAL.pitch,
        8.0,
        0.04,
        arm,
        space="task",
    )
    assert traj.n_samples == 201 and traj.meta["space"] == "task"
    p0, p1 = np.array(PAPER_POINTS[0]), np.array(PAPER_POINTS[1])
    xyz, pitch = traj.tool_path(arm)
    s = np.clip((xyz - p0) @ (p1 - p0) / ((p1 - p0) @ (p1 - p0)), 0, 1)
    np.testing.assert_allclose(xyz, p0 + np.outer(s, p1 - p0), atol=1e-12)  # on the straight segment
    np.testing.assert_allclose(
        pitch, tr.PAPER_START.pitch + s * (tr.PAPER_GOAL.pitch - tr.PAPER_START.pitch), atol=1e-12
    )
    assert np.linalg.norm(xyz[0] - p0) < 1e-9 and np.linalg.norm(xyz[-1] - p1) < 1e-9
    assert np.all(traj.q[:, 2] < 0)  # the elbow-up branch throughout
    # docs/DESIGN.md section 4: the straight line folds the elbow to about -140 deg.
    assert math.degrees(traj.q[:, 2].min()) == pytest.approx(-140.0, abs=0.5)
    # The joint rates map to the task-space rates of the line: J θ' = x'.
    tau = traj.t / 8.0
    sd = 30 * tau**2 * (1 - tau) ** 2 / 8.0
    for k in range(traj.n_samples):
        xd = kin.task_jacobian(traj.q[k], arm) @ traj.qd[k]
        np.testing.assert_allclose(xd[:3], sd[k] * (p1 - p0), atol=1e-12)
        assert xd[3] == pytest.approx(sd[k] * (tr.PAPER_GOAL.pitch - tr.PAPER_START.pitch), abs=1e-12)


def test_task_space_accelerations_match_finite_differences(arm: ArmParams) -> None:
    a = tr.plan_pose_move((0.3, 0.3, 0.1), 0.0, (0.25, 0.45, -0.1), -0.5, 4.0, 0.001, arm, space="task")
    h = 0.001
    np.testing.assert_allclose(a.qd[1:-1], (a.q[2:] - a.q[:-2]) / (2 * h), atol=1e-5)
    np.testing.assert_allclose(a.qdd[1:-1], (a.qd[2:] - a.qd[:-2]) / (2 * h), atol=1e-4)


def test_task_space_paper_line_in_3_2_s_is_too_fast_for_the_elbow(arm: ArmParams) -> None:
    with pytest.raises(tr.PlanError) as info:
        tr.plan_paper_move(arm, space="task")
    assert info.value.joint == "elbow" and info.value.kind == "velocity"
    assert "above its velocity limit 60 deg/s" in str(info.value)


def _wide(arm: ArmParams, speed_deg_s: float = 1e7) -> ArmParams:
    """Return the arm with (almost) no joint limits, to test the reach and branch checks on their own."""
    lim = JointLimit(-math.radians(179.9), math.radians(179.9), math.radians(speed_deg_s))
    return dataclasses.replace(arm, limits=(lim,) * 4)


@pytest.mark.parametrize(
    ("start", "goal", "too_far"),
    [
        # The wrist point passes through the shoulder (inside |a2 - a3|).
        (((0.20, 0.385, 0.0), 0.0), ((0.10, 0.385, 0.0), 0.0), False),
        # The pitch turns through 180 deg while the wrist is near full reach: the middle is too far.
        (((0.42, 0.535, 0.0), math.pi / 2), ((0.42, 0.235, 0.0), 1.5 * math.pi), True),
    ],
)
def test_task_space_line_leaving_the_workspace_is_refused(
    arm: ArmParams,
    start: tuple,
    goal: tuple,  # type: ignore[type-arg]
    too_far: bool,
) -> None:
    wide = _wide(arm)
    kin.ik(start[0], start[1], wide), kin.ik(goal[0], goal[1], wide)  # both ends are reachable
    with pytest.raises(tr.PlanError) as info:
        tr.plan_pose_move(start[0], start[1], goal[0], goal[1], 4.0, 0.04, wide, space="task")
    err = info.value
    assert err.kind == "reach"
    assert 0.0 < (err.time or 0.0) < 4.0
    assert "straight line at s = " in str(err) and "out of reach by" in str(err)
    assert ("the arm reaches at most" in str(err)) is too_far
    # The reported point really is out of reach, by the reported distance.
    s = float(str(err).split("straight line at s = ")[1].split(" ")[0])
    p = np.array(start[0]) + s * (np.array(goal[0]) - np.array(start[0]))
    with pytest.raises(kin.UnreachableError) as direct:
        kin.ik(p, start[1] + s * (goal[1] - start[1]), wide)
    assert direct.value.distance_out_of_reach == pytest.approx(err.amount, rel=1e-3)
    # In joint space the same move is fine.
    tr.plan_pose_move(start[0], start[1], goal[0], goal[1], 4.0, 0.04, wide, space="joint")


def test_task_space_line_through_the_slew_axis_is_refused(arm: ArmParams) -> None:
    """Crossing the slew axis flips θ1 by 180 deg: refused as a branch flip naming the slew."""
    with pytest.raises(tr.PlanError) as info:
        tr.plan_pose_move(
            (0.05, 0.7, 0.0),
            math.pi / 2,
            (-0.05, 0.7, 0.0),
            math.pi / 2,
            4.0,
            0.04,
            _wide(arm, 1000.0),
            space="task",
        )
    err = info.value
    assert (err.kind, err.joint) == ("branch", "slew")
    assert err.time == pytest.approx(2.0, abs=0.04)
    assert "joint 'slew' would move 180.0000 deg between t = " in str(err)
    # Passing close by is refused too, as too fast for the slew, with the shipped limits.
    with pytest.raises(tr.PlanError) as near:
        tr.plan_pose_move(
            (0.05, 0.7, 0.0), math.pi / 2, (-0.03, 0.7, -0.02), math.pi / 2, 4.0, 0.04, arm, space="task"
        )
    assert (near.value.kind, near.value.joint) == ("velocity", "slew")


# ----------------------------------------------------------------------------- the dataclass


def test_trajectory_validates_and_freezes() -> None:
    t = np.arange(3, dtype=np.float64) * 0.1
    z = np.zeros((3, 4))
    traj = tr.Trajectory(t=t, q=z, qd=z, qdd=z)
    with pytest.raises(ValueError, match="read-only"):
        traj.q[0, 0] = 1.0
    with pytest.raises(ValueError, match=r"Trajectory.qd: expected shape \(3, 4\), got \(3, 3\)"):
        tr.Trajectory(t=t, q=z, qd=np.zeros((3, 3)), qdd=z)
    with pytest.raises(ValueError, match="must increase strictly"):
        tr.Trajectory(t=np.array([0.0, 0.1, 0.1]), q=z, qd=z, qdd=z)
    bad = z.copy()
    bad[1, 2] = np.inf
    with pytest.raises(ValueError, match=r"Trajectory\.qdd: non-finite value at sample 1"):
        tr.Trajectory(t=t, q=z, qd=z, qdd=bad)


# ----------------------------------------------------------------------------- the file


def test_file_round_trip_is_exact(tmp_path: Path, paper: tr.Trajectory) -> None:
    path = tf.save_trajectory(paper, tmp_path / "planned.csv")
    text = path.read_text()
    assert text.startswith("# format: armlab-trajectory/1\n")
    assert "time,slew_position,slew_velocity,slew_acceleration,shoulder_position" in text
    back = tf.load_trajectory(path)
    for name in ("t", "q", "qd", "qdd"):
        np.testing.assert_array_equal(getattr(back, name), getattr(paper, name))
    assert back.meta["space"] == "joint" and back.meta["law"] == "quintic"
    assert back.meta["start_pose"] == paper.meta["start_pose"]
    # Readable by a plain CSV reader too (comment lines skipped, one header row).
    n_comments = sum(1 for line in text.splitlines() if line.startswith("#"))
    data = np.loadtxt(path, delimiter=",", skiprows=n_comments + 1)
    assert data.shape == (81, 13)
    np.testing.assert_array_equal(data[:, 0], paper.t)
    np.testing.assert_array_equal(data[:, 1::3], paper.q)


def _good_text(paper: tr.Trajectory) -> str:
    return tf.dumps_trajectory(paper)


def _lines(text: str) -> list[str]:
    return text.splitlines()


@pytest.mark.parametrize(
    ("mutate", "match"),
    [
        (lambda ls: ls[1:], r"expected a '# format: armlab-trajectory/1' line before the header"),
        (lambda ls: [ls[0].replace("/1", "/9"), *ls[1:]], r"got format 'armlab-trajectory/9'"),
        (
            lambda ls: [x.replace("slew_velocity", "slew_speed") for x in ls],
            r"missing \['slew_velocity'\], unexpected \['slew_speed'\]",
        ),
        (
            lambda ls: [
                x.replace("slew_velocity,slew_acceleration", "slew_acceleration,slew_velocity") for x in ls
            ],
            "header columns out of order",
        ),
        (lambda ls: [*ls[:-1], ls[-1].rsplit(",", 1)[0]], r"line \d+: expected 13 values, got 12"),
        (
            lambda ls: [*ls[:-1], ls[-1].replace(ls[-1].split(",")[1], "abc", 1)],
            r"column slew_position: not a number: 'abc'",
        ),
        (
            lambda ls: [*ls[:-1], "3.24," + ",".join(["nan"] * 12)],
            r"column slew_position: must be finite, got 'nan'",
        ),
        (lambda ls: [*ls[:-1], "0.04" + ls[-1][ls[-1].index(",") :]], r"column time: 0.04 does not increase"),
        (
            lambda ls: [x for x in ls if x.startswith("#") or x.startswith("time")],
            "no samples after the header",
        ),
        (lambda ls: [x for x in ls if x.startswith("#")], "no header row"),
    ],
)
def test_bad_trajectory_files_are_refused(  # type: ignore[no-untyped-def]
        tmp_path: Path, paper: tr.Trajectory, mutate, match: str) -> None:
    path = tmp_path / "bad.csv"
    path.write_text("\n".join(mutate(_lines(_good_text(paper)))) + "\n")
    with pytest.raises(tf.TrajectoryFileError, match=match) as info:
        tf.load_trajectory(path)
    assert str(path) in str(info.value)


def test_unreadable_trajectory_files(tmp_path: Path) -> None:
    with pytest.raises(tf.TrajectoryFileError, match="trajectory file not found"):
        tf.load_trajectory(tmp_path / "missing.csv")
    with pytest.raises(tf.TrajectoryFileError, match="cannot be read"):
        tf.load_trajectory(tmp_path)
    binary = tmp_path / "binary.csv"
    binary.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(tf.TrajectoryFileError, match="cannot be read"):
        tf.load_trajectory(binary)
