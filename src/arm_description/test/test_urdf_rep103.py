"""The installed REP 103 URDF: equal to the generator's output, and eq. (1) in Pinocchio."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from arm_description import frames
from arm_description import kinematics as kin
from arm_description.params import ArmParams, load_arm
from arm_description.urdf import INSTALLED_URDF, generate_urdf, installed_urdf_path, robot_description

PKG = Path(__file__).resolve().parents[1]
N_RANDOM = 500


@pytest.fixture(scope="module")
def arm() -> ArmParams:
    return load_arm()


@pytest.fixture(scope="module")
def installed() -> Path:
    path = installed_urdf_path()
    assert path is not None, "share/arm_description/urdf/armlab_arm.urdf is not installed (make build)"
    return path


@pytest.fixture(scope="module")
def model(installed: Path) -> pin.Model:
    return pin.buildModelFromUrdf(str(installed))


def _thetas(n: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-math.pi, math.pi, size=(n, 4))


def test_installed_and_checked_in_urdf_equal_the_generators_output(arm: ArmParams, installed: Path) -> None:
    expected = generate_urdf(arm, rep103=True)
    assert installed.read_text(encoding="utf-8") == expected
    assert (PKG / INSTALLED_URDF).read_text(encoding="utf-8") == expected
    assert robot_description()[0] == expected


def test_rep103_rotation_is_z_up_and_right_handed() -> None:
    R = frames.R_REP103
    np.testing.assert_allclose(R @ [0.0, 1.0, 0.0], [0.0, 0.0, 1.0], atol=0)  # paper up -> Z up
    np.testing.assert_allclose(R @ [1.0, 0.0, 0.0], [1.0, 0.0, 0.0], atol=0)  # forward stays X
    assert np.linalg.det(R) == pytest.approx(1.0)
    np.testing.assert_allclose(frames.quaternion_matrix(frames.quaternion_from_rpy(frames.PAPER_FRAME_ROLL,
                                                                                   0, 0)), R, atol=1e-15)


def test_installed_urdf_tool_frame_is_eq1_up_to_the_rep103_rotation(arm: ArmParams, model: pin.Model) -> None:
    data = model.createData()
    tool = model.getFrameId(frames.TOOL_FRAME)
    paper = model.getFrameId(frames.PAPER_FRAME)
    assert model.nq == 4 and [model.names[i] for i in range(1, 5)] == ["slew", "shoulder", "elbow", "wrist"]
    worst = 0.0
    for theta in _thetas(N_RANDOM, 11):
        pin.framesForwardKinematics(model, data, theta)
        expected = kin.fk_transform(theta, arm)  # eq. (1), paper frame
        got = data.oMf[tool].homogeneous
        worst = max(worst, float(np.abs(got[:3, :3] - frames.R_REP103 @ expected[:3, :3]).max()),
                    float(np.abs(got[:3, 3] - frames.R_REP103 @ expected[:3, 3]).max()))
        # and in the named paper frame, eq. (1) exactly
        in_paper = data.oMf[paper].inverse() * data.oMf[tool]
        worst = max(worst, float(np.abs(in_paper.homogeneous - expected).max()))
    assert worst < 1e-12


def test_the_up_axis_of_the_base_is_z(arm: ArmParams, model: pin.Model) -> None:
    """At θ = 0 the arm points along +X at the shoulder height: tool at (a2+a3+a4, 0, d) in base_link."""
    data = model.createData()
    pin.framesForwardKinematics(model, data, np.zeros(4))
    np.testing.assert_allclose(data.oMf[model.getFrameId("tool0")].translation,
                               [arm.a2 + arm.a3 + arm.a4, 0.0, arm.d], atol=1e-15)


def test_gravity_minus_z_in_base_link_gives_the_paper_models_torques(arm: ArmParams,
                                                                     model: pin.Model) -> None:
    """The REP 103 model with g along -Z has the Y-up model's inverse dynamics (same tree, rotated)."""
    ref = pin.buildModelFromXML(generate_urdf(arm))
    ref.gravity = pin.Motion(np.array([0.0, -arm.gravity, 0.0]), np.zeros(3))
    model.gravity = pin.Motion(np.array([0.0, 0.0, -arm.gravity]), np.zeros(3))
    d1, d2 = ref.createData(), model.createData()
    rng = np.random.default_rng(5)
    for _ in range(50):
        q, v, a = (rng.uniform(-2, 2, 4) for _ in range(3))
        np.testing.assert_allclose(pin.rnea(model, d2, q, v, a), pin.rnea(ref, d1, q, v, a), atol=1e-10)


def test_frames_transforms_equal_pinocchios_link_frames(arm: ArmParams, model: pin.Model) -> None:
    data = model.createData()
    static = frames.static_transforms(arm)
    for theta in _thetas(200, 12):
        pin.framesForwardKinematics(model, data, theta)
        tree = static + frames.link_transforms(theta, arm)
        for name in frames.frame_names(arm)[1:]:
            np.testing.assert_allclose(frames.chain_matrix(tree, name),
                                       data.oMf[model.getFrameId(name)].homogeneous, atol=1e-12)
        np.testing.assert_allclose(frames.chain_matrix(tree, "tool0", frames.PAPER_FRAME),
                                   kin.fk_transform(theta, arm), atol=1e-12)


def test_link_transforms_take_any_joint_order_and_name_bad_input(arm: ArmParams) -> None:
    theta = np.array([0.3, -0.2, 0.5, 1.1])
    a = frames.link_transforms(theta, arm)
    b = frames.link_transforms(theta[[3, 1, 0, 2]], arm, ["wrist", "shoulder", "slew", "elbow"])
    assert a == b
    with pytest.raises(ValueError, match="elbow missing"):
        frames.link_transforms([0, 0, 0], arm, ["slew", "shoulder", "wrist"])
    with pytest.raises(ValueError, match="3 angles for 4"):
        frames.link_transforms([0, 0, 0], arm)
    with pytest.raises(ValueError, match="non-finite angle of shoulder"):
        frames.link_transforms([0, math.nan, 0, 0], arm)
    with pytest.raises(ValueError, match="no parent transform"):
        frames.chain_matrix(a, "tool0")


def test_robot_description_names_a_bad_file(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="cannot be read"):
        robot_description(tmp_path / "missing.urdf")
    (tmp_path / "x.urdf").write_text("hello")
    with pytest.raises(ValueError, match="not a URDF"):
        robot_description(tmp_path / "x.urdf")
    assert robot_description(None, env={"AMENT_PREFIX_PATH": ""})[1].startswith("generated")
