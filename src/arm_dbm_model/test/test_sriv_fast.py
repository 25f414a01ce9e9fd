"""The fast SRIV (``sriv.sriv``) against the straightforward one (``sriv_reference``), same data."""

from __future__ import annotations

import numpy as np
import pytest

from arm_dbm_model.sriv import SrivResult, sriv
from arm_dbm_model.sriv_reference import simulate_fit_reference, sriv_reference
from arm_dbm_model.synthetic import simulate, table2

MODELS = table2()


def max_rel(fast: SrivResult, ref: SrivResult) -> float:
    """Largest relative difference over the estimate and every statistic."""
    pairs = [
        (fast.model.theta, ref.model.theta),
        (fast.se, ref.se),
        (fast.covariance, ref.covariance),
        (
            np.array([fast.sigma2, fast.rt2, fast.yic, fast.aic]),
            np.array([ref.sigma2, ref.rt2, ref.yic, ref.aic]),
        ),
    ]
    return max(float(np.max(np.abs(a - b) / np.abs(b))) for a, b in pairs)


def test_fast_sriv_equals_reference_shoulder() -> None:
    true = MODELS["shoulder"]
    u, y, _ = simulate(true, seed=1)
    u2, y2, _ = simulate(true, seed=2)
    for args in ((u, y), ([u, u2[:1200]], [y, y2[:1200] + 25.0])):
        fast, ref = (
            sriv(*args, true.structure, form="absolute"),
            sriv_reference(*args, true.structure, form="absolute"),
        )
        assert fast.iterations == ref.iterations and fast.converged and ref.converged
        assert fast.n_samples == ref.n_samples
        assert max_rel(fast, ref) < 1e-9
        for h_fast, h_ref in zip(fast.history, ref.history, strict=True):
            np.testing.assert_allclose(h_fast, h_ref, rtol=1e-9)


@pytest.mark.parametrize("joint", ["slew", "elbow", "wrist"])
def test_fast_sriv_equals_reference_second_order(joint: str) -> None:
    # With n = 2 and a pole near 1 the IV normal equations (initial-condition modes included)
    # are ill-conditioned: the reference itself moves by ~5e-7 relative on the slew when only the
    # summation order of its products changes (rows reversed), and iterated to 1e-12 neither
    # implementation settles (both wander at ~4e-7). At that level the relative change of an
    # iteration lands on either side of the 1e-7 tolerance, so the counts may differ by one and
    # the statistics by ~2e-6 (measured on the slew); the bound leaves room for another CPU's
    # summation order. All of it is far below the standard errors (~0.5 % of the parameters).
    true = MODELS[joint]
    u, y, _ = simulate(true, seed=3)
    fast, ref = (
        sriv(u, y, true.structure, form="absolute"),
        sriv_reference(u, y, true.structure, form="absolute"),
    )
    assert abs(fast.iterations - ref.iterations) <= 1 and fast.converged and ref.converged
    assert max_rel(fast, ref) < 1e-5
    assert np.all(np.abs(fast.model.theta - ref.model.theta) < 1e-3 * fast.se)


@pytest.mark.parametrize("joint", ["slew", "shoulder", "elbow", "wrist"])
def test_simulate_data_fit_equals_lstsq_reference(joint: str) -> None:
    true = MODELS[joint]
    u, y, _ = simulate(true, seed=4)
    off = true.theta * (1.0 + 1e-3 * np.random.default_rng(0).standard_normal(true.theta.size))
    for theta in (true.theta, off):
        mdl = type(true).from_structure(true.structure, theta)
        fast, ref = mdl.simulate_data(u, y), simulate_fit_reference(mdl, u, y)
        assert np.max(np.abs(fast - ref)) < 1e-9 * np.max(np.abs(ref))
        assert np.var(y - fast) == pytest.approx(np.var(y - ref), rel=1e-9)


@pytest.mark.parametrize("joint", ["shoulder", "slew"])
def test_search_with_fast_and_reference_sriv_agrees(joint: str, monkeypatch: pytest.MonkeyPatch) -> None:
    # Well-posed candidates agree closely; over-parametrised ones with an unstable pole (the R_T^2
    # of a diverging simulation) or an iteration wandering at the 1e-7 tolerance depend on
    # rounding in either implementation, so only the admissible, converged ones are compared.
    from arm_dbm_model import search

    u, y, _ = simulate(MODELS[joint])
    cands = search.candidates(range(1, 3), range(1, 3), range(1, 7))
    fast = search.structure_search(u, y, cands, form="absolute")
    monkeypatch.setattr(search, "sriv", sriv_reference)
    ref = search.structure_search(u, y, cands, form="absolute")
    assert fast.best.structure == ref.best.structure == MODELS[joint].structure
    assert [r.structure for r in fast.ranked[:3]] == [r.structure for r in ref.ranked[:3]]
    by_ref = {r.structure: r for r in ref.ranked}
    compared = 0
    for r in fast.ranked:
        q = by_ref[r.structure]
        if search._admissible(r, search.MAX_POLE) and search._admissible(q, search.MAX_POLE):
            assert r.rt2 == pytest.approx(q.rt2, rel=1e-6) and r.yic == pytest.approx(q.yic, rel=1e-4)
            compared += 1
    assert compared >= 10
