"""SRIV, LS-ARX and the structure search against data with known truth (Table 2 models)."""

from __future__ import annotations

import numpy as np
import pytest

from arm_dbm_model.search import candidates, structure_search
from arm_dbm_model.sriv import DataError, arx, sriv, stabilise
from arm_dbm_model.synthetic import simulate, table2
from arm_dbm_model.tf import TransferFunction

MODELS = table2()


def rel_err(est: TransferFunction, true: TransferFunction) -> float:
    return float(np.max(np.abs(est.theta - true.theta) / np.abs(true.theta)))


@pytest.mark.parametrize("joint", ["slew", "shoulder"])
def test_sriv_recovers_table2_at_fixed_structure(joint: str) -> None:
    true = MODELS[joint]
    u, y, _ = simulate(true)
    res = sriv(
        u, y, true.structure, form="absolute"
    )  # data about y0 = 0 with noise on the release sample: the known operating point 0
    assert res.converged and res.iterations <= 10
    assert rel_err(res.model, true) < 0.02
    # The standard errors are honest: the error is within a few of them.
    assert np.all(np.abs(res.model.theta - true.theta) < 5 * res.se)
    assert res.rt2 > 0.99
    # LS-ARX is biased by the output noise on the slew (docs/DESIGN.md section 5).
    if joint == "slew":
        assert rel_err(arx(u, y, true.structure).model, true) > 0.2


def test_sriv_several_experiments_and_offset() -> None:
    true = MODELS["slew"]
    u1, y1, _ = simulate(true, seed=1)
    u2, y2, _ = simulate(true, seed=2)
    res = sriv([u1, u2 + 0.0], [y1, y2 + 40.0], true.structure)  # the second record starts at 40 deg
    assert rel_err(res.model, true) < 0.02
    assert res.n_samples == 2 * (u1.size - true.start)


def test_search_picks_the_shoulder_structure() -> None:
    true = MODELS["shoulder"]
    u, y, _ = simulate(true)
    sr = structure_search(u, y, candidates(range(1, 3), range(1, 3), range(1, 7)), form="absolute")
    assert sr.best.structure == (1, 1, 4)
    assert sr.ranked[0] is sr.best
    text = sr.table(5)
    assert "[1 1 4]" in text and "YIC" in text


def test_search_picks_the_slew_structure() -> None:
    true = MODELS["slew"]
    u, y, _ = simulate(true)
    sr = structure_search(u, y, candidates(range(1, 4), range(1, 3), range(1, 4)), form="absolute")
    assert sr.best.structure == (2, 1, 1)


def test_stabilise_clips_roots() -> None:
    den = stabilise([-1.808, 0.808])
    assert np.max(np.abs(np.roots(den))) == pytest.approx(0.999)
    assert np.allclose(stabilise([-0.5]), [1, -0.5])


@pytest.mark.parametrize(
    "u, y, match",
    [
        (np.ones(500), np.arange(500.0), "constant input"),
        (np.r_[np.ones(10), -np.ones(5)], np.arange(15.0), "too short"),
        (np.r_[np.ones(100), -np.ones(100)], np.r_[np.arange(199.0), np.nan], "not finite at sample 199"),
        (np.ones(100), np.ones(99), "u has 100 samples but y has 99"),
        (np.r_[np.zeros(499), 5.0], np.sin(np.arange(500.0)), "the input never acts within the record"),
    ],
)
def test_bad_data(u: np.ndarray, y: np.ndarray, match: str) -> None:
    with pytest.raises(DataError, match=match):
        sriv(u, y, (2, 1, 1))


def test_tf_properties() -> None:
    slew = MODELS["slew"]
    assert slew.is_integrator() and slew.steady_gain() == np.inf
    assert slew.steady_speed() == pytest.approx(0.0107 / 0.192 / 0.04)
    sh = MODELS["shoulder"]
    assert sh.steady_gain() == pytest.approx(0.0335 / 0.005)
    assert sh.is_minimum_phase() and not TransferFunction((-0.5,), (1.0, 2.0), 1).is_minimum_phase()
    u = np.r_[np.zeros(3), np.ones(20)]
    y = sh.simulate(u)
    assert y[3 + 4 - 1] == 0.0 and y[3 + 4] == pytest.approx(0.0335)
