"""The joint servo's maths: PI, anti-windup, clipping, motor coordinates, join by stamp (no ROS)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from arm_daq_bridge.servo import (
    DEFAULT_KI,
    DEFAULT_KP,
    MOTOR_TRANSMISSION,
    PIServo,
    ServoError,
    ServoGains,
    gains_from_parameters,
    validate_feedforward,
)

NAMES = ("slew", "shoulder", "elbow", "wrist")


def dh_servo(kp: float = 100.0, ki: float = 0.0, dt: float = 0.04) -> PIServo:
    return PIServo(ServoGains((kp,) * 4, (ki,) * 4), dt, coordinates="dh")


def test_proportional_and_integral_terms_match_the_formula() -> None:
    s = PIServo(ServoGains((10.0, 20.0, 30.0, 40.0), (5.0, 6.0, 7.0, 8.0)), 0.04, coordinates="dh")
    e = np.array([0.1, -0.2, 0.05, 0.0])
    u1 = s.step(e, np.zeros(4))
    np.testing.assert_allclose(u1, np.array([10, 20, 30, 40]) * e + np.array([5, 6, 7, 8]) * e * 0.04)
    u2 = s.step(e, np.zeros(4), feedforward=[1.0, 2.0, 3.0, 4.0])
    np.testing.assert_allclose(u2, [1, 2, 3, 4] + np.array([10, 20, 30, 40]) * e
                               + np.array([5, 6, 7, 8]) * e * 0.08)


def test_motor_coordinates_use_the_absolute_link_angles() -> None:
    s = PIServo(ServoGains((1.0,) * 4, (0.0,) * 4), 0.04)  # motor coordinates by default
    e_theta = np.array([0.0, 0.1, -0.1, 0.02])
    u = s.step(e_theta, np.zeros(4))
    np.testing.assert_allclose(u, MOTOR_TRANSMISSION @ e_theta)
    # a shoulder error with the elbow compensating leaves the elbow motor's angle q3 unchanged
    assert u[2] == pytest.approx(0.0)


def test_output_is_clipped_to_the_limit() -> None:
    s = dh_servo(kp=1e4)
    u = s.step([1.0, -1.0, 0.001, 0.0], np.zeros(4))
    np.testing.assert_allclose(u, [100.0, -100.0, 10.0, 0.0])


def test_integral_term_alone_never_exceeds_the_limit() -> None:
    s = dh_servo(kp=0.0, ki=50.0)
    for _ in range(500):
        u = s.step([0.5, -0.5, 0.0, 0.0], np.zeros(4))
    np.testing.assert_allclose(u[:2], [100.0, -100.0])
    np.testing.assert_allclose(np.asarray(s.gains.ki) * s.integral, [100.0, -100.0, 0.0, 0.0])


def test_no_integration_into_saturation_so_recovery_is_immediate() -> None:
    # saturated by a large error for a long time: without anti-windup the integral would keep
    # the output saturated long after the error changed sign
    s = dh_servo(kp=500.0, ki=100.0)
    for _ in range(500):
        s.step([1.0, 0.0, 0.0, 0.0], np.zeros(4))
    assert s.integral[0] * 100.0 < 100.0 + 1e-9
    frozen = s.integral[0]
    # still saturated: the integral does not grow
    s.step([1.0, 0.0, 0.0, 0.0], np.zeros(4))
    assert s.integral[0] == pytest.approx(frozen)
    # the error reverses: the output leaves saturation at once
    u = s.step([-0.3, 0.0, 0.0, 0.0], np.zeros(4))
    assert u[0] < 0.0


def test_integration_resumes_when_the_error_points_out_of_saturation() -> None:
    s = dh_servo(kp=1000.0, ki=10.0)
    s.step([1.0, 0, 0, 0], np.zeros(4))
    before = s.integral[0]
    s.step([-0.05, 0, 0, 0], np.zeros(4))
    assert s.integral[0] < before


def test_dt_from_stamps_is_clamped() -> None:
    s = dh_servo(kp=0.0, ki=1.0)
    s.step([1.0, 0, 0, 0], np.zeros(4), dt=100.0)
    assert s.integral[0] == pytest.approx(5 * 0.04)


def test_reset_forgets_the_integral() -> None:
    s = dh_servo(kp=0.0, ki=1.0)
    s.step([1.0, 0, 0, 0], np.zeros(4))
    s.reset()
    np.testing.assert_array_equal(s.integral, np.zeros(4))


@pytest.mark.parametrize("bad", [[math.nan, 0, 0, 0], [0, math.inf, 0, 0], [0, 0, 0]])
def test_non_finite_or_misshapen_inputs_are_refused(bad: list[float]) -> None:
    s = dh_servo()
    with pytest.raises(ServoError):
        s.step(bad, np.zeros(4))
    with pytest.raises(ServoError):
        s.step(np.zeros(4), np.zeros(4), feedforward=bad)
    np.testing.assert_array_equal(s.integral, np.zeros(4))


@pytest.mark.parametrize(("kp", "ki", "msg"), [
    ((1.0, 2.0), (1.0,), "one entry per joint"),
    ((-1.0,), (0.0,), "kp\\[0\\]"),
    ((1.0,), (math.nan,), "ki\\[0\\]"),
])
def test_bad_gains_are_named(kp: tuple[float, ...], ki: tuple[float, ...], msg: str) -> None:
    with pytest.raises(ServoError, match=msg):
        ServoGains(kp, ki)


def test_gains_from_parameters_checks_the_joint_count() -> None:
    g = gains_from_parameters({"kp": DEFAULT_KP, "ki": DEFAULT_KI}, 4)
    assert g.kp == DEFAULT_KP
    with pytest.raises(ServoError, match="kp: expected 4"):
        gains_from_parameters({"kp": [1.0], "ki": DEFAULT_KI}, 4)
    with pytest.raises(ServoError, match="missing servo parameter 'ki'"):
        gains_from_parameters({"kp": DEFAULT_KP}, 4)


def test_feedforward_choice_is_validated() -> None:
    assert validate_feedforward("dbm") == "dbm"
    with pytest.raises(ServoError, match="none\\|fem\\|dbm"):
        validate_feedforward("model")


def test_default_gains_bring_the_physics_sim_to_the_goal_of_the_paper_move() -> None:
    """The servo with feedforward none on arm_daq_bridge's MuJoCo plant (pots, driver delay/lag).

    The protocol's sample loop without ROS: read the pots, compute u from the reference of that
    sample, write u for one sample. The goal must be reached within 5 mm and 0.5 deg.
    """
    pytest.importorskip("mujoco")
    from arm_daq_bridge.sim_physics import PhysicsSim
    from arm_description import kinematics as kin
    from arm_description.params import load_arm
    from arm_description.trajectory import plan_paper_move

    arm = load_arm()
    traj = plan_paper_move(arm)
    sim = PhysicsSim(arm, traj.q[0], seed=3)
    sim.open()
    cal = sim.pot.calibration()
    gain = np.array([float(cal[n]["gain"]) for n in arm.joint_names])  # type: ignore[arg-type]
    off = np.array([float(cal[n]["offset"]) for n in arm.joint_names])  # type: ignore[arg-type]
    servo = PIServo(ServoGains(DEFAULT_KP, DEFAULT_KI), arm.sample_time)
    refs = [traj.q[0]] * 10 + list(traj.q) + [traj.q[-1]] * 50
    errors = []
    for r in refs:
        theta = sim.read() * gain + off
        errors.append(r - theta)
        sim.write(servo.step(r, theta))
    theta = sim.read() * gain + off
    xyz, pitch = kin.fk(theta, arm)
    goal_xyz, goal_pitch = kin.fk(traj.q[-1], arm)
    assert np.linalg.norm(xyz - goal_xyz) < 0.005
    assert abs(math.degrees(pitch - goal_pitch)) < 0.5
    # and it tracks during the move (shoulder lags behind its 3-sample driver delay)
    move_err = np.degrees(np.abs(np.array(errors[10:91])))
    assert move_err.max() < 15.0
