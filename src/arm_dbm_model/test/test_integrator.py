"""The pole fixed at 1 (SRIV on the velocity) and the search's admissibility, on known truth."""

from __future__ import annotations

import numpy as np
import pytest

from arm_dbm_model.identify_cli import main as dbm_identify
from arm_dbm_model.integrator import angle_rt2, integrate, integrate_result, velocity_data, velocity_search
from arm_dbm_model.opinput import OperatingInput, gravity_regressors, simulate_op, terms_from_fit
from arm_dbm_model.prbs import prbs_multilevel
from arm_dbm_model.search import NoAdmissibleError, structure_search
from arm_dbm_model.sriv import sriv
from arm_dbm_model.tf import TransferFunction

# An elbow-like motor (as test_opinput.py): integrator with a 0.44 lag pole, through u - u_op(q).
TRUE = TransferFunction((-1.44, 0.44), (0.02,), 1)
U0, G_COS, G_SIN = 2.0, 12.0, -3.0
Q0 = -20.0


def u_op(q_deg: np.ndarray) -> np.ndarray:
    q = np.radians(q_deg)
    return np.asarray(U0 + G_COS * np.cos(q) + G_SIN * np.sin(q))


def plant(u: np.ndarray, q0: float = Q0) -> np.ndarray:
    """Independent simulation of A y = B (u - u_op(y)) z^-1 from rest at q0."""
    y = np.full(u.size + 2, q0)
    v = np.zeros(u.size + 2)
    for k in range(u.size):
        i = k + 2
        y[i] = 1.44 * y[i - 1] - 0.44 * y[i - 2] + 0.02 * v[i - 1]
        v[i] = u[k] - u_op(y[i])
    return y[2:]


def record(seed: int, sweep_deg: float, noise: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """Multi-level PRBS on a slow sweep of the holding input (+- sweep_deg about Q0)."""
    p = prbs_multilevel(2000, (-30.0, -15.0, 15.0, 30.0), 2, seed=seed)
    sweep = Q0 + sweep_deg * np.sin(2 * np.pi * np.arange(2000) / 1000.0)
    u = u_op(sweep) + p
    y = plant(u)
    return u, y + noise * np.random.default_rng(seed).standard_normal(y.size)


def test_integrate_puts_the_pole_at_one_and_keeps_b_and_d() -> None:
    vel = TransferFunction((-0.44,), (0.02, 0.01), 3)
    ang = integrate(vel)
    np.testing.assert_allclose(ang.a, [-1.44, 0.44], atol=1e-15)
    assert ang.b == vel.b and ang.delay == 3
    assert np.min(np.abs(ang.poles() - 1.0)) < 1e-12


@pytest.mark.parametrize("seed", range(1, 11))
@pytest.mark.parametrize("sweep", [15.0, 50.0])
def test_velocity_search_recovers_model_and_gravity_term(seed: int, sweep: float) -> None:
    u, y = record(seed, sweep)
    q = {"elbow": y}
    sr = velocity_search(u, y, exo_for=lambda d: [gravity_regressors(q, ["elbow"], d)[0]])
    res = integrate_result(sr.best)
    assert res.structure == TRUE.structure
    assert np.max(np.abs(res.model.theta - TRUE.theta) / np.abs(TRUE.theta)) < 0.03
    terms = {t.fn: t.coeff for t in terms_from_fit(res.model, res.exo_coef, res.exo_se,
                                                   gravity_regressors(q, ["elbow"], 1)[1])}
    # the holding input over the band the record covered, against the truth's
    op = OperatingInput("elbow", float(res.u0[0]), 0.0, 0.0, ())
    band = np.linspace(np.min(y), np.max(y), 9)
    r = np.radians(band)
    pred = op.u0 + terms["cos"] * np.cos(r) + terms["sin"] * np.sin(r)
    np.testing.assert_allclose(pred, u_op(band), atol=0.5)


def test_free_denominator_trades_a_pole_against_the_gravity_term_on_a_narrow_band() -> None:
    """Why the pole is fixed: the free fit's holding input is off where the fixed one's is right."""
    errs_free, errs_fixed = [], []
    for seed in range(1, 11):
        u, y = record(seed, 15.0, noise=0.1)
        q = {"elbow": y}
        band = np.linspace(np.min(y), np.max(y), 9)
        exo1 = gravity_regressors(q, ["elbow"], 1)
        free = sriv(u, y, TRUE.structure, exo=[exo1[0]])  # free A (the search may refuse it)
        rows = exo1[0]
        fixed = integrate_result(velocity_search(u, y, 2, (1,), (1,), exo_for=lambda d, r=rows: [r]).best)
        for res, errs in ((free, errs_free), (fixed, errs_fixed)):
            t = {x.fn: x.coeff for x in terms_from_fit(res.model, res.exo_coef, res.exo_se, exo1[1])}
            r = np.radians(band)
            errs.append(np.max(np.abs(res.u0[0] + t["cos"] * np.cos(r) + t["sin"] * np.sin(r) - u_op(band))))
    assert np.median(errs_fixed) < 0.5
    assert np.median(errs_free) > 2 * np.median(errs_fixed)


def test_angle_rt2_matches_an_independent_simulation() -> None:
    u, y = record(3, 50.0, noise=0.05)
    q = {"elbow": y}
    exo = [gravity_regressors(q, ["elbow"], 1)[0]]
    uv, v = velocity_data(u, y)
    sr = velocity_search(u, y, 2, (1,), (1,), exo_for=lambda d: exo)
    res = integrate_result(sr.best)
    y0 = float(y[0])
    got = angle_rt2(res, u, y, y0, exo)
    # independent: the model with its own angle in u_g from rest at the record's start
    terms = terms_from_fit(res.model, res.exo_coef, res.exo_se, gravity_regressors(q, ["elbow"], 1)[1])
    op = OperatingInput("elbow", float(res.u0[0]), y0, 0.0, tuple(terms))
    sim = simulate_op(res.model, u, op)
    indep = 1.0 - np.var(y - sim) / np.var(y - y0)
    assert got > 0.999 and indep > 0.99
    assert uv.size == v.size == u.size - 1


def _unstable_record() -> tuple[np.ndarray, np.ndarray]:
    """Output of a first-order model with a real pole at 1.02: every fit of it is unstable."""
    u = prbs_multilevel(300, (-1.0, -0.5, 0.5, 1.0), 3, seed=2)
    y = np.zeros(u.size)
    for k in range(1, u.size):
        y[k] = 1.02 * y[k - 1] + 0.5 * u[k - 1]
    return u, y + 1e-3 * np.random.default_rng(2).standard_normal(u.size)


def test_search_with_no_admissible_candidate_raises_instead_of_choosing_one() -> None:
    u, y = _unstable_record()
    with pytest.raises(NoAdmissibleError, match=r"no admissible structure among 4 candidates.*1\.02"):
        structure_search(u, y, [(1, 1, 1), (1, 2, 1), (2, 1, 1), (2, 2, 1)], form="absolute", offset=False)


def test_a_candidate_whose_estimation_fails_is_skipped_and_listed() -> None:
    u, y = record(2, 50.0)
    q = {"elbow": y}

    def exo(d: int) -> list[np.ndarray]:
        rows = gravity_regressors(q, ["elbow"], d)[0]
        return [rows[:, :-5]] if d == 2 else [rows]  # wrong length for d = 2: that fit fails

    sr = structure_search(u, y, [(2, 1, 1), (2, 1, 2), (1, 1, 1)], exo=exo)
    assert [s for s, _ in sr.failed] == [(2, 1, 2)]
    assert sr.best.structure == (2, 1, 1)
    assert "skipped, its estimation failed" in sr.table()


def test_cli_no_admissible_structure_is_a_clear_error_naming_the_joint(tmp_path, capsys) -> None:
    u, y = _unstable_record()
    csv = tmp_path / "d.csv"
    np.savetxt(csv, np.c_[u, y], delimiter=",", header="u_wrist,y_wrist", comments="")
    out = tmp_path / "m.yaml"
    rc = dbm_identify([str(csv), "--out", str(out), "--max-n", "2", "--max-m", "2", "--max-delay", "1",
                       "--absolute", "--no-speed-check"])
    assert rc == 2 and not out.exists()
    err = capsys.readouterr().err
    assert "error: joint 'wrist': no admissible structure" in err and "Traceback" not in err


def test_cli_integrator_round_trip_and_usage_errors(tmp_path, capsys) -> None:
    from arm_dbm_model.models_io import load_models

    u, y = record(6, 50.0)
    csv = tmp_path / "d.csv"
    np.savetxt(csv, np.c_[u, y], delimiter=",", header="u_elbow,y_elbow", comments="")
    for extra in ([], ["--structure", "2", "1", "1"]):
        out = tmp_path / "m.yaml"
        rc = dbm_identify([str(csv), "--out", str(out), "--gravity", "elbow", "--integrator", "elbow",
                           "--no-speed-check", *extra])
        assert rc == 0
        jm = load_models(out).joints["elbow"]
        st = jm.linear_stats
        assert jm.linear.structure == TRUE.structure and st["integrator"] is True
        assert 1.0 + sum(jm.linear.a) == pytest.approx(0.0, abs=1e-12)
        np.testing.assert_allclose(jm.linear.theta, TRUE.theta, rtol=0.03)
        assert st["rt2"] > 0.999 and 0.0 < st["rt2_velocity"] < st["rt2"]
        op = load_models(out).operating_input("elbow")
        assert op is not None
        band = np.linspace(np.min(y), np.max(y), 9)
        pred = [op.hold(float(b), {"elbow": float(b)}) for b in band]
        np.testing.assert_allclose(pred, u_op(band), atol=0.5)
    capsys.readouterr()
    bad = tmp_path / "x.yaml"
    assert dbm_identify([str(csv), "--out", str(bad), "--integrator", "elbow", "--absolute"]) == 2
    assert "--integrator needs the deviation form" in capsys.readouterr().err
    assert dbm_identify([str(csv), "--out", str(tmp_path / "x.yaml"), "--integrator", "wrist"]) == 2
    assert "--integrator: joints ['wrist'] are not in the data" in capsys.readouterr().err
    assert dbm_identify([str(csv), "--out", str(tmp_path / "x.yaml"), "--integrator", "elbow",
                         "--structure", "0", "1", "1"]) == 2
    assert "--integrator needs n >= 1" in capsys.readouterr().err
