"""Known truth for motor coordinates: belt-driven joints modelled on the angles their motors drive.

The elbow and wrist motors drive absolute link angles q3 = th2+th3, q4 = th2+th3+th4 (docs/DESIGN.md
section 2); the potentiometers read the DH angles th. Data are simulated with Table 2's linear
models acting on q (each motor moves its own absolute angle), then read back as th.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from arm_dbm_model.feedforward import FeedforwardPlanner, clamp_start, feedforward_sequence
from arm_dbm_model.identify_cli import main
from arm_dbm_model.models_io import ModelFileError, ModelSet, load_models, models_from_dict, save_models
from arm_dbm_model.prbs import prbs_multilevel
from arm_dbm_model.synthetic import table2
from arm_dbm_model.tf import TransferFunction
from arm_description.kinematics import motor_angles, theta_from_motor_angles

JOINTS = ("slew", "shoulder", "elbow", "wrist")
TRUE = table2()
Q0 = np.array([0.0, 10.0, -40.0, -60.0])  # operating point, motor angles (deg)


def coupled_data(n: int = 2000, seed: int = 5) -> tuple[np.ndarray, np.ndarray]:
    """U [n+10, 4] (10 samples at rest, then multi-level PRBS on all joints) and the DH angles [.., 4]."""
    u = np.zeros((n + 10, 4))
    for c in range(4):
        u[10:, c] = prbs_multilevel(n, [-40.0, -20.0, 20.0, 40.0], clock=4, seed=seed + c)
    q = np.stack([Q0[c] + TRUE[j].simulate(u[:, c]) for c, j in enumerate(JOINTS)], axis=1)
    return u, theta_from_motor_angles(q)


def write_csv(path: Path, u: np.ndarray, y: np.ndarray) -> None:
    cols = [f"u_{j}" for j in JOINTS] + [f"y_{j}" for j in JOINTS]
    rows = np.concatenate([u, y], axis=1)
    lines = [",".join(repr(float(v)) for v in r) for r in rows]
    path.write_text(",".join(cols) + "\n" + "\n".join(lines) + "\n")


def test_motor_coordinates_recover_the_coupled_plant_and_joint_coordinates_do_not(tmp_path: Path) -> None:
    """In motor coordinates every joint's Table 2 model comes back; in DH angles the coupling spoils it."""
    u, theta = coupled_data()
    csv = tmp_path / "d.csv"
    write_csv(csv, u, theta)
    for joint in JOINTS:
        n, m, d = TRUE[joint].structure
        assert main([str(csv), "--out", str(tmp_path / f"m_{joint}.yaml"), "--coordinates", "motor",
                     "--structure", str(n), str(m), str(d)]) == 0
    assert main([str(csv), "--out", str(tmp_path / "j.yaml"), "--structure", "2", "1", "1"]) == 0
    ms = load_models(tmp_path / "m_wrist.yaml")
    assert ms.coordinates == "motor"
    for joint in JOINTS:
        est = load_models(tmp_path / f"m_{joint}.yaml").model(joint)
        assert isinstance(est, TransferFunction)  # the default kind is the linear model
        err = np.max(np.abs(est.theta - TRUE[joint].theta) / np.abs(TRUE[joint].theta))
        assert err < 0.02, (joint, err)
    # Read as DH angles, the wrist's output carries the shoulder's and elbow's motion: a poor fit.
    rt2_joint = load_models(tmp_path / "j.yaml").joints["wrist"].linear_stats["rt2"]
    rt2_motor = load_models(tmp_path / "m_wrist.yaml").joints["wrist"].linear_stats["rt2"]
    assert rt2_motor > 0.999 and rt2_joint < 0.9, (rt2_motor, rt2_joint)


def test_motor_coordinates_need_all_four_joints(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """--coordinates motor on a subset of joints is a usage error naming the joints."""
    u, theta = coupled_data(n=200)
    csv = tmp_path / "d.csv"
    write_csv(csv, u, theta)
    assert main([str(csv), "--out", str(tmp_path / "m.yaml"), "--coordinates", "motor",
                 "--joints", "elbow,wrist"]) == 2
    assert "needs all of" in capsys.readouterr().err
    assert not (tmp_path / "m.yaml").exists()


def test_models_file_coordinates_round_trip_and_refusals(tmp_path: Path) -> None:
    """The key is written only for motor files, read back, and bad values or subsets are refused."""
    ms = load_models()
    assert ms.coordinates == "joint"
    motor = ModelSet(ms.joints, ms.sample_time, form=ms.form, coordinates="motor")
    save_models(motor, tmp_path / "m.yaml")
    assert "coordinates: motor" in (tmp_path / "m.yaml").read_text()
    assert load_models(tmp_path / "m.yaml").coordinates == "motor"
    save_models(ms, tmp_path / "j.yaml")
    assert "coordinates" not in (tmp_path / "j.yaml").read_text()
    base = {"joints": {"slew": {"linear": {"structure": [1, 1, 1], "a": [-1.0], "b": [0.1]}}}}
    with pytest.raises(ModelFileError, match="coordinates: expected one of"):
        models_from_dict({**base, "coordinates": "cartesian"})
    with pytest.raises(ModelFileError, match="motor needs models for all of"):
        models_from_dict({**base, "coordinates": "motor"})


def test_feedforward_in_motor_coordinates_inverts_the_motor_angles(tmp_path: Path) -> None:
    """Invert-then-simulate: the inputs drive each motor angle along the plan's q within 1e-9 deg.

    The node cannot act before the plan arrives, so its first delta target samples are the start
    (clamp_start); the offline inverse (compare --recompute) gives the node's inputs.
    """
    ms = load_models()
    motor = ModelSet(ms.joints, ms.sample_time, form="deviation", coordinates="motor")
    path = tmp_path / "m.yaml"
    save_models(motor, path)
    t = np.arange(81) * 0.04
    s = t / t[-1]
    blend = 10 * s**3 - 15 * s**4 + 6 * s**5
    start = np.radians([0.0, -5.79, -62.46, -19.25])
    goal = np.radians([-40.0, 30.0, -45.0, -30.0])
    plan = start + np.outer(blend, goal - start)
    planner = FeedforwardPlanner(motor)
    table = planner.set_plan(JOINTS, t, plan)
    q_deg = motor_angles(np.degrees(plan))
    u_off, info = feedforward_sequence(np.degrees(plan), path, joints=JOINTS)
    assert info["coordinates"] == "motor"
    for c, j in enumerate(JOINTS):
        lin = TRUE[j]
        x = lin.simulate(table.u[: t.size, c])
        target = clamp_start(q_deg[:, c], lin.structure[2]) - q_deg[0, c]
        np.testing.assert_allclose(x, target, atol=1e-9, err_msg=j)
    np.testing.assert_allclose(u_off, table.u[: t.size], atol=1e-9)
