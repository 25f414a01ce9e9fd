"""compare: metrics with known truth on synthetic bags, the report folder and the CLI's errors."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from arm_description.interfaces import FEM_FEEDFORWARD, JOINT_NAMES, resolve
from arm_description.kinematics import fk_batch
from arm_description.params import load_arm
from arm_supervisor import compare_cli
from arm_supervisor.compare import compare
from arm_supervisor.compare_metrics import CompareError, input_metrics
from arm_supervisor.compare_predictions import recorded_predictions
from arm_supervisor.report import FIGURES, answer
from arm_supervisor.runio import Planned, load_run
from arm_supervisor.runwrite import write_run

ARM = load_arm()
T0 = 1_000_000_000_000
DT = 40_000_000
HOLD = 12  # samples held before and after the move
MOVE = 81


def _paper_like() -> dict[str, np.ndarray]:
    """Build a quintic move of 81 samples between two poses, held HOLD samples before and after."""
    start = np.radians([0.0, -5.79, -62.46, -19.25])
    goal = np.radians([-90.0, 76.69, -32.94, -47.74])
    s = np.linspace(0.0, 1.0, MOVE)
    h = 10 * s**3 - 15 * s**4 + 6 * s**5
    q_move = start + np.outer(h, goal - start)
    q = np.vstack([np.tile(start, (HOLD, 1)), q_move, np.tile(goal, (HOLD, 1))])
    n = q.shape[0]
    t = np.arange(n) * 0.04
    applied = np.column_stack([30 * np.sin(t * (j + 1)) + 5 * j for j in range(4)])
    return {"q": q, "q_move": q_move, "applied": applied, "n": np.array(n)}


@pytest.fixture
def synth(tmp_path: Path) -> tuple[Path, dict[str, np.ndarray]]:
    d = _paper_like()
    n = int(d["n"])
    offsets = np.array([1.0, -2.0, 3.0, -4.0])
    fem = d["applied"] + offsets  # known constant offset per joint
    dbm = 2.0 * d["applied"]  # known scale error
    measured = d["q"].copy()
    measured[:, 0] += math.radians(1.0)  # slew tracks 1 deg off everywhere
    planned = Planned(stamp_ns=T0 + HOLD * DT, t=np.arange(MOVE) * 0.04, q=d["q_move"],
                      qd=np.zeros_like(d["q_move"]), qdd=np.zeros_like(d["q_move"]))
    bag = write_run(tmp_path / "run", T0 + np.arange(n, dtype=np.int64) * DT, d["q"], measured_q=measured,
                    applied_u=d["applied"], command_u=d["applied"], fem_u=fem, dbm_u=dbm,
                    fem_torque=np.zeros((n, 4)), planned=planned,
                    status={"backend": "sim", "plant": "table2"})
    d.update(fem=fem, dbm=dbm, offsets=offsets, measured=measured)
    return bag, d


def test_metric_definitions_with_known_truth() -> None:
    rng = np.random.default_rng(0)
    a = rng.normal(10.0, 5.0, size=500)
    m = input_metrics(a + 3.0, a)
    assert m["n"] == 500
    assert m["rmse"] == pytest.approx(3.0, rel=1e-12)
    assert m["max_abs_error"] == pytest.approx(3.0, rel=1e-12)
    assert m["bias"] == pytest.approx(3.0, rel=1e-12)
    assert m["correlation"] == pytest.approx(1.0, abs=1e-12)
    assert m["r2"] == pytest.approx(1.0 - 9.0 / np.var(a), rel=1e-12)
    neg = input_metrics(-a, a)
    assert neg["correlation"] == pytest.approx(-1.0, abs=1e-12)
    assert neg["rmse"] == pytest.approx(2.0 * np.sqrt(np.mean(a**2)), rel=1e-12)
    assert neg["r2"] is not None and neg["r2"] < 0.0  # worse than the mean
    perfect = input_metrics(a.copy(), a)
    assert perfect["rmse"] == 0.0 and perfect["r2"] == 1.0


def test_nan_samples_are_skipped_and_constants_have_no_r2() -> None:
    a = np.array([1.0, 2.0, np.nan, 4.0, 5.0])
    p = np.array([1.0, np.nan, 3.0, 4.0, 6.0])
    m = input_metrics(p, a)
    assert m["n"] == 3
    assert m["rmse"] == pytest.approx(math.sqrt(1.0 / 3.0))
    const = input_metrics(np.arange(5.0), np.full(5, 7.0))
    assert const["r2"] is None and const["correlation"] is None and const["rmse"] is not None
    empty = input_metrics(np.full(3, np.nan), np.ones(3))
    assert empty["n"] == 0 and empty["rmse"] is None
    with pytest.raises(CompareError, match="shape"):
        input_metrics(np.ones(3), np.ones(4))


def test_compare_run_metrics_known_truth(synth: tuple[Path, dict[str, np.ndarray]]) -> None:
    bag, d = synth
    run = load_run(bag)
    metrics = compare(run, ARM, recorded_predictions(run))
    assert metrics["run"]["move_window"] == [HOLD, HOLD + MOVE]
    mv = metrics["move"]
    assert mv["samples"] == MOVE
    sl = slice(HOLD, HOLD + MOVE)
    for j, name in enumerate(JOINT_NAMES):
        fem = mv["input_prediction"]["fem"][name]
        dbm = mv["input_prediction"]["dbm"][name]
        a = d["applied"][sl, j]
        assert fem["rmse"] == pytest.approx(abs(d["offsets"][j]), rel=1e-12)
        assert fem["bias"] == pytest.approx(d["offsets"][j], rel=1e-12)
        assert fem["correlation"] == pytest.approx(1.0, abs=1e-9)
        assert fem["r2"] == pytest.approx(1 - d["offsets"][j] ** 2 / np.var(a), rel=1e-9)
        assert dbm["rmse"] == pytest.approx(np.sqrt(np.mean(a**2)), rel=1e-12)
        assert dbm["correlation"] == pytest.approx(1.0, abs=1e-9)
        assert mv["better_model"][name] == ("fem" if fem["rmse"] < dbm["rmse"] else "dbm")
    # Tracking: slew 1 deg everywhere, others exact.
    assert mv["tracking"]["slew"]["rms_deg"] == pytest.approx(1.0, rel=1e-9)
    assert mv["tracking"]["shoulder"]["max_abs_deg"] == pytest.approx(0.0, abs=1e-12)
    # End effector: a 1 deg slew error at the goal radius r moves the tool by 2 r sin(0.5 deg).
    goal = d["q"][-1]
    xyz, _ = fk_batch(goal[None, :], ARM)
    r = math.hypot(xyz[0, 0], xyz[0, 2])
    assert metrics["whole_run"]["end_effector"]["final_position_error_mm"] == pytest.approx(
        2e3 * r * math.sin(math.radians(0.5)), rel=1e-9)
    assert metrics["whole_run"]["end_effector"]["final_pitch_error_deg"] == pytest.approx(0.0, abs=1e-12)
    assert metrics["plant"] == {"backend": "sim", "plant": "table2"}
    assert all(v == 0.0 for v in metrics["applied_minus_command_max_abs"].values())


def test_cli_writes_a_consistent_report(synth: tuple[Path, dict[str, np.ndarray]], tmp_path: Path,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    bag, _ = synth
    out = tmp_path / "report"
    assert compare_cli.main([str(bag), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert f"report: {out / 'report.md'}" in printed
    for name in FIGURES:
        png = out / name
        assert png.is_file() and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
    metrics = json.loads((out / "metrics.json").read_text())
    # metrics.json is consistent with an independent computation from the bag's arrays.
    run = load_run(bag)
    sl = run.move_window()
    for j, name in enumerate(JOINT_NAMES):
        e = run.fem_u[sl, j] - run.applied_u[sl, j]
        fem = metrics["move"]["input_prediction"]["fem"][name]
        assert fem["rmse"] == pytest.approx(np.sqrt(np.mean(e**2)))
        c = np.corrcoef(run.dbm_u[sl, j], run.applied_u[sl, j])[0, 1]
        assert metrics["move"]["input_prediction"]["dbm"][name]["correlation"] == pytest.approx(c)
    md = (out / "report.md").read_text()
    assert "| slew | FEM | 1.00 |" in md and "fig10_inputs.png" in md
    assert answer(metrics) in md
    assert "FEM predicts the applied input better on 4 joint(s)" in md


def test_no_figures_writes_the_same_numbers_without_figures(synth: tuple[Path, dict[str, np.ndarray]],
                                                            tmp_path: Path) -> None:
    """--no-figures: the same metrics.json and report text, no figure (an old one is removed)."""
    bag, _ = synth
    full, lean = tmp_path / "full", tmp_path / "lean"
    assert compare_cli.main([str(bag), "--out", str(full)]) == 0
    lean.mkdir()
    (lean / FIGURES[0]).write_bytes(b"an older run's figure")
    assert compare_cli.main([str(bag), "--out", str(lean), "--no-figures"]) == 0
    assert not any((lean / name).exists() for name in FIGURES)
    assert (lean / "metrics.json").read_text() == (full / "metrics.json").read_text()
    md_full, md_lean = (full / "report.md").read_text(), (lean / "report.md").read_text()
    assert ".png" not in md_lean and "Figures: not drawn (`--no-figures`)" in md_lean
    assert sum(ln.startswith("![") for ln in md_full.splitlines()) == len(FIGURES)
    kept = [ln for ln in md_full.splitlines() if ln and not ln.startswith("![")]
    assert [ln for ln in md_lean.splitlines() if ln and not ln.startswith("Figures: not drawn")] == kept


def test_cli_default_out_is_next_to_the_bag(synth: tuple[Path, dict[str, np.ndarray]]) -> None:
    bag, _ = synth
    assert compare_cli.main(["--no-figures", str(bag)]) == 0
    assert (bag.parent / f"{bag.name}_report" / "metrics.json").is_file()


def test_cli_errors_exit_2_with_a_message(synth: tuple[Path, dict[str, np.ndarray]], tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    bag, d = synth
    assert compare_cli.main([str(tmp_path / "missing")]) == 2
    assert "error: bag not found" in capsys.readouterr().err
    assert compare_cli.main([str(bag), "--models", "x.yaml"]) == 2
    assert "only apply with --recompute" in capsys.readouterr().err
    # A run without the FEM output: told to use --recompute.
    n = int(d["n"])
    nofem = write_run(tmp_path / "nofem", T0 + np.arange(n, dtype=np.int64) * DT, d["q"],
                      applied_u=d["applied"], dbm_u=d["dbm"])
    assert compare_cli.main([str(nofem)]) == 2
    err = capsys.readouterr().err
    assert f"no messages on {resolve(FEM_FEEDFORWARD)}" in err and "--recompute" in err
    # A truncated bag.
    (mcap,) = bag.glob("*.mcap")
    mcap.write_bytes(mcap.read_bytes()[:5000])
    assert compare_cli.main([str(bag)]) == 2
    assert "run.mcap: the bag is truncated" in capsys.readouterr().err


def test_verdict_counts_close_rmses_as_a_tie() -> None:
    from arm_supervisor.compare_metrics import TIE_TOLERANCE, verdict

    def block(fem: list[float | None], dbm: list[float | None]) -> dict:  # type: ignore[type-arg]
        return {"fem": {j: {"rmse": f} for j, f in zip(JOINT_NAMES, fem)},
                "dbm": {j: {"rmse": d} for j, d in zip(JOINT_NAMES, dbm)}}

    assert TIE_TOLERANCE == 0.05
    v = verdict(block([1.0, 1.0, 1.2, None], [1.04, 1.2, 1.0, 3.0]))
    assert v == {"slew": "tie", "shoulder": "fem", "elbow": "dbm", "wrist": None}
