"""System test of the table2 plant: ``graph --plant table2``, every node its own process, lockstep.

On the table2 plant (Table 2's SDP models driven by u) the paper's move cannot reach its goal: the
SDP shoulder needs u ~ 128 to hold theta2 = 76.7 deg (docs/COMPARE.md), so the move completes
outside its goal tolerance (exit 3). Checked here:

* the graph exits 3 (the move's status), the other nodes exit 0, and the report is written anyway,
  with the goal miss stated at its top;
* the DBM node inverted the SDP models (``graph.json`` ``dbm_model: sdp``, ``model: sdp`` in its
  parameter file);
* along the measured path (the paper's method) the DBM (SDP) predicts the applied input within
  5 u RMSE on every joint over the move: the models are the plant.

Needs `make build` (installed executables) and the network rule (conftest refuses otherwise).
"""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path
from typing import Any

import pytest
import yaml
from systest import exe

pytestmark = pytest.mark.ros

JOINTS = ["slew", "shoulder", "elbow", "wrist"]


@pytest.fixture(scope="module")
def table2_run(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    from arm_description.rosenv import network_env_problem

    env = dict(os.environ)
    problem = network_env_problem(env)
    if problem is not None:
        pytest.fail(f"refusing to start a ROS process: {problem}", pytrace=False)
    env.update({"PYTHONUNBUFFERED": "1", "MPLBACKEND": "Agg"})
    out = tmp_path_factory.mktemp("table2") / "run"
    proc = subprocess.run([exe("arm_supervisor", "graph"), "--plant", "table2", "--out", str(out),
                           "--no-figures"], env=env, capture_output=True, text=True, timeout=180,
                          start_new_session=True)
    return {"out": out, "proc": proc, "text": proc.stdout + proc.stderr}


def test_goal_missed_exits_3_and_still_writes_the_report(table2_run: dict[str, Any]) -> None:
    text, out = table2_run["text"], table2_run["out"]
    assert table2_run["proc"].returncode == 3, text[-6000:]
    assert "[graph] move: exit 3" in text
    for node in ("recorder", "daq_bridge", "fem_feedforward", "dbm_feedforward"):
        assert f"[graph] {node}: exit 0 after SIGINT" in text, text[-4000:]
    assert f"[graph] report: {out / 'report' / 'report.md'}" in text, text[-4000:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["completed"] is True and summary["within_tolerance"] is False
    md = (out / "report" / "report.md").read_text()
    first = md.split("\n\n")[1]
    assert first.startswith("> **Goal missed.**"), md[:600]
    assert f"{summary['goal_position_error_mm']:.2f} mm" in first and "status 3" in first


def test_the_dbm_node_inverts_the_sdp_models(table2_run: dict[str, Any]) -> None:
    out = table2_run["out"]
    info = json.loads((out / "graph.json").read_text())
    assert info["plant"] == "table2" and info["dbm_model"] == "sdp"
    argv = info["processes"]["dbm_feedforward"]
    files = [argv[i + 1] for i, a in enumerate(argv) if a == "--params-file"]
    params = yaml.safe_load(Path(files[-1]).read_text(encoding="utf-8"))["dbm_feedforward"]["ros__parameters"]
    assert params["model"] == "sdp"
    assert "(sdp)" in (out / "logs" / "dbm_feedforward.log").read_text()


def test_dbm_sdp_along_the_measured_path_is_within_5_u_on_every_joint(table2_run: dict[str, Any]) -> None:
    m = json.loads((table2_run["out"] / "report" / "metrics.json").read_text())
    assert "sdp models" in m["sources_measured"]["dbm"]
    mv = m["move"]
    assert mv["samples"] == 81
    for j in JOINTS:
        dbm = mv["input_prediction_measured"]["dbm"][j]
        assert dbm["n"] == 81 and dbm["rmse"] <= 5.0, (j, dbm)
        # the paper's method is at least as close as the plan-based feedforward (which also holds
        # the servo's tracking error)
        assert dbm["rmse"] <= mv["input_prediction"]["dbm"][j]["rmse"] + 1e-9, j
