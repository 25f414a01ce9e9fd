"""Exact and bounded inversion of linear and SDP models."""

from __future__ import annotations

import numpy as np
import pytest

from arm_dbm_model.inversion import (
    NonMinimumPhaseError,
    bounded_inverse,
    invert_linear,
    invert_sdp,
    simulate_inputs,
)
from arm_dbm_model.models_io import load_models
from arm_dbm_model.tf import TransferFunction

MS = load_models()


def quintic(n: int, amp: float, rest: int) -> np.ndarray:
    s = np.linspace(0, 1, n)
    return np.r_[np.zeros(rest), amp * (10 * s**3 - 15 * s**4 + 6 * s**5), np.full(rest, amp)]


@pytest.mark.parametrize("joint", ["slew", "shoulder", "elbow", "wrist"])
@pytest.mark.parametrize("kind", ["linear", "sdp"])
def test_invert_then_simulate(joint: str, kind: str) -> None:
    mdl = MS.model(joint, kind)
    d = mdl.structure[2]
    target = quintic(81, 30.0, d + 2)  # feasible: at rest for the first d samples
    if kind == "linear":
        assert isinstance(mdl, TransferFunction)
        u = invert_linear(mdl, target)
    else:
        res = invert_sdp(mdl, target)  # type: ignore[arg-type]
        assert not res.saturated.any()
        u = res.u
    y = simulate_inputs(mdl, u, target[0])
    assert np.max(np.abs(y - target)) < 1e-9
    assert np.max(np.abs(u)) <= 100


def test_bounded_inverse_beats_clipping() -> None:
    slew = MS.model("slew")
    assert isinstance(slew, TransferFunction)
    target = quintic(41, -150.0, 30)
    u_exact = invert_linear(slew, target)
    assert np.max(np.abs(u_exact)) > 100  # the move saturates
    y_clip = simulate_inputs(slew, np.clip(u_exact, -100, 100), target[0])
    res = bounded_inverse(slew, target)
    assert np.max(np.abs(res.u)) <= 100 + 1e-9
    y_b = simulate_inputs(slew, res.u, target[0])
    rms_clip = np.sqrt(np.mean((y_clip - target) ** 2))
    rms_b = np.sqrt(np.mean((y_b - target) ** 2))
    assert rms_b < 0.5 * rms_clip


def test_non_minimum_phase() -> None:
    nmp = TransferFunction((-1.808, 0.808), (0.005, 0.0107), 1)  # zero at -2.14
    target = quintic(81, -30.0, 5)
    with pytest.raises(NonMinimumPhaseError, match="non-minimum-phase"):
        invert_linear(nmp, target)
    diverging = invert_linear(nmp, target, check=False)
    assert np.max(np.abs(diverging)) > 1e6
    res = bounded_inverse(nmp, target)
    y = simulate_inputs(nmp, res.u, target[0])
    assert np.max(np.abs(res.u)) <= 100
    assert np.sqrt(np.mean((y - target) ** 2)) < 0.05


def test_sdp_bounded_inverse_within_limits() -> None:
    mdl = MS.model("slew", "sdp")
    target = quintic(41, -150.0, 5)
    res = bounded_inverse(mdl, target, max_nfev=5)
    assert np.max(np.abs(res.u)) <= 100
    clip = invert_sdp(mdl, target)  # type: ignore[arg-type]
    assert clip.saturated.any()
    err_b = np.sqrt(np.mean((simulate_inputs(mdl, res.u, 0.0) - target) ** 2))
    err_c = np.sqrt(np.mean((simulate_inputs(mdl, clip.u, 0.0) - target) ** 2))
    assert err_b < err_c
