"""Known truth for the deviation form: Table 2 about a non-zero operating point (docs/DBM.md)."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

from arm_dbm_model.feedforward import FeedforwardPlanner
from arm_dbm_model.identify_cli import main
from arm_dbm_model.inversion import bounded_inverse, invert_linear, invert_sdp, simulate_inputs
from arm_dbm_model.models_io import ModelFileError, load_models, models_from_dict
from arm_dbm_model.prbs import prbs_binary
from arm_dbm_model.search import candidates, structure_search
from arm_dbm_model.sriv import operating_point, sriv
from arm_dbm_model.synthetic import table2
from arm_dbm_model.tf import TransferFunction

MS = load_models()
TRUE = table2()
Y0 = 40.0
JOINTS = ["slew", "shoulder", "elbow", "wrist"]


def deviation_data(
    joint: str, noise: float = 0.0, rest: int = 10, seed: int = 3
) -> tuple[np.ndarray, np.ndarray]:
    """At rest at Y0 for ``rest`` samples (u = 0), then a binary PRBS; y = Y0 + Table 2 on x."""
    u = np.r_[np.zeros(rest), prbs_binary(2000, 50.0, clock=3, seed=seed)]
    x = TRUE[joint].simulate(u)
    rng = np.random.default_rng(seed)
    return u, Y0 + x + noise * np.std(x) * rng.standard_normal(u.size)


def rel_err(est: TransferFunction, true: TransferFunction) -> float:
    return float(np.max(np.abs(est.theta - true.theta) / np.abs(true.theta)))


def test_operating_point_is_the_angle_at_the_first_non_zero_input() -> None:
    assert operating_point([0, 0, 5, 0], [1.0, 2.0, 3.0, 4.0]) == 3.0
    assert operating_point([5, 0], [7.0, 8.0]) == 7.0
    assert operating_point([0, 0], [7.0, 8.0]) == 7.0


@pytest.mark.parametrize("joint", JOINTS)
def test_deviation_fit_recovers_table2_about_40_deg(joint: str) -> None:
    u, y = deviation_data(joint)
    res = sriv(u, y, TRUE[joint].structure)
    assert res.y0 == (Y0,)
    assert rel_err(res.model, TRUE[joint]) < 0.02
    absolute = sriv(u, y, TRUE[joint].structure, form="absolute")
    a1 = TRUE[joint].a_at_one()
    if joint != "slew":
        assert abs(res.model.a_at_one() - a1) < 0.02 * abs(a1)  # the leak term too
    if joint == "shoulder":  # read on absolute angles its leak A(1) is far off
        assert abs(absolute.model.a_at_one() - a1) > 0.5 * abs(a1)


def test_search_picks_shoulder_114_about_40_deg_with_noise() -> None:
    u, y = deviation_data("shoulder", noise=0.01)
    sr = structure_search(u, y, candidates(range(1, 4), range(1, 4), range(0, 7)))
    assert sr.best.structure == (1, 1, 4)
    assert rel_err(sr.best.model, TRUE["shoulder"]) < 0.02


def test_cli_writes_form_and_operating_point(tmp_path: Path) -> None:
    u, y = deviation_data("shoulder")
    csv = tmp_path / "d.csv"
    csv.write_text("u_shoulder,y_shoulder\n" + "".join(f"{float(a)!r},{float(b)!r}\n" for a, b in zip(u, y)))
    out = tmp_path / "m.yaml"
    assert (
        main(
            [str(csv), "--out", str(out), "--max-n", "2", "--max-m", "2", "--figure", str(tmp_path / "f.png")]
        )
        == 0
    )
    ms = load_models(out)
    assert ms.form == "deviation" and "form: deviation" in out.read_text()
    assert ms.joints["shoulder"].linear_stats["y0"] == [Y0]
    est = ms.joints["shoulder"].linear
    assert est is not None and est.structure == (1, 1, 4) and rel_err(est, TRUE["shoulder"]) < 0.02
    assert main([str(csv), "--out", str(out), "--structure", "1", "1", "4", "--absolute"]) == 0
    ab = load_models(out)
    assert ab.form == "absolute" and ab.joints["shoulder"].linear is not None
    assert rel_err(ab.joints["shoulder"].linear, TRUE["shoulder"]) > 0.02


def test_models_file_form_key() -> None:
    assert MS.form == "deviation"
    base = {"joints": {"slew": {"linear": {"structure": [1, 1, 1], "a": [-0.9], "b": [0.1]}}}}
    assert models_from_dict(base).form == "deviation"  # the documented default
    with pytest.raises(ModelFileError, match="form: expected one of"):
        models_from_dict({**base, "form": "relative"})


def quintic(n: int, a: float, b: float) -> np.ndarray:
    s = np.linspace(0, 1, n)
    return a + (b - a) * (10 * s**3 - 15 * s**4 + 6 * s**5)


@pytest.mark.parametrize("joint", JOINTS)
@pytest.mark.parametrize("kind", ["linear", "sdp"])
def test_invert_then_simulate_deviation_from_rest(joint: str, kind: str) -> None:
    mdl = MS.model(joint, kind)
    d = mdl.structure[2]
    target = np.r_[np.full(d + 2, Y0), quintic(81, Y0, Y0 + 25.0), np.full(10, Y0 + 25.0)]
    if isinstance(mdl, TransferFunction):
        u = invert_linear(mdl, target)
    else:
        res = invert_sdp(mdl, target)
        assert not res.saturated.any()
        u = res.u
    assert np.all(u[:3] == 0.0)  # at rest (the target moves from sample d + 3 on): no holding input
    # the same thing by hand: the model from rest x = 0, u = 0, plus the operating point
    x = mdl.simulate(u, y_hist=np.zeros(8), u_hist=np.zeros(8))
    assert np.max(np.abs(Y0 + x - target)) < 1e-9
    assert np.max(np.abs(simulate_inputs(mdl, u, Y0) - target)) < 1e-9


def test_goal_hold_input_is_the_models_own() -> None:
    sh = MS.model("shoulder")
    assert isinstance(sh, TransferFunction)
    target = np.r_[np.full(6, Y0), quintic(81, Y0, Y0 + 20.0), np.full(30, Y0 + 20.0)]
    u = invert_linear(sh, target)
    assert u[-1] == pytest.approx(sh.a_at_one() * 20.0 / sh.b_at_one(), rel=1e-12)


def test_bounded_inverse_deviation_form() -> None:
    slew = MS.model("slew")
    target = np.r_[np.full(3, Y0), quintic(41, Y0, Y0 - 30.0), np.full(10, Y0 - 30.0)]
    res = bounded_inverse(slew, target)
    y = simulate_inputs(slew, res.u, Y0)
    assert np.max(np.abs(res.u)) <= 100 and np.sqrt(np.mean((y - target) ** 2)) < 0.05
    sh = MS.model("shoulder", "sdp")
    t2 = np.r_[np.full(6, Y0), quintic(41, Y0, Y0 + 10.0), np.full(10, Y0 + 10.0)]
    rb = bounded_inverse(sh, t2, max_nfev=3)
    assert np.max(np.abs(rb.u)) <= 100
    assert np.sqrt(np.mean((simulate_inputs(sh, rb.u, Y0) - t2) ** 2)) < 0.5


def test_planner_start_hold_zero_goal_hold_model_input() -> None:
    n = 81
    q0 = np.radians([0.0, -5.8, -62.5, -19.2])
    q1 = np.radians([-90.0, 76.7, -32.9, -47.7])
    s = np.linspace(0, 1, n)
    q = q0 + np.outer(10 * s**3 - 15 * s**4 + 6 * s**5, q1 - q0)
    t = 0.04 * np.arange(n)
    pl = FeedforwardPlanner(MS)
    t_start = time.perf_counter()
    pl.set_plan(JOINTS, t, q)
    assert time.perf_counter() - t_start < 0.5  # the whole table at once (bench figure in docs/DBM.md)
    for _ in range(5):
        u, why = pl.lookup(JOINTS, 0.0, q[0])
        assert u is not None and np.all(u == 0.0), why
    for k in range(1, n):
        assert pl.lookup(JOINTS, t[k], q[k])[0] is not None
    last = None
    for _ in range(40):
        last, _ = pl.lookup(JOINTS, t[-1], q[-1])
    assert last is not None
    dq = np.degrees(q1 - q0)
    for c, j in enumerate(JOINTS):
        mdl = MS.model(j)
        assert isinstance(mdl, TransferFunction)
        hold = 0.0 if mdl.is_integrator() else mdl.a_at_one() * dq[c] / mdl.b_at_one()
        assert last[c] == pytest.approx(hold, abs=1e-9)


def test_bounded_inverse_keeps_the_start_hold_at_rest() -> None:
    # a non-minimum-phase model goes to the bounded inverse; its start-hold input must still be 0
    nmp = TransferFunction((-1.808, 0.808), (0.005, 0.0107), 1)
    target = np.r_[np.full(3, Y0), quintic(41, Y0, Y0 - 20.0), np.full(10, Y0 - 20.0)]
    free = bounded_inverse(nmp, target)
    assert abs(free.u[0]) > 1e-6  # left alone the fit uses the first input
    held = bounded_inverse(nmp, target, rest=3)
    assert np.all(held.u[:3] == 0.0)
    y = simulate_inputs(nmp, held.u, Y0)
    assert np.sqrt(np.mean((y - target) ** 2)) < 0.1
