"""The ``kinematics`` command-line tool: in-process through main(), and the installed executable."""

from __future__ import annotations

import json
import math
import os
import subprocess
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from arm_description import kinematics as kin
from arm_description import kinematics_cli
from arm_description import trajectory as tr
from arm_description import trajectory_file as tf
from arm_description.params import load_arm


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, Any, str]:
    code = kinematics_cli.main(list(argv))
    out, err = capsys.readouterr()
    return code, (json.loads(out) if code == 0 else out), err


def test_fk(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run(capsys, "fk", "--theta", "0", "-5.79", "-62.46", "-19.25")
    assert code == 0 and err == ""
    arm = load_arm()
    theta = np.radians([0, -5.79, -62.46, -19.25])
    xyz, _ = kin.fk(theta, arm)
    np.testing.assert_allclose(out["xyz"], xyz, atol=1e-12)
    np.testing.assert_allclose(out["T"], kin.fk_transform(theta, arm), atol=1e-12)
    assert out["pitch_deg"] == pytest.approx(-87.5, abs=1e-12)
    assert out["within_limits"] is True


def test_ik_of_the_paper_goal(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "ik", "--xyz", "0", "0.73", "0.35", "--pitch", "-4")
    assert code == 0
    np.testing.assert_allclose(out["theta_deg"], (-90.0, 76.69, -32.94, -47.74), atol=0.01)
    np.testing.assert_allclose(np.degrees(out["theta_rad"]), out["theta_deg"], atol=1e-9)
    assert out["elbow"] == "up" and out["fk_error_m"] < 1e-12
    code, down, _ = run(capsys, "ik", "--xyz", "0", "0.73", "0.35", "--pitch", "-4", "--elbow", "down")
    assert code == 0 and down["theta_deg"][2] == pytest.approx(32.94, abs=0.01)


def test_plan_default_is_the_papers_move(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    out_file = tmp_path / "planned.csv"
    code, out, _ = run(capsys, "plan", "--out", str(out_file))
    assert code == 0
    assert out["paper_move"] is True and out["samples"] == 81 and out["duration"] == pytest.approx(3.2)
    assert out["start_error_m"] < 1e-9 and out["goal_error_m"] < 1e-9
    np.testing.assert_allclose(out["start_theta_deg"], (0.0, -5.79, -62.46, -19.25), atol=0.01)
    np.testing.assert_allclose(out["goal_theta_deg"], (-90.0, 76.69, -32.94, -47.74), atol=0.01)
    assert out["out"] == str(out_file)
    traj = tf.load_trajectory(out_file)
    ref = tr.plan_paper_move(load_arm())
    np.testing.assert_array_equal(traj.q, ref.q)
    np.testing.assert_array_equal(traj.qdd, ref.qdd)


def test_plan_custom_task_space_move(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(
        capsys,
        "plan",
        "--start",
        "0.3",
        "0.3",
        "0.1",
        "0",
        "--goal",
        "0.25",
        "0.45",
        "-0.1",
        "-30",
        "--duration",
        "4",
        "--dt",
        "0.04",
        "--space",
        "task",
        "--law",
        "septic",
        "--samples",
    )
    assert code == 0
    assert (out["samples"], out["space"], out["law"], out["paper_move"]) == (101, "task", "septic", False)
    assert len(out["t"]) == 101 and len(out["theta_deg"]) == 101
    assert out["goal_error_m"] < 1e-9 and abs(out["goal_pitch_error_deg"]) < 1e-9


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (
            ["ik", "--xyz", "1", "0.73", "0.35", "--pitch", "-4"],
            "error: target (1, 0.73, 0.35) m with pitch -4 deg is out of reach by 0.551319 m",
        ),
        (
            ["ik", "--xyz", "0.3", "0.02", "0", "--pitch", "-87.5", "--elbow", "down"],
            "error: target (0.3, 0.02, 0) m with pitch -87.5 deg, elbow down: "
            "joint 'shoulder': -66.7014 deg is 36.7014 deg below its lower limit",
        ),
        (
            ["fk", "--theta", "0", "0", "0", "130", "--check-limits"],
            "error: joint 'wrist': 130.0000 deg is 10.0000 deg above",
        ),
        (["plan", "--duration", "1"], "error: joint 'slew': the quintic move needs 168.7500 deg/s"),
        (
            ["plan", "--duration", "1.01"],
            "error: duration (1.01 s) must be a whole number of sample intervals",
        ),
        (["plan", "--space", "task"], "error: straight line, elbow up: joint 'elbow' would move"),
        (
            ["plan", "--out", "/nonexistent-dir/x.csv"],
            "error: cannot write the trajectory file /nonexistent-dir/x.csv",
        ),
        (["fk", "--theta", "0", "0", "0"], "error: kinematics fk: argument --theta: expected 4 arguments"),
        (
            ["fk", "--theta", "0", "0", "0", "nan"],
            "error: kinematics fk: argument --theta: must be finite, got 'nan'",
        ),
        (
            ["ik", "--xyz", "0", "0", "0"],
            "error: kinematics ik: the following arguments are required: --pitch",
        ),
        (
            ["plan", "--space", "cartesian"],
            "error: kinematics plan: argument --space: invalid choice: 'cartesian'",
        ),
        ([], "error: kinematics: the following arguments are required: command"),
        (
            ["--arm", "/nonexistent/arm.yaml", "fk", "--theta", "0", "0", "0", "0"],
            "error: arm file not found: /nonexistent/arm.yaml",
        ),
    ],
)
def test_errors_exit_2_with_a_message(
    capsys: pytest.CaptureFixture[str], argv: list[str], message: str
) -> None:
    code, out, err = run(capsys, *argv)
    assert code == 2
    assert out == ""
    assert message in err
    assert "Traceback" not in err


def test_bad_arm_file(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    bad = tmp_path / "arm.yaml"
    bad.write_text("format: armlab-arm/1\njoint_names: [slew]\n")
    code, _, err = run(capsys, "--arm", str(bad), "fk", "--theta", "0", "0", "0", "0")
    assert code == 2
    assert err.startswith(f"error: {bad}: joint_names: must be")


def test_help_exits_0(capsys: pytest.CaptureFixture[str]) -> None:
    assert kinematics_cli.main(["--help"]) == 0
    assert "fk" in capsys.readouterr().out


def test_installed_executable(ros2_exe: Callable[[str, str], str], tmp_path: Path) -> None:
    """The executable colcon installed (``ros2 run arm_description kinematics``) runs and prints JSON."""
    exe = ros2_exe("arm_description", "kinematics")
    out_file = tmp_path / "planned.csv"
    proc = subprocess.run(
        [exe, "plan", "--out", str(out_file)],
        capture_output=True,
        text=True,
        timeout=60,
        env=dict(os.environ),
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    assert summary["samples"] == 81 and summary["goal_error_m"] < 1e-9
    assert tf.load_trajectory(out_file).n_samples == 81
    bad = subprocess.run(
        [exe, "ik", "--xyz", "2", "0", "0", "--pitch", "0"],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert bad.returncode == 2
    assert bad.stderr.startswith("error: target (2, 0, 0) m with pitch 0 deg is out of reach by")
    assert math.isfinite(float(bad.stderr.split("out of reach by ")[1].split(" m")[0]))
