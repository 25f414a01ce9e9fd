"""compare: both models' inputs along the measured path (the paper's method), with known truth.

* the Savitzky-Golay smoother is exact on cubics and close on a sinusoid of the move's bandwidth;
* FEM: a synthetic run whose applied input *is* the FE model's input along the true path, measured
  through the simulated pots (arm_daq_bridge's PotModel: noise and 12-bit quantisation) and tracking
  the reference 3 samples late: the measured-path FEM recovers the applied input (RMSE < 1 u) while
  the plan-based FEM (the reference's) does not;
* DBM: a run on the bridge's own Table 2 plant (arm_daq_bridge.sim_table2.Table2Sim, an
  implementation independent of arm_dbm_model), driven by a known input: the inverse of Table 2's
  SDP models on the measured angles recovers that input;
* the move-window warning (a bag shorter than its plan, a bag without a plan), the goal miss at the
  report's top, and the model choice from graph.json.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from arm_daq_bridge.sim_table2 import Table2Sim
from arm_daq_bridge.simcommon import PotModel
from arm_dbm_model.models_io import default_models_path
from arm_description.interfaces import JOINT_NAMES
from arm_description.params import load_arm
from arm_fem_model.feedforward import FemFeedforward
from arm_supervisor import compare_cli
from arm_supervisor.compare import compare
from arm_supervisor.compare_context import dbm_choice
from arm_supervisor.compare_metrics import CompareError
from arm_supervisor.compare_predictions import SG_POLYORDER, SG_WINDOW, measured_predictions, smooth_path
from arm_supervisor.report import top_notices
from arm_supervisor.runio import Planned, load_run, move_window_problem
from arm_supervisor.runwrite import write_run

ARM = load_arm()
T0 = 2_000_000_000
DT_NS = 40_000_000
DT = 0.04
START = np.radians([0.0, -5.79, -62.46, -19.25])
GOAL = np.radians([-90.0, 76.69, -32.94, -47.74])
HOLD, MOVE, TAIL = 10, 81, 40
T_MOVE = (MOVE - 1) * DT
LAG = 3  # samples the "arm" lags the reference


def _quintic(t: np.ndarray, t_start: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Closed-form quintic rest-to-rest move START -> GOAL from t_start, its rate and acceleration."""
    s = np.clip((t - t_start) / T_MOVE, 0.0, 1.0)
    inside = ((t >= t_start) & (t <= t_start + T_MOVE))[:, None]
    d = GOAL - START
    h = 10 * s**3 - 15 * s**4 + 6 * s**5
    h1 = (30 * s**2 - 60 * s**3 + 30 * s**4) / T_MOVE
    h2 = (60 * s - 180 * s**2 + 120 * s**3) / T_MOVE**2
    return START + np.outer(h, d), np.outer(h1, d) * inside, np.outer(h2, d) * inside


def _pots(theta: np.ndarray, seed: int, pot: PotModel | None = None) -> np.ndarray:
    """Angles as the bridge reads them: through the simulated pots, back through their calibration."""
    pot = pot or PotModel()
    rng = np.random.default_rng(seed)
    volts = np.array([pot.volts(row, rng) for row in theta])
    cal = pot.calibration()
    return np.column_stack([cal[n]["gain"] * volts[:, j] + cal[n]["offset"]
                            for j, n in enumerate(JOINT_NAMES)])


def _planned(t_plan0_ns: int) -> Planned:
    t = np.arange(MOVE) * DT
    q, qd, qdd = _quintic(t, 0.0)
    return Planned(stamp_ns=t_plan0_ns, t=t, q=q, qd=qd, qdd=qdd)


# ----------------------------------------------------------------------------- the smoother


def test_smoother_is_exact_on_a_cubic_and_its_derivatives() -> None:
    n = 60
    t = np.arange(n) * DT
    c = np.array([[0.3, -1.0, 0.5, 2.0], [-0.2, 0.7, -1.5, 0.1], [1.0, 0.0, 0.4, -0.8],
                  [0.05, 0.2, -0.1, 0.3]])
    q = np.column_stack([c[j, 0] + c[j, 1] * t + c[j, 2] * t**2 + c[j, 3] * t**3 for j in range(4)])
    qd = np.column_stack([c[j, 1] + 2 * c[j, 2] * t + 3 * c[j, 3] * t**2 for j in range(4)])
    qdd = np.column_stack([2 * c[j, 2] + 6 * c[j, 3] * t for j in range(4)])
    qs, qds, qdds, filled = smooth_path(q, DT)
    assert filled == 0
    np.testing.assert_allclose(qs, q, atol=1e-10)  # also at the ends (mode "interp")
    np.testing.assert_allclose(qds, qd, atol=1e-8)
    np.testing.assert_allclose(qdds, qdd, atol=1e-6)
    # A missing sample is interpolated (and counted), the cubic is still recovered closely.
    q_gap = q.copy()
    q_gap[30, :] = np.nan
    qs2, _, _, filled2 = smooth_path(q_gap, DT)
    assert filled2 == 1 and np.all(np.isfinite(qs2))
    np.testing.assert_allclose(qs2[:20], q[:20], atol=1e-10)  # far from the gap: exact


def test_smoother_on_a_sinusoid_of_the_moves_bandwidth() -> None:
    """0.5 Hz (the paper's 3.2 s move is about half a period), away from the ends.

    Rate within 1 %. Acceleration: a cubic fit over m = -5..5 estimates f'' with the leading error
    2 f dt^2 sum((m^2 - 10) m^4) / (24 sum((m^2 - 10)^2)) = (25/12) f dt^2 (Taylor), i.e. a
    relative error (25/12) (w dt)^2 = 3.3 % on a sinusoid; the measured one agrees within 10 %.
    """
    t = np.arange(200) * DT
    w = 2 * math.pi * 0.5
    q = np.column_stack([0.5 * np.sin(w * t + p) for p in (0.0, 0.5, 1.0, 1.5)])
    qs, qd, qdd, _ = smooth_path(q, DT)
    core = slice(SG_WINDOW, -SG_WINDOW)
    qd_true = np.column_stack([0.5 * w * np.cos(w * t + p) for p in (0.0, 0.5, 1.0, 1.5)])
    qdd_true = -w**2 * q
    assert np.max(np.abs(qs - q)[core]) < 1e-3 * 0.5
    assert np.max(np.abs(qd - qd_true)[core]) < 0.01 * 0.5 * w
    rel = np.max(np.abs(qdd - qdd_true)[core]) / (0.5 * w**2)
    assert rel == pytest.approx(25 / 12 * (w * DT) ** 2, rel=0.1)
    assert (SG_WINDOW, SG_POLYORDER) == (11, 3)  # docs/COMPARE.md gives the reasons for these


def test_smoother_refuses_what_it_cannot_fit() -> None:
    with pytest.raises(CompareError, match="too few"):
        smooth_path(np.zeros((3, 4)), DT)
    with pytest.raises(CompareError, match="finite samples"):
        smooth_path(np.full((30, 4), np.nan), DT)
    with pytest.raises(CompareError, match="must be odd"):
        smooth_path(np.zeros((30, 4)), DT, window=10)
    with pytest.raises(CompareError, match="sample time"):
        smooth_path(np.zeros((30, 4)), 0.0)


# ----------------------------------------------------------------------------- FEM: plant = FE model


@pytest.fixture(scope="module")
def fem_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, np.ndarray]]:
    """Write a run whose applied input is the FE model's along the true path (lagging the reference)."""
    n = HOLD + MOVE + TAIL
    t = np.arange(n) * DT
    t_ref = HOLD * DT
    ref_q, ref_qd, ref_qdd = _quintic(t, t_ref)
    true_q, _, _ = _quintic(t, t_ref + LAG * DT)
    # Truth: u[k] is the FE model's input at the true state at t_k + dt/2 (u[k] is held over
    # [t_k, t_k+1)), from the closed-form rate and acceleration.
    mq, mqd, mqdd = _quintic(t + DT / 2, t_ref + LAG * DT)
    ff = FemFeedforward(ARM)
    applied = ff.batch(mq, mqd, mqdd).u
    plan_fem = ff.batch(ref_q, ref_qd, ref_qdd)
    measured = _pots(true_q, seed=11)
    bag = write_run(tmp_path_factory.mktemp("fem") / "bag", T0 + np.arange(n, dtype=np.int64) * DT_NS, ref_q,
                    ref_qd=ref_qd, ref_qdd=ref_qdd, measured_q=measured, applied_u=applied,
                    command_u=applied, fem_u=plan_fem.u, fem_torque=plan_fem.torque_q,
                    dbm_u=np.zeros((n, 4)), planned=_planned(T0 + HOLD * DT_NS),
                    status={"backend": "sim/physics", "plant": "physics"})
    return bag, {"applied": applied, "measured": measured, "true_q": true_q}


def test_fem_along_the_measured_path_recovers_the_plants_input(
        fem_run: tuple[Path, dict[str, np.ndarray]]) -> None:
    bag, d = fem_run
    run = load_run(bag)
    # The measured angles really are noisy and quantised (the pots), 3 samples behind the plan.
    noise = np.degrees(d["measured"] - d["true_q"])
    assert 0.02 < float(np.std(noise)) < 0.1 and np.max(np.abs(noise)) > 0.05
    mp = measured_predictions(run, ARM, default_models_path(), "linear")
    m = compare(run, ARM, measured=mp)
    along = m["move"]["input_prediction_measured"]["fem"]
    plan = m["move"]["input_prediction"]["fem"]
    for name in JOINT_NAMES:
        assert along[name]["rmse"] < 1.0, (name, along[name])
        assert abs(along[name]["bias"]) < 0.5, (name, along[name])
        assert along[name]["r2"] > 0.99, (name, along[name])
    # The plan-based prediction carries the tracking lag: clearly worse on the joints that work hardest.
    assert sum(plan[n]["rmse"] for n in JOINT_NAMES) > 3 * sum(along[n]["rmse"] for n in JOINT_NAMES)
    assert m["source_details_measured"]["smoother"]["window_samples"] == SG_WINDOW
    assert m["move_window_problem"] is None and not top_notices(m)


def test_metrics_json_has_the_measured_keys_with_finite_values(
        fem_run: tuple[Path, dict[str, np.ndarray]], tmp_path: Path) -> None:
    bag, _ = fem_run
    out = tmp_path / "report"
    assert compare_cli.main([str(bag), "--out", str(out)]) == 0
    m = json.loads((out / "metrics.json").read_text())
    for block in ("move", "whole_run"):
        for model in ("fem", "dbm"):
            for name in JOINT_NAMES:
                entry = m[block]["input_prediction_measured"][model][name]
                for key in ("rmse", "bias", "r2"):
                    value = entry[key]
                    assert isinstance(value, float) and math.isfinite(value), (block, model, name, key)
                # the same units as the plan-based block: u, and the same sample count
                assert entry["n"] == m[block]["input_prediction"][model][name]["n"]
        assert set(m[block]["better_model_measured"]) == set(JOINT_NAMES)
    md = (out / "report.md").read_text()
    assert "fig10_inputs_measured.png" in md and "the paper's method" in md
    assert "not the paper's method" in md  # the plan-based section says so
    assert md.index("The paper's method") < md.index("Plan-based feedforward")
    assert (out / "fig10_inputs_measured.png").read_bytes()[:4] == b"\x89PNG"


# ----------------------------------------------------------------------------- DBM: plant = Table 2


@pytest.fixture(scope="module")
def table2_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, np.ndarray]]:
    """Drive the bridge's Table 2 SDP plant by a known input from rest, read it through its pots."""
    n = 150
    k = np.arange(n)
    amp = np.array([40.0, 60.0, 30.0, 20.0])
    u = 3.0 + amp * np.sin(2 * math.pi * 0.4 * DT * (k[:, None] - HOLD) + np.array([0.0, 0.3, 0.6, 0.9]))
    u[:HOLD] = 0.0  # at rest first (the brake holds): the release point is the first sample
    plant = Table2Sim(ARM, START, seed=3, model="sdp")
    plant.open()
    volts = np.zeros((n, 4))
    truth = np.zeros((n, 4))
    for i in range(n):
        truth[i] = plant.theta()
        volts[i] = plant.read()
        plant.write(u[i])
    cal = plant.pot.calibration()
    measured = np.column_stack([cal[j]["gain"] * volts[:, c] + cal[j]["offset"]
                                for c, j in enumerate(JOINT_NAMES)])
    ref = truth.copy()
    plan = Planned(stamp_ns=T0 + HOLD * DT_NS, t=np.arange(100) * DT, q=ref[HOLD:HOLD + 100],
                   qd=np.zeros((100, 4)), qdd=np.zeros((100, 4)))
    bag = write_run(tmp_path_factory.mktemp("t2") / "bag", T0 + np.arange(n, dtype=np.int64) * DT_NS, ref,
                    measured_q=measured, applied_u=u, command_u=u, fem_u=np.zeros((n, 4)),
                    fem_torque=np.zeros((n, 4)), dbm_u=np.zeros((n, 4)), planned=plan,
                    status={"backend": "sim/table2", "plant": "table2"})
    return bag, {"u": u, "truth": truth, "measured": measured}


def test_dbm_inverse_on_the_measured_path_recovers_the_input(
        table2_run: tuple[Path, dict[str, np.ndarray]]) -> None:
    bag, d = table2_run
    run = load_run(bag)
    assert np.ptp(np.degrees(d["truth"]), axis=0).min() > 5.0  # every joint really moved
    mp = measured_predictions(run, ARM, default_models_path(), "sdp")
    m = compare(run, ARM, measured=mp)
    along = m["move"]["input_prediction_measured"]["dbm"]
    for name in JOINT_NAMES:
        assert along[name]["rmse"] < 2.5, (name, along[name])
        assert abs(along[name]["bias"]) < 1.0, (name, along[name])
        assert along[name]["r2"] > 0.98, (name, along[name])
    # Unsmoothed, the 12-bit pots' steps would dominate the inverse (why the smoother is there):
    raw = measured_predictions(run, ARM, default_models_path(), "sdp", window=SG_POLYORDER + 2,
                               polyorder=SG_POLYORDER)
    m_raw = compare(run, ARM, measured=raw)
    worse = sum(m_raw["move"]["input_prediction_measured"]["dbm"][n]["rmse"] for n in JOINT_NAMES)
    assert worse > 1.5 * sum(along[n]["rmse"] for n in JOINT_NAMES)
    # The linear models are not the plant (the SDPs are): clearly worse on this record.
    lin = compare(run, ARM, measured=measured_predictions(run, ARM, default_models_path(), "linear"))
    assert sum(lin["move"]["input_prediction_measured"]["dbm"][n]["rmse"] for n in JOINT_NAMES) > \
        2 * sum(along[n]["rmse"] for n in JOINT_NAMES)


def test_the_dbm_models_come_from_graph_json_beside_the_bag(
        table2_run: tuple[Path, dict[str, np.ndarray]], tmp_path: Path) -> None:
    bag, _ = table2_run
    run = load_run(bag)
    path, kind, note = dbm_choice(run)
    assert Path(path).name == "table2.yaml" and kind == "linear" and "does not say" in note
    (bag.parent / "graph.json").write_text(json.dumps({"dbm_models": str(default_models_path()),
                                                       "dbm_model": "sdp"}))
    try:
        path, kind, note = dbm_choice(run)
        assert kind == "sdp" and "graph.json" in note
        assert dbm_choice(run, kind="linear")[1] == "linear"  # given beats recorded
        m = compare(run, ARM)
        assert "sdp models" in m["sources_measured"]["dbm"]
        (bag.parent / "graph.json").write_text(json.dumps({"dbm_models": "/nowhere/models.yaml"}))
        path, _, note = dbm_choice(run)
        assert Path(path).name == "table2.yaml" and "not here" in note
        (bag.parent / "graph.json").write_text("{not json")
        with pytest.raises(CompareError, match=r"graph\.json"):
            dbm_choice(run)
    finally:
        (bag.parent / "graph.json").unlink()


# ----------------------------------------------------------------------------- warnings at the top


def test_a_bag_shorter_than_its_plan_is_warned_at_the_top(tmp_path: Path) -> None:
    n_rec = HOLD + 50  # the recording ends 31 samples before the plan does
    t = np.arange(n_rec) * DT
    ref_q, ref_qd, ref_qdd = _quintic(t, HOLD * DT)
    applied = FemFeedforward(ARM).batch(ref_q, ref_qd, ref_qdd).u
    bag = write_run(tmp_path / "short" / "bag", T0 + np.arange(n_rec, dtype=np.int64) * DT_NS, ref_q,
                    ref_qd=ref_qd, ref_qdd=ref_qdd, measured_q=ref_q, applied_u=applied, command_u=applied,
                    fem_u=applied, fem_torque=np.zeros((n_rec, 4)), dbm_u=applied,
                    planned=_planned(T0 + HOLD * DT_NS))
    run = load_run(bag)
    problem = run.move_window_problem()
    assert "81 samples" in problem and f"{n_rec} reference samples" in problem and "estimated" in problem
    out = tmp_path / "report"
    assert compare_cli.main(["--no-figures", str(bag), "--out", str(out)]) == 0  # a warning, not an error
    md = (out / "report.md").read_text()
    first = md.split("\n\n")[1]
    assert first.startswith("> **Move window shorter than the plan.**") and "81 samples" in first
    m = json.loads((out / "metrics.json").read_text())
    assert m["move_window_problem"] == problem and m["run"]["warnings"][0] == problem
    # The whole plan recorded: no problem; no plan at all: said.
    full_t = np.arange(HOLD + MOVE + 5) * DT
    full_q, _, _ = _quintic(full_t, HOLD * DT)
    assert move_window_problem(full_q, _planned(0)) == ""
    assert "no /arm/planned_trajectory" in move_window_problem(full_q, None)


def test_a_missed_goal_is_stated_at_the_top(fem_run: tuple[Path, dict[str, np.ndarray]],
                                            tmp_path: Path) -> None:
    bag, _ = fem_run
    summary = {"completed": True, "failure": "", "within_tolerance": False, "goal_position_error_mm": 48.95,
               "goal_pitch_error_deg": 0.069, "goal_tolerance_mm": 5.0, "goal_tolerance_deg": 0.5,
               "final_joint_error_deg": {"slew": 0.1, "shoulder": 12.94, "elbow": -12.95, "wrist": 0.0}}
    (bag.parent / "summary.json").write_text(json.dumps(summary))
    try:
        out = tmp_path / "report"
        assert compare_cli.main(["--no-figures", str(bag), "--out", str(out)]) == 0
        md = (out / "report.md").read_text()
        first = md.split("\n\n")[1]
        assert first.startswith("> **Goal missed.**") and "48.95 mm" in first and "status 3" in first
        assert "elbow -12.95°" in first
        m = json.loads((out / "metrics.json").read_text())
        assert m["move_outcome"]["goal_missed"] is True and m["move_outcome"]["failed"] is False
    finally:
        (bag.parent / "summary.json").unlink()


def test_without_a_measured_path_the_report_says_so_at_the_top(tmp_path: Path,
                                                               capsys: pytest.CaptureFixture[str]) -> None:
    n = HOLD + MOVE + 5
    t = np.arange(n) * DT
    ref_q, ref_qd, ref_qdd = _quintic(t, HOLD * DT)
    applied = FemFeedforward(ARM).batch(ref_q, ref_qd, ref_qdd).u
    stamps = T0 + np.arange(n, dtype=np.int64) * DT_NS
    common = {"ref_qd": ref_qd, "ref_qdd": ref_qdd, "applied_u": applied, "command_u": applied,
              "fem_u": applied, "fem_torque": np.zeros((n, 4)), "dbm_u": applied,
              "planned": _planned(T0 + HOLD * DT_NS), "status": {"backend": "sim/table2", "plant": "table2"}}
    bag = write_run(tmp_path / "nan" / "bag", stamps, ref_q, measured_q=np.full((n, 4), np.nan), **common)
    out = tmp_path / "report"
    # the plan-based report comes out
    assert compare_cli.main(["--no-figures", str(bag), "--out", str(out)]) == 0
    md = (out / "report.md").read_text()
    first = md.split("\n\n")[1]
    assert first.startswith("> **No predictions along the measured path**") and "finite samples" in first
    m = json.loads((out / "metrics.json").read_text())
    assert m["move"]["input_prediction_measured"]["fem"]["slew"]["rmse"] is None
    assert m["move"]["input_prediction"]["fem"]["slew"]["rmse"] == 0.0
    # Asked for explicitly, a models kind the file lacks is an error (exit 2) naming it.
    good = write_run(tmp_path / "good" / "bag", stamps, ref_q, measured_q=ref_q, **common)
    models = Path(__file__).resolve().parents[1] / "config" / "physics_models.yaml"
    capsys.readouterr()
    assert compare_cli.main([str(good), "--out", str(tmp_path / "r2"), "--recompute", "--models", str(models),
                             "--dbm-model", "sdp"]) == 2
    assert "has no sdp model" in capsys.readouterr().err


# ----------------------------------------------------------------------------- the run's rig

def test_the_report_names_the_runs_rig_and_its_deviations(
        fem_run: tuple[Path, dict[str, np.ndarray]], tmp_path: Path) -> None:
    """A run folder with rig.yaml (what graph writes): metrics.json and report.md carry that rig."""
    import shutil

    from arm_daq_bridge.rig import load_rig

    bag, _ = fem_run
    run = tmp_path / "run"
    shutil.copytree(bag, run / "bag")
    rig = load_rig("default", 3, load_arm())
    (run / "rig.yaml").write_text(rig.to_yaml())
    out = tmp_path / "report"
    assert compare_cli.main(["--no-figures", str(run / "bag"), "--out", str(out)]) == 0
    m = json.loads((out / "metrics.json").read_text())
    truth = rig.to_dict()
    assert m["rig"]["name"] == "default" and m["rig"]["seed"] == 3
    assert m["rig"]["deviations"] == pytest.approx(truth["deviations"])
    md = (out / "report.md").read_text()
    mass = " / ".join(f"{truth['deviations'][f'links.mass_factor.{j}']:.3f}" for j in JOINT_NAMES)
    assert "* simulated rig: `default`, seed 3" in md and f"link mass × {mass}" in md
    # without rig.yaml: said so, not invented
    out2 = tmp_path / "report2"
    assert compare_cli.main(["--no-figures", str(bag), "--out", str(out2)]) == 0
    assert json.loads((out2 / "metrics.json").read_text())["rig"] is None
    assert "* simulated rig: none recorded" in (out2 / "report.md").read_text()
    # an unreadable rig.yaml is a warning, the comparison is still written
    (run / "rig.yaml").write_text("format: something-else\n")
    out3 = tmp_path / "report3"
    assert compare_cli.main(["--no-figures", str(run / "bag"), "--out", str(out3)]) == 0
    m3 = json.loads((out3 / "metrics.json").read_text())
    assert m3["rig"] is None and any("rig.yaml could not be read" in w for w in m3["run"]["warnings"])
