"""The runs that ship in bags/ read back, and their reports agree with the bags.

bags/paper_move_physics and bags/paper_move_table2: the paper's move through the whole graph
(lockstep sim, every node its own process) on each plant, with the comparison report; bags/
identify_physics: the identification run whose models ship as arm_supervisor/config/
physics_models.yaml. Regenerate them with ``bags/make_bags.sh`` (see bags/README.md).
"""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from scipy.signal import lfilter

from arm_dbm_model.integrator import integrate_result, velocity_data
from arm_dbm_model.models_io import default_models_path, load_models
from arm_dbm_model.opinput import gravity_regressors
from arm_dbm_model.sriv import operating_point, sriv
from arm_description.interfaces import JOINT_NAMES, STATUS, resolve, topic_types
from arm_description.params import load_arm
from arm_supervisor.compare import compare
from arm_supervisor.compare_predictions import recompute_dbm, recompute_fem
from arm_supervisor.report import FIGURES
from arm_supervisor.runio import load_identification, load_run, read_topics

ROOT = Path(__file__).resolve().parents[1]
BAGS = ROOT / "bags"
MOVES = {"paper_move_physics": "physics", "paper_move_table2": "table2"}
MAX_BYTES = 5 * 1024 * 1024


def _size(path: Path) -> int:
    return sum(f.stat().st_size for f in path.rglob("*") if f.is_file())


def _stamp(msg: object) -> int:
    h = msg.header.stamp  # type: ignore[attr-defined]
    return int(h.sec) * 1_000_000_000 + int(h.nanosec)


def _all_messages(bag: Path) -> dict[str, list[tuple[int, object]]]:
    """Every message of the bag, deserialised (read_topics deserialises all, also unlisted topics)."""
    msgs, meta = read_topics(bag, list(topic_types()))  # the bag's own (absolute) names
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    assert sum(meta["_counts"].values()) == info["message_count"]
    return msgs


@pytest.mark.parametrize("name", sorted(MOVES))
def test_move_bag_reads_back(name: str) -> None:
    run_dir = BAGS / name
    bag = run_dir / "bag"
    assert (bag / "metadata.yaml").is_file(), f"{bag} is missing; run bags/make_bags.sh"
    assert _size(run_dir) < MAX_BYTES
    msgs = _all_messages(bag)
    for topic, items in msgs.items():
        logs = [t for t, _ in items]
        assert logs == sorted(logs), f"{topic}: log times not monotonic"
        if topic not in ("/clock", "/arm/planned_trajectory") and items:
            stamps = [_stamp(m) for _, m in items]
            if topic == resolve(STATUS):  # status goes out on state changes too, with the current stamp
                assert stamps == sorted(stamps), f"{topic}: stamps decrease"
            else:
                assert all(b > a for a, b in itertools.pairwise(stamps)), f"{topic}: stamps not increasing"
    run = load_run(bag)
    assert run.n >= 81
    assert run.planned is not None and run.planned.q.shape == (81, 4)
    # FEM and DBM outputs exist for every reference sample (the servo runs in the bridge: its input is
    # the applied one, /joint_states effort; no /arm/command in a move's bag).
    assert "/arm/command" not in run.topic_counts
    for arr in ("fem_u", "fem_torque", "dbm_u", "measured_q"):
        assert np.isfinite(getattr(run, arr)).all(), arr
    assert np.isfinite(run.applied_u[:-1]).all()
    plant = MOVES[name]
    assert plant in run.status.get("backend", ""), run.status
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["completed"] is True and run.n >= summary["samples_seen"] >= 81
    if plant == "physics":
        # The move reached the goal (the move's own summary: FK of the last measured angles).
        assert summary["goal_position_error_mm"] < 5.0 and abs(summary["goal_pitch_error_deg"]) < 0.5
    else:
        # Table 2's SDP shoulder cannot hold the paper's goal (theta2 = 76.7 deg) with |u| <= 100
        # (docs/COMPARE.md): the shoulder's input saturates at +100 and it stops short of the goal.
        assert np.all(run.applied_u[-11:-1, 1] >= 99.0)
        assert summary["final_joint_error_deg"]["shoulder"] > 5.0


@pytest.mark.parametrize("name", sorted(MOVES))
def test_move_report_agrees_with_the_bag(name: str) -> None:
    run_dir = BAGS / name
    report = run_dir / "report"
    for f in ("report.md", "metrics.json", *FIGURES):
        assert (report / f).is_file(), f
    shipped = json.loads((report / "metrics.json").read_text())
    fresh = json.loads(json.dumps(compare(load_run(run_dir / "bag"), load_arm()), allow_nan=False))
    assert shipped["run"]["move_window"] == fresh["run"]["move_window"]
    assert shipped["move"]["samples"] == 81
    for block in ("move", "whole_run"):
        for model in ("fem", "dbm"):
            for j in JOINT_NAMES:
                a = shipped[block]["input_prediction"][model][j]
                b = fresh[block]["input_prediction"][model][j]
                for key in ("n", "rmse", "max_abs_error", "bias", "r2", "correlation"):
                    if a[key] is None or b[key] is None:
                        assert a[key] is None and b[key] is None, (block, model, j, key)
                    else:
                        assert a[key] == pytest.approx(b[key], rel=1e-9, abs=1e-9), (block, model, j, key)
        for j in JOINT_NAMES:
            rms = fresh[block]["tracking"][j]["rms_deg"]
            assert shipped[block]["tracking"][j]["rms_deg"] == pytest.approx(rms)
        assert shipped[block]["better_model"] == fresh[block]["better_model"]
    md = (report / "report.md").read_text()
    for j in JOINT_NAMES:
        rmse = shipped["move"]["input_prediction"]["fem"][j]["rmse"]
        assert f"| {j} | FEM | {rmse:.2f} |" in md


@pytest.mark.parametrize("name", sorted(MOVES))
def test_offline_recompute_reproduces_the_recorded_predictions(name: str) -> None:
    """Recompute offline with the run's own constants: what the nodes published (compare --recompute)."""
    run = load_run(BAGS / name / "bag")
    fem_u, fem_tq, _ = recompute_fem(run, load_arm())
    np.testing.assert_allclose(fem_u, run.fem_u, rtol=0, atol=1e-9)
    np.testing.assert_allclose(fem_tq, run.fem_torque, rtol=0, atol=1e-9)
    if MOVES[name] == "table2":  # Table 2's models, the kind the run's DBM node inverted (graph.json)
        kind = json.loads((BAGS / name / "graph.json").read_text()).get("dbm_model", "linear")
        dbm_u, _ = recompute_dbm(run, default_models_path(), model=kind)
        # linear: exact inverses; sdp: the bounded inverse is capped in evaluations and the node
        # inverts the plan, the recompute the reference sequence (0.11 of +-100 here)
        np.testing.assert_allclose(dbm_u, run.dbm_u, rtol=0, atol=1e-6 if kind == "linear" else 0.5)


def test_identification_run_reads_back_and_its_models_refit() -> None:
    run_dir = BAGS / "identify_physics"
    bag = run_dir / "bag"
    assert (bag / "metadata.yaml").is_file(), f"{bag} is missing; run bags/make_bags.sh"
    assert _size(run_dir) < MAX_BYTES
    msgs = _all_messages(bag)
    info = json.loads((run_dir / "identify.json").read_text())
    assert info["plant"] == "physics" and info["samples_done"] == 2000
    assert len(msgs["/arm/command"]) >= 2000 and len(msgs["/joint_states"]) > 2000
    assert any("physics" in kv.value for _, m in msgs[resolve(STATUS)] for st in m.status for kv in st.values)
    # The identification data are exactly the bag's samples of the experiment window.
    u, y = load_identification(bag, info["first_stamp_ns"], info["last_stamp_ns"])
    data = np.loadtxt(run_dir / "identification_data.csv", delimiter=",", skiprows=1)
    np.testing.assert_allclose(data[:, :4], u, rtol=1e-8, atol=1e-6)
    np.testing.assert_allclose(data[:, 4:], y, rtol=1e-8, atol=1e-6)
    assert np.abs(u).max() <= 100.0
    # Every joint stayed inside its soft limits.
    arm = load_arm()
    for j, lim in enumerate(arm.limits):
        assert math.degrees(lim.lower) < y[:, j].min() and y[:, j].max() < math.degrees(lim.upper)
    # The shipped physics models are this run's, and refitting the chosen structures reproduces them.
    shipped = (ROOT / "src" / "arm_supervisor" / "config" / "physics_models.yaml").read_text()
    assert (run_dir / "models.yaml").read_text() == shipped
    models = load_models(run_dir / "models.yaml")
    assert models.coordinates == "motor"  # identify's default for the physics plant (belt-driven joints)
    # dbm_identify fitted from where every joint had entered its band (the release transient left out)
    skip = int(info["fit_start"])
    assert 0 < skip < 300
    ymod = models.to_model_coordinates(data[skip:, 4:], JOINT_NAMES)  # what dbm_identify fitted
    q = {name: ymod[:, j] for j, name in enumerate(JOINT_NAMES)}
    assert info["gravity_joints"] == ["shoulder", "elbow", "wrist"]
    for j, name in enumerate(JOINT_NAMES):
        tf = models.joints[name].linear
        stats = models.joints[name].linear_stats
        assert not stats.get("flags"), stats.get("flags")  # the shipped models pass the sanity checks
        op = models.operating_input(name)
        assert op is not None and bool(op.terms) == (name in info["gravity_joints"])
        # R_T^2 of the shipped model, recomputed from the bag's data by simulation (docs/DESIGN.md section 5):
        # A (y - y0) = B u + c + sum c_r f_r(q_{k-d}), c = -B(1) u0, c_r = -B(1) g_r (arm_dbm_model.opinput)
        start = max(tf.n, tf.delay + len(tf.b) - 1)
        uj, yj = data[skip:, j], ymod[:, j]  # exactly what dbm_identify fitted
        (y0,) = stats["y0"]
        assert models.form == "deviation" and y0 == pytest.approx(operating_point(uj, yj), abs=1e-5)
        angles = list(op.angles)
        exo = gravity_regressors(q, angles, tf.delay)[0] if angles else np.zeros((0, uj.size))
        coef = [-tf.b_at_one() * t.coeff for t in op.terms]
        w = -tf.b_at_one() * op.u0 + (np.asarray(coef) @ exo if angles else 0.0)
        y_eff = (yj - y0) - lfilter([1.0], np.r_[1.0, tf.a], np.broadcast_to(w, uj.shape))
        xh = tf.simulate_data(uj, y_eff)
        rt2 = 1.0 - np.var(y_eff[start:] - xh[start:]) / np.var((yj - y0)[start:])
        assert rt2 == pytest.approx(stats["rt2"], abs=1e-4), name
        assert stats["rt2"] > 0.99, name
        # a refit at its structure gives it back (to the iteration's convergence)
        if stats.get("integrator"):  # the pole fixed at 1: SRIV on the velocity (arm_dbm_model.integrator)
            n, m, d = tf.structure
            assert 1.0 + sum(tf.a) == pytest.approx(0.0, abs=1e-9)  # A(1) = 0
            uv, v = velocity_data(uj, yj)
            res = integrate_result(sriv(uv, v, (n - 1, m, d), sample_time=0.04, form="absolute", offset=True,
                                        exo=[exo[:, 1:]] if angles else None))
            rt2_fit = stats["rt2_velocity"]
        else:
            res = sriv(uj, yj, tf.structure, sample_time=0.04, exo=[exo] if angles else None)
            rt2_fit = stats["rt2"]
        np.testing.assert_allclose(res.model.a, tf.a, rtol=1e-3, atol=1e-6)
        np.testing.assert_allclose(res.model.b, tf.b, rtol=1e-3, atol=1e-6)
        assert res.u0[0] == pytest.approx(op.u0, abs=1e-3 * max(1.0, abs(op.u0)))
        assert res.rt2 == pytest.approx(rt2_fit, abs=1e-3)
    for f in ("report.md", "fig7.png"):
        assert (run_dir / f).is_file()
