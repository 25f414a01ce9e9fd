"""The simulated plants: motor terms on absolute angles, Table 2 match, holding, determinism."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from arm_daq_bridge.sim_physics import PhysicsSim
from arm_daq_bridge.sim_physics_mjcf import TRANSMISSION, PhysicsConfig
from arm_daq_bridge.sim_table2 import TABLE2_LINEAR, Table2Sim, linear_step
from arm_daq_bridge.simcommon import PotModel
from arm_daq_bridge.steptest import compare
from arm_description.params import load_arm
from arm_description.urdf import generate_urdf

ARM = load_arm()
QUIET = PotModel(noise_volts=0.0, bits=0)


def test_mass_matrix_is_rigid_body_plus_motor_inertia_on_absolute_angles() -> None:
    """Check MuJoCo M(theta) == Pinocchio CRBA (from the URDF) + T^T diag(J_m r^2) T."""
    sim = PhysicsSim(ARM, np.zeros(4), cfg=PhysicsConfig(pot=QUIET))
    model = pin.buildModelFromXML(generate_urdf(ARM))
    data = model.createData()
    arm_diag = np.diag([m.armature for m in ARM.motors])
    rng = np.random.default_rng(3)
    for _ in range(5):
        th = rng.uniform(-1.5, 1.5, 4)
        sim.data.qpos[:] = th
        mujoco.mj_forward(sim.model, sim.data)
        m_mj = np.zeros((4, 4))
        mujoco.mj_fullM(sim.model, sim.data, m_mj)
        m_pin = pin.crba(model, data, th)
        m_pin = np.triu(m_pin) + np.triu(m_pin, 1).T
        expect = m_pin + TRANSMISSION.T @ arm_diag @ TRANSMISSION
        assert np.allclose(m_mj, expect, atol=1e-6 * np.abs(expect).max())
        # the coupling is real: elbow/wrist armature reaches the shoulder row
        assert abs(m_mj[1, 2] - m_pin[1, 2]) > 0.1


def test_damping_acts_on_absolute_angle_rates() -> None:
    """Passive force == -T^T diag((B_m + K_b K_m/R) r^2) T theta'."""
    sim = PhysicsSim(ARM, np.zeros(4), cfg=PhysicsConfig(pot=QUIET))
    qd = np.array([0.3, -0.2, 0.5, 0.1])
    sim.data.qvel[:] = qd
    mujoco.mj_forward(sim.model, sim.data)
    b = np.diag([(m.B_m + m.K_b * m.K_m / m.R) * m.r**2 for m in ARM.motors])
    assert np.allclose(sim.data.qfrc_passive, -TRANSMISSION.T @ b @ TRANSMISSION @ qd, rtol=1e-9)


def test_steady_speed_matches_eq19_without_friction_and_gravity() -> None:
    """With no friction, dead zone, lag or gravity torque the slew settles at (K_m/R) r V / damping."""
    cfg = PhysicsConfig(coulomb=(0.0,) * 4, dead_zone=(0.0,) * 4, driver_tau=(0.0,) * 4,
                        input_delay=(0,) * 4, pot=QUIET)
    sim = PhysicsSim(ARM, np.radians([0, 90, 0, 0]), cfg=cfg)
    for _ in range(40):
        sim.write([50, 0, 0, 0])
    m = ARM.motors[0]
    expect = m.gain * 0.5 * ARM.supply_voltage / m.damping
    assert sim.theta_dot()[0] == pytest.approx(expect, rel=1e-5)


def test_gearbox_brake_holds_the_arm_at_u_zero() -> None:
    sim = PhysicsSim(ARM, np.radians([0, 0, 0, 0]), cfg=PhysicsConfig(pot=QUIET))  # arm horizontal
    for _ in range(250):  # 10 s
        sim.write([0, 0, 0, 0])
    assert np.max(np.abs(np.degrees(sim.theta()))) < 0.05
    free = PhysicsSim(ARM, np.radians([0, 0, 0, 0]),
                      cfg=PhysicsConfig(pot=QUIET, hold_torque=(0.0,) * 4, coulomb=(0.0,) * 4))
    for _ in range(25):
        free.write([0, 0, 0, 0])
    assert np.degrees(free.theta()[1]) < -5.0  # without the brake gravity pulls it down


@pytest.mark.parametrize("supply", [12.0, 14.0])
def test_step_response_matches_table2_within_factor_1_5(supply: float) -> None:
    arm = ARM.with_supply_voltage(supply)
    res = compare(arm, lambda th: PhysicsSim(arm, th, cfg=PhysicsConfig(pot=QUIET)))
    for name, (sim, t2) in res.items():
        assert 1 / 1.5 < sim.gain / t2.gain < 1.5, (name, sim, t2)
        assert 1 / 1.5 < sim.t63 / t2.t63 < 1.5, (name, sim, t2)


def test_untuned_physics_does_not_match_table2() -> None:
    """Without the tuned driver lag the slew and wrist are far too fast: the test can fail."""
    cfg = PhysicsConfig(driver_tau=(0.0,) * 4, input_delay=(0,) * 4, pot=QUIET)
    res = compare(ARM, lambda th: PhysicsSim(ARM, th, cfg=cfg))
    assert res["slew"][0].t63 / res["slew"][1].t63 < 1 / 1.5


def test_physics_is_deterministic_for_a_seed() -> None:
    def record(seed: int) -> np.ndarray:
        sim = PhysicsSim(ARM, np.radians([0, 30, -30, 0]), seed=seed)
        out = []
        for k in range(30):
            out.append(sim.read())
            sim.write([30 * math.sin(k / 5), 20, -20, 10])
        return np.array(out)
    assert np.array_equal(record(7), record(7))
    assert not np.array_equal(record(7), record(8))


def test_pot_model_quantises_to_12_bits_and_clips_at_rails() -> None:
    pot = PotModel(noise_volts=0.0)
    v = pot.volts(np.radians([0.0, 10.0, 200.0, -200.0]), None)
    lsb = 5.0 / 4096
    assert np.allclose(v / lsb, np.round(v / lsb))
    assert v[2] == pytest.approx(5.0 - lsb) and v[3] == 0.0
    assert math.degrees(lsb / pot.volts_per_rad) == pytest.approx(350 / 4096)


def test_table2_linear_plant_is_the_paper_recursion() -> None:
    """Independent recursion of Table 2 (slew): y_k = 1.808 y_{k-1} - 0.808 y_{k-2} + 0.0107 u_{k-1}."""
    plant = Table2Sim(ARM, np.zeros(4), model="linear", pot=QUIET)
    u = np.random.default_rng(1).uniform(-50, 50, 60)
    y = [0.0, 0.0]
    for uk in u:
        plant.write([uk, 0, 0, 0])
        y.append(1.808 * y[-1] - 0.808 * y[-2] + 0.0107 * uk)
    assert math.degrees(plant.theta()[0]) == pytest.approx(y[-1], rel=1e-12)


def test_table2_shoulder_delay_is_four_samples() -> None:
    plant = Table2Sim(ARM, np.radians([0, 90, 0, 0]), model="linear", pot=QUIET)
    ys = []
    for _ in range(6):
        plant.write([0, 50, 0, 0])
        ys.append(math.degrees(plant.theta()[1]))
    assert ys[:3] == [90.0, 90.0, 90.0]  # y_1..y_3 do not see u_0 (drive output zero: held)
    assert ys[3] == pytest.approx(90.0 + 0.0335 * 50)  # deviation form about the release angle
    assert ys[4] == pytest.approx(90.0 + 0.995 * (ys[3] - 90.0) + 0.0335 * 50)


def test_table2_sdp_plant_runs_and_differs_from_linear() -> None:
    a = Table2Sim(ARM, np.radians([0, 10, -30, 0]), model="sdp", pot=QUIET)
    b = Table2Sim(ARM, np.radians([0, 10, -30, 0]), model="linear", pot=QUIET)
    for _ in range(25):
        a.write([60, 40, 40, 30])
        b.write([60, 40, 40, 30])
    assert np.all(np.isfinite(a.theta()))
    assert not np.allclose(a.theta(), b.theta())


def test_linear_step_matches_table_entries() -> None:
    tf = TABLE2_LINEAR["wrist"]
    assert linear_step(tf, [2.0, 1.0], [10.0]) == pytest.approx(1.7726 * 2 - 0.7735 * 1 + 0.0365 * 10)


def test_transmission_agrees_with_arm_description() -> None:
    """Check q = T theta and T_q = T^-T tau against arm_description.kinematics' motor_angles/_torques."""
    from arm_daq_bridge.safety import T_INV
    from arm_description.kinematics import motor_angles, motor_torques

    v = np.array([0.3, -0.7, 1.1, 0.2])
    assert np.allclose(TRANSMISSION @ v, motor_angles(v))
    assert np.allclose(T_INV.T @ v, motor_torques(v))
    assert np.allclose(T_INV @ TRANSMISSION, np.eye(4))


def test_default_start_is_the_paper_move_start() -> None:
    from arm_daq_bridge.factory import PAPER_START_DEG
    from arm_description.kinematics import ik
    from arm_description.trajectory import PAPER_START

    theta = ik(PAPER_START.xyz, PAPER_START.pitch, ARM, elbow="up")
    assert np.allclose(np.degrees(theta), PAPER_START_DEG, atol=0.01)
