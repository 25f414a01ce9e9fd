"""System test of the rig: ``graph --rig nominal`` and ``--rig default`` both complete the paper's move.

Each run: the move ends within its goal tolerance (the servo's PI reaches the goal on the rig too),
``rig.yaml`` is in the run directory and is the rig the bridge simulated (its SHA-256 is in every
``/arm/status`` of the bag), :func:`arm_daq_bridge.rig.load_run_rig` reads it back, and the
report's FEM input-prediction error is larger on the default rig than on the nominal one (where the
FEM is the plant). Needs `make build` and the network rule (conftest refuses otherwise).
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
from pathlib import Path
from typing import Any

import pytest
from systest import exe, read_bag

from arm_daq_bridge.rig import load_run_rig
from arm_description.params import load_arm

pytestmark = pytest.mark.ros
JOINTS = ["slew", "shoulder", "elbow", "wrist"]


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, dict[str, Any]]:
    from arm_description.rosenv import network_env_problem

    env = dict(os.environ)
    problem = network_env_problem(env)
    if problem is not None:
        pytest.fail(f"refusing to start a ROS process: {problem}", pytrace=False)
    env.update({"PYTHONUNBUFFERED": "1", "MPLBACKEND": "Agg"})
    out: dict[str, dict[str, Any]] = {}
    for rig in ("nominal", "default"):
        d = tmp_path_factory.mktemp(rig) / "run"
        proc = subprocess.run([exe("arm_supervisor", "graph"), "--out", str(d), "--rig", rig, "--no-figures"],
                              env=env, capture_output=True, text=True, timeout=180, start_new_session=True)
        out[rig] = {"dir": d, "proc": proc, "text": proc.stdout + proc.stderr}
    return out


@pytest.mark.parametrize("rig", ["nominal", "default"])
def test_the_move_reaches_its_goal_on_the_rig(runs: dict[str, dict[str, Any]], rig: str) -> None:
    r = runs[rig]
    assert r["proc"].returncode == 0, r["text"][-6000:]
    assert f"[graph] rig: {rig}, seed 1" in r["text"]
    summary = json.loads((r["dir"] / "summary.json").read_text())
    assert summary["completed"] and summary["within_tolerance"] and summary["move_samples"] == 81


@pytest.mark.parametrize("rig", ["nominal", "default"])
def test_the_rig_is_recorded_and_is_what_the_bridge_ran(runs: dict[str, dict[str, Any]], rig: str) -> None:
    d: Path = runs[rig]["dir"]
    text = (d / "rig.yaml").read_text()
    data = load_run_rig(d)
    assert data is not None and data["name"] == rig and data["seed"] == 1
    arm = load_arm()
    masses = [data["arm"]["links"][j]["mass"] for j in JOINTS]
    if rig == "nominal":
        assert masses == [lk.mass for lk in arm.links] and data["arm"]["payload"]["mass"] == arm.payload_mass
    else:
        assert all(m != lk.mass for m, lk in zip(masses, arm.links))
    sha = hashlib.sha256(text.encode()).hexdigest()
    statuses = [m for _, m in read_bag(d / "bag")["/arm/status"]]
    assert statuses
    for st in statuses:
        vals = {kv.key: kv.value for kv in st.status[0].values}
        assert (vals["rig"], vals["rig_seed"], vals["rig_sha256"]) == (rig, "1", sha)
    assert json.loads((d / "graph.json").read_text())["rig"]["sha256"] == sha


def test_the_fem_predicts_the_nominal_rig_better(runs: dict[str, dict[str, Any]]) -> None:
    rmse = {}
    for rig in ("nominal", "default"):
        m = json.loads((runs[rig]["dir"] / "report" / "metrics.json").read_text())
        rmse[rig] = [m["move"]["input_prediction"]["fem"][j]["rmse"] for j in JOINTS]
    assert sum(rmse["default"]) > sum(rmse["nominal"]) + 2.0, rmse
