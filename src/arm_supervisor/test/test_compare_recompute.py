"""compare --recompute: old runs re-compared with other model constants and files.

The bag's FEM outputs were computed with the printed torque constants (K_m of Table 1 as printed) and
a 24 V supply; recomputing with the shipped (corrected, 12 V) constants must give the shared FEM
function's numbers for those constants, and recomputing with the bag's own constants must give the
recorded numbers back. The same for the DBM with the Table 2 models file.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from arm_dbm_model.feedforward import feedforward_sequence
from arm_dbm_model.models_io import default_models_path
from arm_description.interfaces import JOINT_NAMES
from arm_description.params import load_arm
from arm_description.trajectory import plan_paper_move
from arm_fem_model.feedforward import FemFeedforward
from arm_supervisor import compare_cli
from arm_supervisor.runio import Planned
from arm_supervisor.runwrite import write_run

T0 = 5_000_000_000
DT = 40_000_000
HOLD = 10


@pytest.fixture(scope="module")
def old_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, np.ndarray]]:
    arm = load_arm()
    traj = plan_paper_move(arm)
    q = np.vstack([np.tile(traj.q[0], (HOLD, 1)), traj.q, np.tile(traj.q[-1], (HOLD, 1))])
    qd = np.vstack([np.zeros((HOLD, 4)), traj.qd, np.zeros((HOLD, 4))])
    qdd = np.vstack([np.zeros((HOLD, 4)), traj.qdd, np.zeros((HOLD, 4))])
    n = q.shape[0]
    old = FemFeedforward(arm.with_torque_constant("printed").with_supply_voltage(24.0)).batch(q, qd, qdd)
    dbm_old, _ = feedforward_sequence(np.degrees(q), default_models_path(), joints=JOINT_NAMES)
    rng = np.random.default_rng(2)
    applied = old.u * 0.5 + rng.normal(0.0, 2.0, size=(n, 4))
    bag = write_run(tmp_path_factory.mktemp("old") / "run", T0 + np.arange(n, dtype=np.int64) * DT, q,
                    ref_qd=qd, ref_qdd=qdd, measured_q=q, applied_u=applied, command_u=applied,
                    fem_u=old.u, fem_torque=old.torque_q, dbm_u=dbm_old + 5.0,  # an "old" DBM, offset by 5
                    planned=Planned(T0 + HOLD * DT, traj.t, traj.q, traj.qd, traj.qdd),
                    status={"backend": "sim/table2", "plant": "table2"})
    return bag, {"q": q, "qd": qd, "qdd": qdd, "fem_old": old.u, "dbm_old": dbm_old, "applied": applied}


def _metrics(out: Path) -> dict:  # type: ignore[type-arg]
    return json.loads((out / "metrics.json").read_text())


def test_recompute_with_other_constants(old_run: tuple[Path, dict[str, np.ndarray]], tmp_path: Path) -> None:
    bag, d = old_run
    assert compare_cli.main(["--no-figures", str(bag), "--out", str(tmp_path / "rec"), "--recompute"]) == 0
    m = _metrics(tmp_path / "rec")
    new = FemFeedforward(load_arm()).batch(d["q"], d["qd"], d["qdd"]).u
    assert not np.allclose(new, d["fem_old"], atol=1.0)  # the constants really differ
    sl = slice(HOLD, HOLD + 81)
    for j, name in enumerate(JOINT_NAMES):
        e_new = new[sl, j] - d["applied"][sl, j]
        assert m["move"]["input_prediction"]["fem"][name]["rmse"] == pytest.approx(np.sqrt(np.mean(e_new**2)))
        # DBM recomputed from Table 2 (default for the table2 plant): the 5-unit offset is gone.
        e_dbm = d["dbm_old"][sl, j] - d["applied"][sl, j]
        assert m["move"]["input_prediction"]["dbm"][name]["rmse"] == pytest.approx(np.sqrt(np.mean(e_dbm**2)))
    assert "recomputed offline" in m["sources"]["fem"] and "corrected" in m["sources"]["fem"]
    assert m["source_details"]["fem"]["torque_constant"] == "corrected"
    assert "table2.yaml" in m["sources"]["dbm"]


def test_recompute_with_the_runs_own_constants_reproduces_the_recording(
        old_run: tuple[Path, dict[str, np.ndarray]], tmp_path: Path) -> None:
    bag, _ = old_run
    assert compare_cli.main(["--no-figures", str(bag), "--out", str(tmp_path / "rec_old"), "--recompute",
                             "--torque-constant", "printed", "--supply-voltage", "24",
                             "--models", str(default_models_path())]) == 0
    assert compare_cli.main(["--no-figures", str(bag), "--out", str(tmp_path / "recorded")]) == 0
    rec, orig = _metrics(tmp_path / "rec_old"), _metrics(tmp_path / "recorded")
    for name in JOINT_NAMES:
        a = rec["move"]["input_prediction"]["fem"][name]
        b = orig["move"]["input_prediction"]["fem"][name]
        assert a["rmse"] == pytest.approx(b["rmse"], rel=1e-9, abs=1e-9)
        assert a["correlation"] == pytest.approx(b["correlation"], rel=1e-9)
        # The recorded DBM carries the +5 offset; the recomputed one does not.
        assert orig["move"]["input_prediction"]["dbm"][name]["bias"] == pytest.approx(
            rec["move"]["input_prediction"]["dbm"][name]["bias"] + 5.0, abs=1e-9)
    assert orig["sources"]["fem"].startswith("recorded")


def test_recompute_errors(old_run: tuple[Path, dict[str, np.ndarray]], tmp_path: Path,
                          capsys: pytest.CaptureFixture[str]) -> None:
    bag, _ = old_run
    assert compare_cli.main([str(bag), "--out", str(tmp_path / "x"), "--recompute", "--models",
                             str(tmp_path / "nope.yaml")]) == 2
    assert "nope.yaml" in capsys.readouterr().err
    bad_arm = tmp_path / "arm.yaml"
    bad_arm.write_text("format: armlab-arm/1\njoint_names: [slew]\n")
    assert compare_cli.main([str(bag), "--out", str(tmp_path / "y"), "--recompute", "--fem-params",
                             str(bad_arm)]) == 2
    assert "joint_names" in capsys.readouterr().err
    assert compare_cli.main([str(bag), "--out", str(tmp_path / "z"), "--recompute",
                             "--supply-voltage", "-3"]) == 2
    assert "supply_voltage" in capsys.readouterr().err
