"""Motor model eq. (18)-(19), u and saturation, and the shared feedforward."""

from __future__ import annotations

import numpy as np
import pytest

from arm_description.kinematics import motor_angles
from arm_description.params import ParameterError
from arm_fem_model import dynamics as dyn
from arm_fem_model import motor
from arm_fem_model.feedforward import FemFeedforward, ReferenceError

# Table 1 exactly as printed (J_m in g cm²), typed here independently of arm.yaml
TABLE1 = {
    "slew": dict(J=330e-7, B=6.4e-5, R=2.7, Km=0.047, Kb=0.10550, r=50.0),
    "shoulder": dict(J=180e-7, B=3.4e-5, R=4.0, Km=0.0029, Kb=0.051341, r=170.5),
    "elbow": dict(J=180e-7, B=3.4e-5, R=4.0, Km=0.0029, Kb=0.051341, r=139.0),
    "wrist": dict(J=330e-7, B=6.4e-5, R=2.7, Km=0.047, Kb=0.10550, r=21.4),
}


@pytest.mark.parametrize("choice", ["printed", "corrected"])
def test_eq19_against_hand_computation(arm, choice) -> None:  # type: ignore[no-untyped-def]
    consts = motor.MotorConstants.from_arm(arm, torque_constant=choice, supply_voltage=12.0)
    qd = np.array([0.4, -0.3, 0.5, 1.1])
    qdd = np.array([-1.0, 2.0, 0.7, -0.2])
    tq = np.array([0.3, 4.0, 2.2, 0.5])
    got = motor.voltages(qd, qdd, tq, consts)
    for j, name in enumerate(arm.joint_names):
        p = TABLE1[name]
        km = p["Km"] if choice == "printed" else p["Kb"]
        # eq. (19): V = [J r² q̈ + (B + Kb Km / R) r² q̇ + T] / ((Km / R) r)
        v = (p["J"] * p["r"] ** 2 * qdd[j] + (p["B"] + p["Kb"] * km / p["R"]) * p["r"] ** 2 * qd[j] + tq[j]) \
            / (km / p["R"] * p["r"])
        assert got[j] == pytest.approx(v, rel=1e-13)
    assert consts.describe()["torque_constant"] == choice


def test_eq18_round_trip(arm) -> None:  # type: ignore[no-untyped-def]
    """Eq. (18) with the V of eq. (19) balances: J r θ̈_m + (B + Kb Km/R) r θ̇_m + T = (Km/R) r V."""
    consts = motor.MotorConstants.from_arm(arm)
    rng = np.random.default_rng(3)
    qd, qdd, tq = rng.normal(size=(3, 4))
    v = motor.voltages(qd, qdd, tq, consts)
    for j, m in enumerate(arm.motors):
        th_m_d, th_m_dd = qd[j] * m.r, qdd[j] * m.r
        lhs = m.J_m * m.r * th_m_dd + (m.B_m + m.K_b * m.K_m / m.R) * m.r * th_m_d + tq[j]
        assert lhs == pytest.approx(m.K_m / m.R * m.r * v[j], rel=1e-12)


def test_u_is_clipped_and_saturation_reported(arm) -> None:  # type: ignore[no-untyped-def]
    consts = motor.MotorConstants.from_arm(arm, supply_voltage=10.0)
    u, sat = motor.normalised_input(np.array([5.0, -10.0, 12.0, -30.0]), consts)
    assert u.tolist() == [50.0, -100.0, 100.0, -100.0]
    assert sat.tolist() == [False, False, True, True]


def test_printed_vs_corrected_on_the_paper_move(arm, paper_move) -> None:  # type: ignore[no-untyped-def]
    """docs/DESIGN.md §4: printed K_m needs ~60 V at the shoulder; with K_m = K_b all stay near 10 V."""
    q, qd, qdd = paper_move.q, paper_move.qd, paper_move.qdd
    printed = FemFeedforward(arm, torque_constant="printed").batch(q, qd, qdd)
    corrected = FemFeedforward(arm, torque_constant="corrected").batch(q, qd, qdd)
    assert np.array_equal(printed.torque_q, corrected.torque_q)  # K_m does not touch the mechanics
    sh = arm.joint_names.index("shoulder")
    assert 55.0 < np.abs(printed.voltage[:, sh]).max() < 65.0
    assert np.abs(corrected.voltage).max() < 10.5
    assert printed.saturated[:, sh].sum() > 0 and not corrected.saturated.any()
    # against gravity alone (static shoulder torque at the peak) the printed constant needs > 40 V
    tq_static = dyn.motor_side_torques(q, np.zeros_like(qd), np.zeros_like(qdd), arm)
    k = int(np.argmax(np.abs(printed.voltage[:, sh])))
    m = arm.motors[sh]
    assert tq_static[k, sh] * m.R / (m.K_m_printed * m.r) > 40.0


def test_sample_equals_batch(arm, paper_move) -> None:  # type: ignore[no-untyped-def]
    ff = FemFeedforward(arm, torque_constant="printed", supply_voltage=24.0, payload_mass=0.3)
    b = ff.batch(paper_move.q, paper_move.qd, paper_move.qdd)
    for k in range(0, 81, 5):
        s = ff.sample(paper_move.q[k].tolist(), paper_move.qd[k].tolist(), paper_move.qdd[k].tolist())
        assert np.allclose(s.torque_q, b.torque_q[k], rtol=1e-13, atol=1e-13)
        assert np.allclose(s.voltage, b.voltage[k], rtol=1e-13, atol=1e-12)
        assert np.allclose(s.u, b.u[k], rtol=1e-13, atol=1e-11)
        assert list(s.saturated) == b.saturated[k].tolist()
    # the chain: T_q -> V with the motor angles' rates
    v = motor.voltages(motor_angles(paper_move.qd), motor_angles(paper_move.qdd), b.torque_q, ff.motors)
    assert np.array_equal(v, b.voltage)
    d = ff.describe()
    assert d["torque_constant"] == "printed" and d["supply_voltage"] == 24.0 and d["payload_mass"] == 0.3


def test_feedforward_rejects_bad_samples(arm) -> None:  # type: ignore[no-untyped-def]
    ff = FemFeedforward(arm)
    with pytest.raises(ReferenceError, match=r"velocities\[elbow\]: must be finite"):
        ff.sample([0.0] * 4, [0.0, 0.0, float("nan"), 0.0], [0.0] * 4)
    with pytest.raises(ReferenceError, match="expected 4"):
        ff.sample([0.0] * 3, [0.0] * 4, [0.0] * 4)
    with pytest.raises(ReferenceError, match="finite"):
        ff.batch(np.full((2, 4), np.inf), np.zeros((2, 4)), np.zeros((2, 4)))


@pytest.mark.parametrize("kw, match", [({"torque_constant": "nominal"}, "torque_constant"),
                                       ({"supply_voltage": -12.0}, "supply_voltage"),
                                       ({"payload_mass": -0.1}, "payload")])
def test_bad_configuration(arm, kw, match) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ParameterError, match=match):
        FemFeedforward(arm, **kw)
