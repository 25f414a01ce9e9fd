"""The study's statistics and report (arm_supervisor.study), on crafted metrics with known answers."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from arm_description.interfaces import JOINT_NAMES
from arm_supervisor import study


def metrics(fem: float, dbm: float, fem_plan: float | None = None, track: float = 1.0,
            measured: bool = True) -> dict:
    """Return a compare report's move section with the given per-joint RMSEs (same on every joint)."""
    def pred(v: float) -> dict:
        return {j: {"n": 81, "rmse": v, "bias": 0.0, "r2": 0.5} for j in JOINT_NAMES}

    move = {"input_prediction": {"fem": pred(fem if fem_plan is None else fem_plan), "dbm": pred(dbm)},
            "tracking": {j: {"n": 81, "rms_deg": track} for j in JOINT_NAMES},
            "saturated_fraction": {"fem": {j: 0.0 for j in JOINT_NAMES},
                                   "dbm": {j: 0.25 for j in JOINT_NAMES}}}
    if measured:
        move["input_prediction_measured"] = {"fem": pred(fem), "dbm": pred(dbm)}
    return {"move": move}


def test_interval_matches_student_t_by_hand() -> None:
    xs = [1.0, 2.0, 4.0, 7.0]
    iv = study.interval(xs)
    mean, sd = np.mean(xs), np.std(xs, ddof=1)
    half = 3.182446305284263 * sd / 2.0  # t_{0.975, 3}, from tables
    assert iv.n == 4 and iv.mean == pytest.approx(mean)
    assert iv.low == pytest.approx(mean - half, rel=1e-9) and iv.high == pytest.approx(mean + half, rel=1e-9)


def test_interval_coverage_rate_over_many_samples() -> None:
    """A 95 % interval covers the true mean in about 95 % of repeated samples (K = 4)."""
    rng = np.random.default_rng(7)
    hits = sum(1 for _ in range(2000)
               if (iv := study.interval(list(rng.normal(3.0, 2.0, 4)))).low <= 3.0 <= iv.high)
    assert 0.93 <= hits / 2000 <= 0.97


def test_interval_of_one_value_concludes_nothing_and_empty_is_an_error() -> None:
    iv = study.interval([2.0, float("nan")])
    assert iv.n == 1 and math.isinf(iv.low) and math.isinf(iv.high)
    with pytest.raises(study.StudyError):
        study.interval([float("nan")])


def test_verdict_claims_a_winner_only_where_intervals_separate() -> None:
    # DBM clearly better on every seed: its interval lies below the FEM's
    sep = [study.seed_result(s, {"none": metrics(10 + 0.3 * s, 2 + 0.2 * s)}, {"none": 0}) for s in range(4)]
    agg = study.aggregate(sep)
    assert all(agg["verdict"]["measured"][j] == "dbm" for j in JOINT_NAMES)
    # overlapping: alternating which one is better
    mixed = [study.seed_result(s, {"none": metrics(5 + (s % 2) * 4, 5 + ((s + 1) % 2) * 4)}, {"none": 0})
             for s in range(4)]
    agg = study.aggregate(mixed)
    assert all(agg["verdict"]["measured"][j] == "unresolved" for j in JOINT_NAMES)
    assert "no winner claimed" in study.conclusion(agg)
    # FEM better
    fem = [study.seed_result(s, {"none": metrics(1 + 0.1 * s, 8 + 0.5 * s)}, {"none": 0}) for s in range(3)]
    agg = study.aggregate(fem)
    assert all(agg["verdict"]["measured"][j] == "fem" for j in JOINT_NAMES)
    assert "FEM predicts the applied input better on slew" in study.conclusion(agg)


def test_methods_are_kept_apart_and_tracking_is_per_feedforward() -> None:
    res = [study.seed_result(s, {"none": metrics(2.0 + 0.1 * s, 9.0 + 0.1 * s, fem_plan=20.0 + s, track=3.0),
                                 "fem": metrics(0, 0, track=0.8 + 0.01 * s),
                                 "dbm": None}, {"none": 0, "fem": 0, "dbm": 1}) for s in range(3)]
    agg = study.aggregate(res)
    assert agg["input_rmse"]["measured"]["fem"]["slew"]["mean"] == pytest.approx(2.1)
    assert agg["input_rmse"]["plan"]["fem"]["slew"]["mean"] == pytest.approx(21.0)
    assert agg["verdict"]["measured"]["slew"] == "fem" and agg["verdict"]["plan"]["slew"] == "dbm"
    assert agg["tracking_rms_deg"]["none"]["elbow"]["mean"] == pytest.approx(3.0)
    assert agg["tracking_rms_deg"]["fem"]["elbow"]["mean"] == pytest.approx(0.81)
    assert agg["tracking_rms_deg"]["dbm"]["elbow"] is None  # that run had no report
    assert res[0].saturation["dbm"]["wrist"] == 0.25


def test_report_and_json_are_complete_and_strict(tmp_path) -> None:
    runs = {"fem": metrics(0, 0), "dbm": metrics(0, 0)}
    res = [study.seed_result(s, {"none": metrics(2.0 + s, 3.0 + s), **runs}, {"none": 0, "fem": 0, "dbm": 3},
                             ["dbm: goal missed (exit 3)"]) for s in (1, 2)]
    one = [study.seed_result(9, {"none": metrics(1.0, 1.0)}, {"none": 0})]
    for rs in (res, one):
        agg = study.aggregate(rs)
        doc = study.study_json({"rig": "default"}, rs, agg)
        text = json.dumps(doc, allow_nan=False)  # raises on NaN/inf
        back = json.loads(text)
        assert back["format"] == "armlab-study/1" and len(back["seeds"]) == len(rs)
        md = study.report_markdown({"rig": "default"}, rs, agg, ["fig_input_rmse.png"])
        assert "## Conclusion" in md and "the paper's method" in md and "fig_input_rmse.png" in md
        for j in JOINT_NAMES:
            assert f"| {j} |" in md
    files = study.plot(study.aggregate(res), tmp_path)
    assert all((tmp_path / f).stat().st_size > 1000 for f in files)


def test_missing_measured_method_gives_none_not_zero() -> None:
    r = study.seed_result(1, {"none": metrics(2.0, 3.0, measured=False)}, {"none": 0})
    assert r.input_rmse["measured"]["fem"]["slew"] is None
    assert r.input_rmse["plan"]["fem"]["slew"] == 2.0


@pytest.mark.parametrize("content,needle", [
    (None, "no such file"), ("{not json", "unreadable"), ("[1, 2]", "not a compare report"),
    ('{"move": 3}', "not a compare report")])
def test_read_metrics_errors_are_specific(tmp_path, content, needle) -> None:
    p = tmp_path / "metrics.json"
    if content is not None:
        p.write_text(content)
    with pytest.raises(study.StudyError, match=needle):
        study.read_metrics(p)
