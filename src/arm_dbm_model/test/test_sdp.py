"""SDP estimation (eq. 16-17) with known truth, and the identifiability check."""

from __future__ import annotations

import numpy as np
import pytest

from arm_dbm_model.models_io import load_models
from arm_dbm_model.prbs import prbs_binary, prbs_multilevel
from arm_dbm_model.sdp_estimation import SDPIdentifiabilityError, check_identifiability, sdp_fit

TRUE = load_models().joints["slew"].sdp
TERMS_A = ["u[k-1]:0,2", "u[k-1]:0,1"]
TERMS_B = ["u[k-1]:0,2"]


def noisy(u: np.ndarray, seed: int) -> tuple[np.ndarray, np.ndarray]:
    assert TRUE is not None
    x = TRUE.simulate(u)
    rng = np.random.default_rng(seed)
    return x + 0.05 * np.std(x) * rng.standard_normal(x.size), x


def test_multilevel_sdp_slew_fit_validates() -> None:
    assert TRUE is not None
    u = prbs_multilevel(2000, clock=3, seed=1)
    y, _ = noisy(u, 1)
    res = sdp_fit(
        u, y, (2, 1, 1), TERMS_A, TERMS_B, form="absolute"
    )  # data about y0 = 0 with noise on the release sample: the known operating point 0
    assert res.warnings == []
    assert res.rt2 > 0.99
    uv = prbs_multilevel(2000, clock=3, seed=11)  # fresh validation data
    xv = TRUE.simulate(uv)
    xm = res.model.simulate(uv)
    rt2_val = 1 - np.var(xv - xm) / np.var(xv)
    assert rt2_val >= 0.99
    # the state-dependent b1 coefficient is recovered (the paper's -5.18e-7)
    assert res.model.b[0].coeffs[1] == pytest.approx(-5.18e-7, rel=0.1)


def test_binary_prbs_sdp_is_refused() -> None:
    assert TRUE is not None
    u = prbs_binary(2000, 50, clock=3, seed=2)
    y, _ = noisy(u, 2)
    with pytest.raises(SDPIdentifiabilityError, match="binary PRBS makes u\\^2 constant") as exc:
        sdp_fit(u, y, (2, 1, 1), TERMS_A, TERMS_B)
    assert exc.value.condition > 1e12
    # the same check with a multi-level input passes
    um = prbs_multilevel(2000, clock=3, seed=2)
    ym, _ = noisy(um, 2)
    cond, warnings = check_identifiability(TRUE, um, ym)
    assert cond < 1e5 and warnings == []
