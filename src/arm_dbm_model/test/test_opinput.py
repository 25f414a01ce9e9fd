"""The input operating point (u0, u_g(q)) and the identification's sanity checks, on known truth."""

from __future__ import annotations

import math

import numpy as np
import pytest

from arm_dbm_model.feedforward import invert_joint
from arm_dbm_model.models_io import (
    JointModels,
    ModelFileError,
    ModelSet,
    load_models,
    models_from_dict,
    save_models,
)
from arm_dbm_model.opinput import (
    GravityTerm,
    OperatingInput,
    eq19_speed,
    gravity_regressors,
    operating_input,
    sanity_flags,
    simulate_op,
    step_speed,
    terms_from_fit,
)
from arm_dbm_model.prbs import prbs_multilevel
from arm_dbm_model.search import structure_search
from arm_dbm_model.sriv import sriv
from arm_dbm_model.tf import TransferFunction

# An elbow-like motor: integrator with a 0.44 lag pole, driven through u - u_op(q).
TRUE = TransferFunction((-1.44, 0.44), (0.02,), 1)
U0, G_COS, G_SIN = 2.0, 12.0, -3.0
Q0 = -20.0  # deg: the record starts at rest here
TERMS = (GravityTerm("cos", "elbow", G_COS), GravityTerm("sin", "elbow", G_SIN))


def u_op(q_deg: np.ndarray | float) -> np.ndarray:
    q = np.radians(q_deg)
    return np.asarray(U0 + G_COS * np.cos(q) + G_SIN * np.sin(q))


def plant(u: np.ndarray, q0: float = Q0) -> np.ndarray:
    """Independent simulation of A y = B (u - u_op(y)) z^-1 from rest at q0 (absolute y)."""
    y = np.full(u.size + 2, q0)
    v = np.full(u.size + 2, 0.0)
    for k in range(u.size):
        i = k + 2
        y[i] = 1.44 * y[i - 1] - 0.44 * y[i - 2] + 0.02 * v[i - 1]
        v[i] = u[k] - u_op(y[i])
    return y[2:]


def record(seed: int, noise: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """Multi-level PRBS on a slow sweep of the holding input; pot-like output noise (deg).

    The sweep (the holding input of Q0 + 40 deg * sin) carries the joint across ~100 deg: over a
    narrow band cos, sin and a constant are nearly collinear (measured: +-15 deg leaves the sin
    coefficient off by 100 % at this noise), which is why the rig's bands are +-35..45 deg wide.
    """
    p = prbs_multilevel(2000, (-30.0, -15.0, 15.0, 30.0), 2, seed=seed)
    sweep = Q0 + 50.0 * np.sin(2 * np.pi * np.arange(2000) / 1000.0)
    u = u_op(sweep) + p
    y = plant(u)
    rng = np.random.default_rng(seed)
    return u, y + noise * rng.standard_normal(y.size)


def test_record_excites_a_wide_band_and_stays_bounded() -> None:
    _, y = record(1)
    assert 40.0 < np.ptp(y) < 200.0


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_gravity_offset_recovered(seed: int) -> None:
    u, y = record(seed)
    q = {"elbow": y}
    exo, labels = gravity_regressors(q, ["elbow"], 1)
    res = sriv(u, y, TRUE.structure, exo=[exo])
    assert np.max(np.abs(res.model.theta - TRUE.theta) / np.abs(TRUE.theta)) < 0.02
    terms = terms_from_fit(res.model, res.exo_coef, res.exo_se, labels)
    got = {t.fn: t.coeff for t in terms}
    assert got["cos"] == pytest.approx(G_COS, rel=0.05) and got["sin"] == pytest.approx(G_SIN, abs=0.6)
    # u0 relative to the first sample's y0: the constant part of u_op
    assert res.u0[0] == pytest.approx(U0, abs=0.5)
    # the holding input the model predicts across the band, against the truth's
    op = operating_input("elbow", res.model, {"u0": list(res.u0), "y0": list(res.y0), "u_g_terms": terms})
    assert op is not None
    band = np.linspace(np.min(y), np.max(y), 9)
    pred = [op.hold(float(b), {"elbow": float(b)}) for b in band]
    np.testing.assert_allclose(pred, u_op(band), atol=0.5)


def test_search_with_gravity_finds_the_structure_and_linear_alone_fits_worse() -> None:
    u, y = record(4)
    exo, _ = gravity_regressors({"elbow": y}, ["elbow"], 1)
    with_g = structure_search(u, y, exo=[exo])
    assert with_g.best.structure == TRUE.structure and with_g.best.rt2 > 0.9999
    plain = structure_search(u, y)
    assert plain.best.rt2 < with_g.best.rt2 - 1e-3  # a constant u0 cannot carry the holding curve


def test_simulate_op_matches_the_independent_plant() -> None:
    u, _ = record(5, noise=0.0)
    op = OperatingInput("elbow", U0, Q0, 0.0, TERMS)
    np.testing.assert_allclose(simulate_op(TRUE, u, op), plant(u), atol=1e-9)


def test_inverse_with_operating_input_drives_the_plant_along_the_plan() -> None:
    op = OperatingInput("elbow", U0, Q0, 0.0, TERMS)
    N = 81
    s = np.linspace(0.0, 1.0, N)
    plan = Q0 + 60.0 * (10 * s**3 - 15 * s**4 + 6 * s**5)  # quintic, rest to rest
    target = np.concatenate([plan, np.full(25, plan[-1])])
    target[1:2] = target[0]  # the node's clamp (d = 1)
    u, method = invert_joint(TRUE, target, "deviation", offset=op.along(target, {"elbow": target}))
    assert method == "exact"
    assert u[0] == pytest.approx(float(u_op(Q0)))  # the start hold holds the start
    assert u[-1] == pytest.approx(float(u_op(plan[-1])), abs=1e-6)  # and the goal hold the goal
    y = plant(u)
    np.testing.assert_allclose(y, target[: y.size], atol=1e-6)  # u_k puts y_{k+1} on target_{k+1}
    # bounded: the limits leave room for the operating input
    u_b, method_b = invert_joint(TRUE, target * 0 + target, "deviation",
                                 offset=op.along(target, {"elbow": target}) + 80.0)
    assert method_b == "bounded" and np.all(u_b <= 100.0 + 1e-9)


def test_models_file_round_trip_and_refusals(tmp_path) -> None:
    terms = (GravityTerm("cos", "elbow", 12.0, 0.1), GravityTerm("sin", "elbow", -3.0, 0.2))
    stats = {"rt2": 0.99, "y0": [-20.0], "u0": [2.0], "u_g_terms": terms, "flags": ["elbow: test flag"],
             "checks": {"max_pole": 1.0}}
    ms = ModelSet({"elbow": JointModels(linear=TRUE, linear_stats=stats)}, 0.04)
    path = tmp_path / "m.yaml"
    save_models(ms, path)
    back = load_models(path)
    op = back.operating_input("elbow")
    assert op is not None and op.u0 == 2.0 and op.terms == terms
    assert back.joints["elbow"].linear_stats["flags"] == ["elbow: test flag"]
    lin = {"structure": [2, 1, 1], "a": [-1.44, 0.44], "b": [0.02], "u0": [1.0],
           "u_g": [{"fn": "tan", "angle": "elbow", "coeff": 1.0}]}
    base = {"joints": {"elbow": {"linear": lin}}}
    with pytest.raises(ModelFileError, match=r"u_g\[0\].*fn must be one of"):
        models_from_dict(base)
    base["joints"]["elbow"]["linear"]["u_g"] = [{"fn": "cos", "angle": "wrist", "coeff": 1.0}]
    with pytest.raises(ModelFileError, match="angle 'wrist' is not a joint"):
        models_from_dict(base)
    base["joints"]["elbow"]["linear"]["u_g"] = [{"fn": "cos", "angle": "elbow", "coef": 1.0}]
    with pytest.raises(ModelFileError, match=r"unknown key\(s\) \['coef'\]"):
        models_from_dict(base)
    del base["joints"]["elbow"]["linear"]["u0"]
    base["joints"]["elbow"]["linear"]["u_g"] = [{"fn": "cos", "angle": "elbow", "coeff": 1.0}]
    with pytest.raises(ModelFileError, match="needs u0"):
        models_from_dict(base)


def test_unstable_poles_are_flagged() -> None:
    # The shipped shoulder model of issue 13 had complex poles of modulus 1.00083.
    r, th = 1.00083, 0.05
    shoulder = TransferFunction((-2 * r * math.cos(th), r * r), (0.01, 0.01), 1)
    flags, info = sanity_flags("shoulder", shoulder)
    assert info["max_pole"] == pytest.approx(r) and len(flags) == 1 and "complex pole" in flags[0]
    # an estimated integrator a hair above 1 is not flagged; a real pole at 1.01 is
    assert not sanity_flags("slew", TransferFunction((-1.8003, 0.8003 * 1.0), (0.01,), 1))[0]
    assert "real pole" in sanity_flags("x", TransferFunction((-1.01,), (0.01,), 1))[0][0]
    assert not sanity_flags("stable", TRUE)[0]


def test_step_speed_against_eq19() -> None:
    # The integrator's steady speed B(1)/A'(1) per sample: 0.02/0.56 deg per sample per unit u.
    want = 0.02 / 0.56 / 0.04
    assert step_speed(TRUE) == pytest.approx(want, rel=1e-3)
    assert eq19_speed(2.0, 4.0, 12.0) == pytest.approx(math.degrees(2.0 * 12.0 / 100.0 / 4.0))
    flags, info = sanity_flags("elbow", TRUE, expected_speed=want * 1.25)
    assert not flags and info["speed_ratio"] == pytest.approx(0.8, rel=1e-3)
    flags, info = sanity_flags("elbow", TRUE, expected_speed=want * 2.9)  # issue 13's elbow: 2.9x low
    assert len(flags) == 1 and "eq. 19" in flags[0] and "-66 %" in flags[0]


def test_planner_and_offline_sequence_add_the_operating_input(tmp_path) -> None:
    from arm_dbm_model.feedforward import FeedforwardPlanner, feedforward_sequence
    from arm_dbm_model.tf import ModelError

    stats = {"y0": [Q0], "u0": [U0], "u_g_terms": TERMS}
    wrist = TransferFunction((-1.5, 0.5), (0.05,), 1)
    ms = ModelSet({"elbow": JointModels(linear=TRUE, linear_stats=stats),
                   "wrist": JointModels(linear=wrist, linear_stats={"y0": [0.0]})}, 0.04)
    path = tmp_path / "m.yaml"
    save_models(ms, path)
    ms = load_models(path)
    planner = FeedforwardPlanner(ms, "linear", ("elbow", "wrist"))
    start = np.array([Q0, 10.0])
    hold = planner.hold_input(start)  # no plan: the holding inputs (Table 2-like wrist: 0)
    assert hold[0] == pytest.approx(float(u_op(Q0))) and hold[1] == 0.0
    N = 81
    s = np.linspace(0.0, 1.0, N)
    plan = np.stack([Q0 + 60.0 * (10 * s**3 - 15 * s**4 + 6 * s**5), np.full(N, 10.0)], axis=1)
    table = planner.set_plan(("elbow", "wrist"), 0.04 * np.arange(N), np.radians(plan))
    assert table.u[0, 0] == pytest.approx(float(u_op(Q0)))
    assert table.u[-1, 0] == pytest.approx(float(u_op(plan[-1, 0])), abs=1e-6)
    u_seq, _ = feedforward_sequence(plan, path, 0.04, joints=("elbow", "wrist"))
    np.testing.assert_allclose(u_seq[:N, 0], table.u[:N, 0], atol=1e-9)
    # u_g of a joint needs its angles among the planner's joints
    bad = ModelSet({"elbow": JointModels(linear=TRUE, linear_stats={**stats, "u_g_terms": (
        GravityTerm("cos", "wrist", 1.0),)}), "wrist": JointModels(linear=wrist)}, 0.04)
    with pytest.raises(ModelError, match="u_g needs the angles of"):
        FeedforwardPlanner(bad, "linear", ("elbow",))
    with pytest.raises(ModelError, match="u_g needs the angles of"):
        save_models(bad, tmp_path / "b.yaml")
        feedforward_sequence(plan[:, :1], tmp_path / "b.yaml", 0.04, joints=("elbow",))
    # an operating input at the limit leaves nothing for the move
    with pytest.raises(ModelError, match="reaches ±100"):
        invert_joint(TRUE, plan[:, 0], "deviation", offset=np.full(N, 100.0))
