"""FE inverse dynamics against rigid-body engines (Pinocchio, MuJoCo) and its own definitions."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from arm_fem_model import assembly as asm
from arm_fem_model import dynamics as dyn

TOL = 1e-9  # max relative error allowed against the engines


def rel_err(tau: np.ndarray, ref: np.ndarray) -> float:
    """Return the max over samples of ||τ - τ_ref||∞ / max(||τ_ref||∞, 1e-3 N m)."""
    tau = np.atleast_2d(tau)
    ref = np.atleast_2d(ref)
    scale = np.maximum(np.abs(ref).max(axis=1), 1e-3)
    return float((np.abs(tau - ref).max(axis=1) / scale).max())


def rnea(pin_model: tuple[Any, Any], q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
    import pinocchio as pin

    model, data = pin_model
    return np.array([pin.rnea(model, data, q[k], qd[k], qdd[k]).copy() for k in range(len(q))])


def mj_inverse(mj_model: tuple[Any, Any], q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
    import mujoco

    m, d = mj_model
    out = np.empty_like(q)
    for k in range(len(q)):
        d.qpos[:] = q[k]
        d.qvel[:] = qd[k]
        d.qacc[:] = qdd[k]
        mujoco.mj_inverse(m, d)
        out[k] = d.qfrc_inverse
    return out


def test_states_are_spatial(random_states) -> None:  # type: ignore[no-untyped-def]
    q, qd, _ = random_states
    assert len(q) >= 300 and np.all(np.abs(qd[:, 0]) >= 0.3)


@pytest.mark.parametrize("path", ["scalar", "batch"])
def test_fe_equals_rnea_and_mujoco_random(  # type: ignore[no-untyped-def]
        arm, random_states, pin_model, mj_model, path) -> None:
    q, qd, qdd = random_states
    if path == "batch":
        tau = dyn.inverse_dynamics(q, qd, qdd, arm)
    else:
        tau = np.array([dyn.inverse_dynamics(q[k], qd[k], qdd[k], arm) for k in range(len(q))])
    ref_pin = rnea(pin_model, q, qd, qdd)
    ref_mj = mj_inverse(mj_model, q, qd, qdd)
    assert np.abs(ref_pin).max() > 1.0  # a real load, not zeros
    assert rel_err(tau, ref_pin) <= TOL
    assert rel_err(tau, ref_mj) <= TOL


def test_literal_assembly_equals_rnea_random(  # type: ignore[no-untyped-def]
        arm, random_states, pin_model, mj_model) -> None:
    """The literal 39 x 39 assembly, Q = M Ü + C U̇ - M g, τ = Jᵀ Q, at every 3rd state (speed)."""
    q, qd, qdd = (x[::3] for x in random_states)
    tau = np.array([asm.inverse_dynamics_literal(q[k], qd[k], qdd[k], arm) for k in range(len(q))])
    assert rel_err(tau, rnea(pin_model, q, qd, qdd)) <= TOL
    assert rel_err(tau, mj_inverse(mj_model, q, qd, qdd)) <= TOL
    fast = dyn.inverse_dynamics(q, qd, qdd, arm)
    assert np.abs(fast - tau).max() < 1e-12


def test_fe_equals_rnea_and_mujoco_paper_move(  # type: ignore[no-untyped-def]
        arm, paper_move, pin_model, mj_model) -> None:
    q, qd, qdd = paper_move.q, paper_move.qd, paper_move.qdd
    assert len(q) == 81
    assert np.abs(qd[:, 0]).max() > 0.5  # the move slews while it pitches
    tau = dyn.inverse_dynamics(q, qd, qdd, arm)
    lit = np.array([asm.inverse_dynamics_literal(q[k], qd[k], qdd[k], arm) for k in range(0, 81, 4)])
    for ref in (rnea(pin_model, q, qd, qdd), mj_inverse(mj_model, q, qd, qdd)):
        assert rel_err(tau, ref) <= TOL
        assert rel_err(lit, ref[::4]) <= TOL


def test_with_H_fails_the_same_check(  # type: ignore[no-untyped-def]
        arm, random_states, paper_move, pin_model) -> None:
    """Negative control (erratum 4): adding Appendix (c)'s H^e U breaks the agreement clearly."""
    q, qd, qdd = random_states
    bad = dyn.inverse_dynamics(q, qd, qdd, arm, include_H=True)
    assert rel_err(bad, rnea(pin_model, q, qd, qdd)) > 1e-3
    k = slice(0, 300, 10)
    lit = np.array([asm.inverse_dynamics_literal(q[i], qd[i], qdd[i], arm, include_H=True)
                    for i in range(300)[k]])
    assert np.abs(lit - bad[k]).max() < 1e-12  # fast and literal H variants agree with each other
    mq, mqd, mqdd = paper_move.q, paper_move.qd, paper_move.qdd
    bad_move = dyn.inverse_dynamics(mq, mqd, mqdd, arm, include_H=True)
    assert rel_err(bad_move, rnea(pin_model, mq, mqd, mqdd)) > 1e-6
    # H^e vanishes in planar motion (θ̇1 = 0): there the wrong variant happens to be right
    planar_qd = qd.copy()
    planar_qd[:, 0] = 0.0
    planar = dyn.inverse_dynamics(q, planar_qd, qdd, arm, include_H=True)
    assert rel_err(planar, rnea(pin_model, q, planar_qd, qdd)) <= TOL


def test_kinetic_energy_and_crba(arm, random_states, pin_model) -> None:  # type: ignore[no-untyped-def]
    """½ U̇ᵀ M U̇ = rigid-body kinetic energy; Jᵀ M J = CRBA."""
    import pinocchio as pin

    model, data = pin_model
    q, qd, _ = random_states
    for k in range(0, 300, 6):
        ke_ref = pin.computeKineticEnergy(model, data, q[k], qd[k])
        assert abs(asm.kinetic_energy(q[k], qd[k], arm) - ke_ref) <= 1e-12 * max(1.0, ke_ref)
        mq = pin.crba(model, data, q[k])
        mq = np.triu(mq) + np.triu(mq, 1).T
        assert np.abs(asm.joint_mass_matrix(q[k], arm) - mq).max() <= 1e-13


def test_global_C_is_dM_dt(arm, random_states) -> None:  # type: ignore[no-untyped-def]
    """Assembled C = dM/dt along the motion (central difference of M(θ ± h θ̇))."""
    q, qd, _ = random_states
    zero = np.zeros(4)
    h = 1e-6
    for k in range(0, 300, 30):
        sys0 = asm.assemble(q[k], qd[k], zero, arm)
        mp = asm.assemble(q[k] + h * qd[k], qd[k], zero, arm).M
        mm = asm.assemble(q[k] - h * qd[k], qd[k], zero, arm).M
        assert np.abs(sys0.C - (mp - mm) / (2 * h)).max() < 1e-8


def test_gravity_vector_matches_paper() -> None:
    """Check g = -g [0 1 0_5 1 0_8 1 0_8 1 0_8 1 0_4] (eq. 13)."""
    pattern = np.array([0, 1, *[0] * 5, 1, *[0] * 8, 1, *[0] * 8, 1, *[0] * 8, 1, *[0] * 4], float)
    assert pattern.size == 39
    assert np.array_equal(asm.gravity_vector(9.81), -9.81 * pattern)


def test_static_torques_hand_check(arm) -> None:  # type: ignore[no-untyped-def]
    """Arm horizontal, at rest: τ_wrist = g (m4 a_c4 + m_p a4), τ_elbow adds link 3 and the rest."""
    g = arm.gravity
    m2, m3, m4 = (lk.mass for lk in arm.links[1:])
    c2, c3, c4 = (lk.com for lk in arm.links[1:])
    mp = arm.payload_mass
    tau = dyn.inverse_dynamics(np.zeros(4), np.zeros(4), np.zeros(4), arm)
    t4 = g * (m4 * c4 + mp * arm.a4)
    t3 = t4 + g * (m3 * c3 + (m4 + mp) * arm.a3)
    t2 = t3 + g * (m2 * c2 + (m3 + m4 + mp) * arm.a2)
    assert np.allclose(tau, [0.0, t2, t3, t4], rtol=1e-13, atol=1e-13)


def test_errata_measured(arm, paper_move, pin_model) -> None:  # type: ignore[no-untyped-def]
    """The wrong readings are measurably wrong on the paper move (sizes reported in docs/FEM.md)."""
    q, qd, qdd = paper_move.q[::8], paper_move.qd[::8], paper_move.qdd[::8]
    ref = rnea(pin_model, q, qd, qdd)
    for opts, lo in (({"split": False}, 0.1), ({"shape": "eq6"}, 1e-3), ({"c_printed": True}, 0.01)):
        tau = np.array([asm.inverse_dynamics_literal(q[k], qd[k], qdd[k], arm, **opts)
                        for k in range(len(q))])
        assert np.abs(tau - ref).max() > lo, opts


def test_motor_side_torques(arm, random_states) -> None:  # type: ignore[no-untyped-def]
    q, qd, qdd = (x[:5] for x in random_states)
    tau = dyn.inverse_dynamics(q, qd, qdd, arm)
    tq = dyn.motor_side_torques(q, qd, qdd, arm)
    assert np.allclose(tq[:, 0], tau[:, 0]) and np.allclose(tq[:, 3], tau[:, 3])
    assert np.allclose(tq[:, 1], tau[:, 1] - tau[:, 2]) and np.allclose(tq[:, 2], tau[:, 2] - tau[:, 3])
    # virtual work: τ·θ̇ = T_q·q̇
    from arm_description.kinematics import motor_angles

    assert np.allclose((tau * qd).sum(axis=1), (tq * motor_angles(qd)).sum(axis=1), rtol=1e-13)


@pytest.mark.parametrize("bad", [np.zeros(3), np.zeros((2, 5)), np.array([0.0, np.nan, 0.0, 0.0])])
def test_inverse_dynamics_rejects_bad_input(arm, bad) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ValueError, match="theta"):
        dyn.inverse_dynamics(bad, np.zeros(4), np.zeros(4), arm)


def test_shape_mismatch(arm) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ValueError, match="shapes differ"):
        dyn.inverse_dynamics(np.zeros((2, 4)), np.zeros((3, 4)), np.zeros((2, 4)), arm)


def test_payload_changes_torque(arm) -> None:  # type: ignore[no-untyped-def]
    light = dyn.inverse_dynamics(np.zeros(4), np.zeros(4), np.zeros(4), arm.with_payload(0.0))
    heavy = dyn.inverse_dynamics(np.zeros(4), np.zeros(4), np.zeros(4), arm)
    assert np.isclose(heavy[3] - light[3], arm.gravity * arm.payload_mass * arm.a4, rtol=1e-13)
