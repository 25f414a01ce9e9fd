"""The structure search on data with known truth: all four Table 2 linear models, 1 % and 5 % noise.

Issue 13 measured the earlier absolute rule (R_T^2 within 0.002 of the best, then YIC) on this kind
of data: the true structure was chosen for the elbow 2/20 and 0/20 times (1 % / 5 % noise), the
slew 12/20 and 5/20. The relative rule (sigma^2 within (1 + kappa) of the best, then YIC) with the
offset nuisance parameter of the deviation form must find every model in >= 95 % of the seeds.
"""

from __future__ import annotations

import numpy as np
import pytest

from arm_dbm_model.prbs import prbs_binary
from arm_dbm_model.search import KAPPA, candidates, structure_search
from arm_dbm_model.sriv import sriv
from arm_dbm_model.synthetic import N, table2

MODELS = table2()
SEEDS = range(10)


def record(joint: str, seed: int, noise: float, y_op: float = 25.0) -> tuple[np.ndarray, np.ndarray]:
    """PRBS ±50 (clock 2) through the Table 2 model, about an operating point, plus output noise."""
    u = prbs_binary(N, 50.0, clock=2, seed=seed + 11)
    x = MODELS[joint].simulate(u)
    rng = np.random.default_rng(977 * seed + 5)
    return u, y_op + x + noise * np.std(x) * rng.standard_normal(N)


@pytest.mark.parametrize("noise", [0.01, 0.05])
@pytest.mark.parametrize("joint", ["slew", "shoulder", "elbow", "wrist"])
def test_search_finds_every_table2_structure(joint: str, noise: float) -> None:
    true = MODELS[joint].structure
    grid = candidates()
    assert len(grid) == 54 and true in grid  # the full default grid, delays 1..6 included
    picks = [structure_search(*record(joint, seed, noise)).best.structure for seed in SEEDS]
    rate = sum(p == true for p in picks) / len(picks)
    assert rate >= 0.95, f"{joint} at {noise:.0%} noise: true {true}, picked {picks}"


def test_the_rule_as_documented() -> None:
    # Recompute the choice from the ranked candidates: smallest YIC among sigma^2 <= (1 + kappa) min.
    u, y = record("elbow", 0, 0.01)
    sr = structure_search(u, y)
    assert sr.kappa == KAPPA
    ok = [r for r in sr.ranked
          if r.converged and np.isfinite(r.yic) and np.max(np.abs(r.model.poles())) <= 1.001]
    s2 = min(r.sigma2 for r in ok)
    want = min((r for r in ok if r.sigma2 <= (1 + KAPPA) * s2 * (1 + 1e-9)), key=lambda r: r.yic)
    assert sr.best is want and want.structure == MODELS["elbow"].structure
    # kappa = 0 keeps only the smallest residual variance: an over-parametrised model, not the truth.
    tight = structure_search(u, y, kappa=0.0)
    assert tight.best.sigma2 == s2 and tight.best.structure != MODELS["elbow"].structure
    last = sr.table().splitlines()[-1]
    assert f"kappa = {KAPPA:g}" in last and "most negative YIC" in last


@pytest.mark.parametrize("joint", ["slew", "shoulder", "elbow", "wrist"])
def test_fixed_structure_within_3_percent_at_5_percent_noise(joint: str) -> None:
    true = MODELS[joint]
    for seed in SEEDS:
        u, y = record(joint, seed, 0.05)
        res = sriv(u, y, true.structure)  # deviation form, offset estimated
        err = float(np.max(np.abs(res.model.theta - true.theta) / np.abs(true.theta)))
        assert err < 0.03, f"{joint} seed {seed}: relative parameter error {err:.4f}"
        # the operating point: no input offset in the truth
        assert abs(res.u0[0]) < 0.5


def test_kappa_is_checked() -> None:
    u, y = record("wrist", 0, 0.01)
    with pytest.raises(ValueError, match="kappa"):
        structure_search(u, y, [(2, 1, 1)], kappa=-1.0)
