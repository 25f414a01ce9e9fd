"""Kinematics (eq. (1), Jacobian, IK, motor maps) against closed forms and Pinocchio."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from arm_description import kinematics as kin
from arm_description.params import ArmParams, load_arm
from arm_description.urdf import generate_urdf

N_RANDOM = 1000


@pytest.fixture(scope="module")
def arm() -> ArmParams:
    return load_arm()


@pytest.fixture(scope="module")
def model(arm: ArmParams) -> pin.Model:
    m = pin.buildModelFromXML(generate_urdf(arm))
    m.gravity = pin.Motion(np.array([0.0, -arm.gravity, 0.0]), np.zeros(3))
    return m


def _random_thetas(n: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-math.pi, math.pi, size=(n, 4))


def _eq1(theta: np.ndarray, arm: ArmParams) -> np.ndarray:
    """Eq. (1) typed in independently of kinematics.py (the matrix as the paper prints it)."""
    t1, t2, t3, t4 = theta
    C1, S1 = math.cos(t1), math.sin(t1)
    C2, S2 = math.cos(t2), math.sin(t2)
    C23, S23 = math.cos(t2 + t3), math.sin(t2 + t3)
    C234, S234 = math.cos(t2 + t3 + t4), math.sin(t2 + t3 + t4)
    a2, a3, a4, d = arm.a2, arm.a3, arm.a4, arm.d
    return np.array(
        [
            [C1 * C234, -C1 * S234, S1, (a2 * C2 + a3 * C23 + a4 * C234) * C1],
            [S234, C234, 0, (a2 * S2 + a3 * S23 + a4 * S234) + d],
            [-S1 * C234, S1 * S234, C1, -(a2 * C2 + a3 * C23 + a4 * C234) * S1],
            [0, 0, 0, 1],
        ]
    )


def _dh_product(theta: np.ndarray, arm: ArmParams) -> np.ndarray:
    """T_0^4 as the product of the DH table's transforms (section 3), from ArmParams.dh."""

    def rot_x(a: float) -> np.ndarray:
        c, s = math.cos(a), math.sin(a)
        return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])

    def dh(th: float, alpha: float, a: float, d: float) -> np.ndarray:
        ct, st, ca, sa = math.cos(th), math.sin(th), math.cos(alpha), math.sin(alpha)
        return np.array(
            [[ct, -st * ca, st * sa, a * ct], [st, ct * ca, -ct * sa, a * st], [0, sa, ca, d], [0, 0, 0, 1.0]]
        )

    T = rot_x(arm.base_rotation_x)
    for th, row in zip(theta, arm.dh):
        T = T @ dh(float(th), row.alpha, row.a, row.d)
    return T


# ----------------------------------------------------------------------------- forward kinematics


def test_fk_transform_is_eq1_and_the_dh_table(arm: ArmParams) -> None:
    """fk_transform equals eq. (1) as printed and the product Rx(-90 deg) A1 A2 A3 A4 of the DH table."""
    for theta in _random_thetas(200, 1):
        T = kin.fk_transform(theta, arm)
        np.testing.assert_allclose(T, _eq1(theta, arm), atol=1e-15, rtol=0)
        np.testing.assert_allclose(T, _dh_product(theta, arm), atol=1e-15, rtol=0)


def test_fk_returns_position_and_pitch(arm: ArmParams) -> None:
    theta = np.radians([10.0, 20.0, -30.0, 40.0])
    xyz, pitch = kin.fk(theta, arm)
    assert xyz.shape == (3,)
    np.testing.assert_array_equal(xyz, kin.fk_transform(theta, arm)[:3, 3])
    assert pitch == pytest.approx(math.radians(30.0), abs=1e-15)
    xs, ps = kin.fk_batch(_random_thetas(50, 2), arm)
    for th, x, p in zip(_random_thetas(50, 2), xs, ps):
        x1, p1 = kin.fk(th, arm)
        np.testing.assert_allclose(x, x1, atol=1e-15)
        assert p == pytest.approx(p1, abs=1e-15)


def test_fk_home_configuration(arm: ArmParams) -> None:
    xyz, _pitch = kin.fk(np.zeros(4), arm)
    np.testing.assert_allclose(xyz, [arm.a2 + arm.a3 + arm.a4, arm.d, 0.0], atol=1e-15)
    # Slew by +90 deg about +Y takes +X to -Z.
    xyz, _ = kin.fk([math.pi / 2, 0, 0, 0], arm)
    np.testing.assert_allclose(xyz, [0.0, arm.d, -(arm.a2 + arm.a3 + arm.a4)], atol=1e-15)


@pytest.mark.parametrize("bad", [[0.0, 1.0, 2.0], [0.0, float("nan"), 0.0, 0.0]])
def test_fk_rejects_bad_theta(arm: ArmParams, bad: list[float]) -> None:
    with pytest.raises(ValueError, match="theta"):
        kin.fk(bad, arm)


def test_urdf_in_pinocchio_gives_eq1(arm: ArmParams, model: pin.Model) -> None:
    data = model.createData()
    tool = model.getFrameId("tool0")
    worst_p = worst_r = 0.0
    for theta in _random_thetas(N_RANDOM, 3):
        pin.framesForwardKinematics(model, data, theta)
        M = data.oMf[tool]
        T = _eq1(theta, arm)
        worst_p = max(worst_p, float(np.abs(M.translation - T[:3, 3]).max()))
        worst_r = max(worst_r, float(np.abs(M.rotation - T[:3, :3]).max()))
    assert worst_p < 1e-12
    assert worst_r < 1e-12


def test_joint_positions_match_pinocchio_joint_frames(arm: ArmParams, model: pin.Model) -> None:
    data = model.createData()
    for theta in _random_thetas(100, 4):
        pin.forwardKinematics(model, data, theta)
        pts = kin.joint_positions(theta, arm)
        np.testing.assert_allclose(pts[0], np.zeros(3), atol=0)
        for k in range(1, 4):  # pinocchio joints 2..4 sit at the shoulder, elbow, wrist
            np.testing.assert_allclose(pts[k], data.oMi[k + 1].translation, atol=1e-14)
        np.testing.assert_allclose(pts[4], kin.fk(theta, arm)[0], atol=1e-15)
        np.testing.assert_allclose(
            np.linalg.norm(np.diff(pts[1:], axis=0), axis=1), [arm.a2, arm.a3, arm.a4], atol=1e-14
        )


# ----------------------------------------------------------------------------- the URDF's inertial data


def test_urdf_inertial_data_equal_the_yaml(arm: ArmParams) -> None:
    import xml.etree.ElementTree as ET

    root = ET.fromstring(generate_urdf(arm))
    links = {ln.get("name"): ln for ln in root.findall("link")}
    names = ["slew_link", "shoulder_link", "elbow_link", "wrist_link"]
    for name, link in zip(names, arm.links):
        inert = links[name].find("inertial")
        assert inert is not None
        assert float(inert.find("mass").get("value")) == link.mass  # type: ignore[union-attr,arg-type]
        xyz = [float(v) for v in inert.find("origin").get("xyz").split()]  # type: ignore[union-attr]
        expect = [0.0, arm.slew_com_height, 0.0] if name == "slew_link" else [link.com, 0.0, 0.0]
        assert xyz == expect
        el = inert.find("inertia")
        assert el is not None
        got = [float(el.get(k)) for k in ("ixx", "iyy", "izz", "ixy", "ixz", "iyz")]  # type: ignore[arg-type]
        assert got == [link.inertia.x, link.inertia.y, link.inertia.z, 0.0, 0.0, 0.0]
    payload = links["payload"].find("inertial")
    assert payload is not None
    assert float(payload.find("mass").get("value")) == arm.payload_mass  # type: ignore[union-attr,arg-type]
    joints = {j.get("name"): j for j in root.findall("joint")}
    axes = {n: joints[n].find("axis").get("xyz")  # type: ignore[union-attr]
            for n in ("slew", "shoulder", "elbow", "wrist")}
    assert axes == {"slew": "0 1 0", "shoulder": "0 0 1", "elbow": "0 0 1", "wrist": "0 0 1"}
    lim = joints["elbow"].find("limit")
    assert lim is not None
    assert float(lim.get("lower")) == arm.limits[2].lower  # type: ignore[arg-type]
    assert float(lim.get("upper")) == arm.limits[2].upper  # type: ignore[arg-type]


def test_pinocchio_inertias_equal_the_yaml(arm: ArmParams, model: pin.Model) -> None:
    # Pinocchio merges the fixed payload into the wrist body: compare that composite too.
    for k, link in enumerate(arm.links[:3]):
        body = model.inertias[k + 1]
        assert body.mass == pytest.approx(link.mass, rel=1e-15)
        com = [0.0, arm.slew_com_height, 0.0] if k == 0 else [link.com, 0.0, 0.0]
        np.testing.assert_allclose(body.lever, com, atol=1e-15)
        np.testing.assert_allclose(
            body.inertia, np.diag([link.inertia.x, link.inertia.y, link.inertia.z]), atol=1e-15
        )
    wrist = arm.links[3]
    body = model.inertias[4]
    m = wrist.mass + arm.payload_mass
    c = (wrist.mass * wrist.com + arm.payload_mass * arm.a4) / m
    assert body.mass == pytest.approx(m, rel=1e-15)
    np.testing.assert_allclose(body.lever, [c, 0, 0], atol=1e-15)
    shift = wrist.mass * (wrist.com - c) ** 2 + arm.payload_mass * (arm.a4 - c) ** 2
    np.testing.assert_allclose(
        body.inertia, np.diag([wrist.inertia.x, wrist.inertia.y + shift, wrist.inertia.z + shift]), atol=1e-15
    )


def test_pinocchio_gravity_torques_match_the_yaml_masses(arm: ArmParams, model: pin.Model) -> None:
    """Static torques from RNEA (gravity (0, -g, 0)) against the YAML masses placed by FK."""
    data = model.createData()
    g = arm.gravity
    for theta in _random_thetas(50, 5):
        tau = pin.rnea(model, data, theta, np.zeros(4), np.zeros(4))
        pts = kin.joint_positions(theta, arm)
        axes = kin.joint_axes(theta)
        # COM of links 2..4 along the link from its proximal joint, plus the payload at the tool.
        masses = []
        for k in range(1, 4):
            u = (pts[k + 1] - pts[k]) / np.linalg.norm(pts[k + 1] - pts[k])
            masses.append((arm.links[k].mass, pts[k] + arm.links[k].com * u, k))
        masses.append((arm.payload_mass, pts[4], 3))
        expect = np.zeros(4)
        for i in range(1, 4):
            for mass, c, k in masses:
                if k >= i:
                    expect[i] += mass * g * float(np.cross(c - pts[i], [0.0, 1.0, 0.0]) @ axes[i])
        np.testing.assert_allclose(tau, expect, atol=1e-12)


# ----------------------------------------------------------------------------- Jacobian


def test_jacobian_matches_finite_differences(arm: ArmParams) -> None:
    h = 1e-6
    for theta in _random_thetas(100, 6):
        J = kin.jacobian(theta, arm)
        T0 = kin.fk_transform(theta, arm)
        for i in range(4):
            e = np.zeros(4)
            e[i] = h
            Tp, Tm = kin.fk_transform(theta + e, arm), kin.fk_transform(theta - e, arm)
            np.testing.assert_allclose(J[:3, i], (Tp[:3, 3] - Tm[:3, 3]) / (2 * h), atol=1e-9)
            dR = (Tp[:3, :3] - Tm[:3, :3]) / (2 * h) @ T0[:3, :3].T  # = [ω]x
            np.testing.assert_allclose(J[3:, i], [dR[2, 1], dR[0, 2], dR[1, 0]], atol=1e-9)


def test_jacobian_matches_pinocchio(arm: ArmParams, model: pin.Model) -> None:
    data = model.createData()
    tool = model.getFrameId("tool0")
    for theta in _random_thetas(200, 7):
        J_pin = pin.computeFrameJacobian(model, data, theta, tool, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        np.testing.assert_allclose(kin.jacobian(theta, arm), J_pin, atol=1e-14)


def test_task_acceleration_matches_pinocchio(arm: ArmParams, model: pin.Model) -> None:
    data = model.createData()
    tool = model.getFrameId("tool0")
    rng = np.random.default_rng(8)
    for theta in _random_thetas(100, 8):
        w, a = rng.normal(size=4), rng.normal(size=4)
        pin.forwardKinematics(model, data, theta, w, a)
        acc = pin.getFrameClassicalAcceleration(model, data, tool, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        got = kin.task_acceleration(theta, w, a, arm)
        np.testing.assert_allclose(got[:3], acc.linear, atol=1e-12)
        assert got[3] == pytest.approx(a[1] + a[2] + a[3], abs=1e-15)


# ----------------------------------------------------------------------------- inverse kinematics


@pytest.mark.parametrize(
    ("xyz", "pitch_deg", "expect_deg"),
    [
        ((0.3, 0.02, 0.0), -87.5, (0.0, -5.79, -62.46, -19.25)),
        ((0.0, 0.73, 0.35), -4.0, (-90.0, 76.69, -32.94, -47.74)),
    ],
)
def test_ik_of_the_paper_endpoints(
    arm: ArmParams, xyz: tuple[float, float, float], pitch_deg: float, expect_deg: tuple[float, ...]
) -> None:
    theta = kin.ik(xyz, math.radians(pitch_deg), arm, elbow="up")
    # The paper prints two decimals: agreement within 0.01 deg (the rounding) is the test.
    np.testing.assert_allclose(np.degrees(theta), expect_deg, atol=0.01)
    xyz_back, pitch = kin.fk(theta, arm)
    np.testing.assert_allclose(xyz_back, xyz, atol=1e-15)
    assert math.degrees(pitch) == pytest.approx(pitch_deg, abs=1e-12)
    assert kin.elbow_of(theta) == "up"
    # The elbow-up solution puts the elbow above the shoulder-wrist line.
    pts = kin.joint_positions(theta, arm)
    sh, el, wr = pts[1], pts[2], pts[3]
    # In the arm plane (distance from the slew axis, height): the elbow lies above the
    # straight line from the shoulder to the wrist (the wrist is in front of the shoulder).
    r_sh, r_el, r_wr = (math.hypot(p[0], p[2]) for p in (sh, el, wr))
    assert r_wr > r_sh
    line_height = sh[1] + (wr[1] - sh[1]) * (r_el - r_sh) / (r_wr - r_sh)
    assert el[1] > line_height


def test_ik_elbow_down_is_the_mirror_branch(arm: ArmParams) -> None:
    up = kin.ik((0.3, 0.02, 0.0), math.radians(-87.5), arm, "up")
    down = kin.ik((0.3, 0.02, 0.0), math.radians(-87.5), arm, "down", enforce_limits=False)
    assert down[2] == pytest.approx(-up[2], abs=1e-12)
    assert down[2] > 0
    np.testing.assert_allclose(kin.fk(down, arm)[0], (0.3, 0.02, 0.0), atol=1e-15)
    # Both branches share the wrist point.
    np.testing.assert_allclose(kin.joint_positions(up, arm)[3], kin.joint_positions(down, arm)[3], atol=1e-15)


@pytest.mark.parametrize("elbow", ["up", "down"])
def test_fk_ik_round_trip(arm: ArmParams, elbow: str) -> None:
    """IK(FK(θ)) = θ for random configurations of one branch reaching in front of the slew axis.

    (A configuration reaching back over the slew axis, r < 0, is the front configuration of
    pitch π - Θ with the other elbow branch; IK always reaches in front, θ1 = atan2(-z, x).)
    """
    rng = np.random.default_rng(9 if elbow == "up" else 10)
    checked = 0
    while checked < 500:
        theta = rng.uniform(-math.pi * 0.95, math.pi * 0.95, size=4)
        theta[2] = -abs(theta[2]) if elbow == "up" else abs(theta[2])
        r = (
            arm.a2 * math.cos(theta[1])
            + arm.a3 * math.cos(theta[1] + theta[2])
            + arm.a4 * math.cos(theta[1] + theta[2] + theta[3])
        )
        if abs(theta[2]) < 1e-3 or r < 1e-3:
            continue
        xyz, pitch = kin.fk(theta, arm)
        got = kin.ik(xyz, pitch, arm, elbow, enforce_limits=False)
        np.testing.assert_allclose(kin.wrap_angle(got - theta), 0.0, atol=1e-9)
        xyz2, pitch2 = kin.fk(got, arm)
        np.testing.assert_allclose(xyz2, xyz, atol=1e-12)
        assert float(kin.wrap_angle(pitch2 - pitch)) == pytest.approx(0.0, abs=1e-12)
        assert kin.elbow_of(got) == elbow
        checked += 1


def test_ik_round_trip_from_random_reachable_targets(arm: ArmParams) -> None:
    """Random targets inside the reach of their pitch: both branches hit them exactly."""
    rng = np.random.default_rng(12)
    for _ in range(300):
        pitch = rng.uniform(-math.pi, math.pi)
        slew = rng.uniform(-math.pi * 0.9, math.pi * 0.9)
        rho = rng.uniform(abs(arm.a2 - arm.a3) + 1e-3, arm.a2 + arm.a3 - 1e-3)
        ang = rng.uniform(-math.pi, math.pi)
        r = rho * math.cos(ang) + arm.a4 * math.cos(pitch)
        if r < 1e-3:
            continue
        y = arm.d + rho * math.sin(ang) + arm.a4 * math.sin(pitch)
        xyz = np.array([r * math.cos(slew), y, -r * math.sin(slew)])
        for elbow in ("up", "down"):
            theta = kin.ik(xyz, pitch, arm, elbow, enforce_limits=False)
            got, got_pitch = kin.fk(theta, arm)
            np.testing.assert_allclose(got, xyz, atol=1e-12)
            assert float(kin.wrap_angle(got_pitch - pitch)) == pytest.approx(0.0, abs=1e-12)
            assert theta[0] == pytest.approx(slew, abs=1e-12)
            assert kin.elbow_of(theta) == elbow


def test_ik_on_the_slew_axis_uses_the_hint(arm: ArmParams) -> None:
    # Straight up with the tool pointing up: x = z = 0.
    top = (0.0, arm.d + arm.a2 + arm.a3 + arm.a4 - 0.05, 0.0)
    for hint in (0.0, math.radians(35.0), math.radians(-120.0)):
        theta = kin.ik(top, math.radians(90.0), arm, "up", slew_hint=hint)
        assert theta[0] == pytest.approx(hint, abs=1e-15)
        np.testing.assert_allclose(kin.fk(theta, arm)[0], top, atol=1e-12)


@pytest.mark.parametrize(
    ("xyz", "pitch_deg", "too_far"),
    [
        ((1.0, 0.73, 0.35), -4.0, True),
        ((0.0, 1.5, 0.0), 90.0, True),
        ((0.15, 0.385, 0.0), 0.0, False),  # wrist point at the shoulder: inside |a2 - a3|
    ],
)
def test_unreachable_target_reports_its_distance(
    arm: ArmParams, xyz: tuple[float, float, float], pitch_deg: float, too_far: bool
) -> None:
    pitch = math.radians(pitch_deg)
    r = math.hypot(xyz[0], xyz[2])
    rho = math.hypot(r - arm.a4 * math.cos(pitch), xyz[1] - arm.d - arm.a4 * math.sin(pitch))
    expect = rho - (arm.a2 + arm.a3) if too_far else abs(arm.a2 - arm.a3) - rho
    with pytest.raises(kin.UnreachableError) as info:
        kin.ik(xyz, pitch, arm)
    assert info.value.distance_out_of_reach == pytest.approx(expect, abs=1e-12)
    assert info.value.distance_out_of_reach > 0
    assert info.value.too_far is too_far
    assert f"out of reach by {expect:.6g} m" in str(info.value)
    assert isinstance(info.value, ValueError)


def test_distance_out_of_reach_is_how_far_to_move(arm: ArmParams) -> None:
    """Moving the target by the reported distance toward the shoulder makes it reachable."""
    goal, pitch = np.array([0.0, 0.73, 0.35]), math.radians(-4.0)
    far = goal + np.array([0.0, 0.3, 0.5])
    with pytest.raises(kin.UnreachableError) as info:
        kin.ik(far, pitch, arm)
    dist = info.value.distance_out_of_reach
    wrist = (
        far
        - arm.a4 * np.array([0.0, math.sin(pitch), 0.0])
        - arm.a4 * math.cos(pitch) * np.array([far[0], 0.0, far[2]]) / math.hypot(far[0], far[2])
    )
    toward = (np.array([0.0, arm.d, 0.0]) - wrist) / np.linalg.norm(np.array([0.0, arm.d, 0.0]) - wrist)
    kin.ik(far + toward * (dist + 1e-9), pitch, arm, enforce_limits=False)
    with pytest.raises(kin.UnreachableError):
        kin.ik(far + toward * (dist - 1e-6), pitch, arm, enforce_limits=False)


def test_ik_refuses_solutions_beyond_the_limits(arm: ArmParams) -> None:
    # Shoulder pointing straight down is below the shoulder's lower limit (-30 deg).
    theta = np.radians([0.0, -80.0, -10.0, 0.0])
    xyz, pitch = kin.fk(theta, arm)
    with pytest.raises(kin.JointLimitError) as info:
        kin.ik(xyz, pitch, arm)
    err = info.value
    assert err.joint == "shoulder"
    assert math.degrees(err.excess) == pytest.approx(50.0, abs=1e-9)
    assert "joint 'shoulder': -80.0000 deg is 50.0000 deg below its lower limit" in str(err)
    got = kin.ik(xyz, pitch, arm, enforce_limits=False)
    np.testing.assert_allclose(got, theta, atol=1e-12)


def test_check_limits_names_the_worst_joint(arm: ArmParams) -> None:
    kin.check_limits(np.zeros(4), arm)
    with pytest.raises(kin.JointLimitError, match=r"joint 'wrist': 125.0000 deg is 5.0000 deg above"):
        kin.check_limits(np.radians([0, 0, 0, 125.0]), arm)
    with pytest.raises(kin.JointLimitError) as info:
        kin.check_limits(np.radians([171.0, 0, 160.0, 0]), arm)
    assert info.value.joint == "elbow"


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"xyz": (0.3, 0.0)}, "xyz"),
        ({"xyz": (0.3, float("inf"), 0.0)}, "xyz"),
        ({"pitch": float("nan")}, "pitch"),
        ({"elbow": "sideways"}, "elbow"),
    ],
)
def test_ik_rejects_bad_arguments(arm: ArmParams, kwargs: dict[str, object], match: str) -> None:
    args: dict[str, object] = {"xyz": (0.3, 0.02, 0.0), "pitch": -1.0, "elbow": "up"}
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        kin.ik(args["xyz"], args["pitch"], arm, args["elbow"])  # type: ignore[arg-type]


# ----------------------------------------------------------------------------- motor coordinates


def test_motor_angles_and_torques_are_dual() -> None:
    rng = np.random.default_rng(11)
    theta, tau = rng.normal(size=(20, 4)), rng.normal(size=(20, 4))
    q = kin.motor_angles(theta)
    np.testing.assert_allclose(q[:, 2], theta[:, 1] + theta[:, 2])
    np.testing.assert_allclose(q[:, 3], theta[:, 1:].sum(axis=1))
    np.testing.assert_allclose(kin.theta_from_motor_angles(q), theta, atol=1e-15)
    T_q = kin.motor_torques(tau)
    np.testing.assert_allclose(
        T_q, np.stack([tau[:, 0], tau[:, 1] - tau[:, 2], tau[:, 2] - tau[:, 3], tau[:, 3]], axis=1)
    )
    np.testing.assert_allclose(kin.joint_torques_from_motor(T_q), tau, atol=1e-15)
    # Power is the same on both sides: T_q . q' = tau . theta'.
    w = rng.normal(size=(20, 4))
    np.testing.assert_allclose(np.sum(T_q * kin.motor_rates(w), axis=1), np.sum(tau * w, axis=1), atol=1e-14)
    assert kin.motor_angles(theta[0]).shape == (4,)
    with pytest.raises(ValueError, match="last dimension of 4"):
        kin.motor_torques(np.zeros((3, 3)))


# ----------------------------------------------------------------------------- vectorised forms


def test_batch_forms_equal_the_scalar_ones(arm: ArmParams) -> None:
    thetas = _random_thetas(200, 13)
    rng = np.random.default_rng(13)
    w, a = rng.normal(size=(200, 4)), rng.normal(size=(200, 4))
    P = kin.joint_positions_batch(thetas, arm)
    J = kin.jacobian_batch(thetas, arm)
    Jt = kin.task_jacobian_batch(thetas, arm)
    A = kin.task_acceleration_batch(thetas, w, a, arm)
    for k, th in enumerate(thetas):
        np.testing.assert_allclose(P[k], kin.joint_positions(th, arm), atol=1e-15)
        np.testing.assert_allclose(J[k], kin.jacobian(th, arm), atol=1e-15)
        np.testing.assert_allclose(Jt[k], kin.task_jacobian(th, arm), atol=1e-15)
        np.testing.assert_allclose(A[k], kin.task_acceleration(th, w[k], a[k], arm), atol=1e-13)


def test_ik_batch_equals_ik_and_flags_unreachable_rows(arm: ArmParams) -> None:
    xyz = np.array([[0.3, 0.02, 0.0], [0.0, 0.73, 0.35], [1.0, 0.73, 0.35], [0.15, 0.385, 0.0]])
    pitch = np.radians([-87.5, -4.0, -4.0, 0.0])
    for elbow in ("up", "down"):
        theta, out = kin.ik_batch(xyz, pitch, arm, elbow)
        for k in range(4):
            try:
                expect = kin.ik(xyz[k], pitch[k], arm, elbow, enforce_limits=False)
            except kin.UnreachableError as exc:
                assert out[k] == pytest.approx(exc.distance_out_of_reach, abs=1e-15)
                assert np.all(np.isnan(theta[k]))
            else:
                assert out[k] == 0.0
                np.testing.assert_allclose(theta[k], expect, atol=1e-15)
