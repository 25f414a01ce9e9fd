"""Fault tests: bad and missing parameter files for every node of the graph.

Expected, for each node (``daq_bridge``, ``fem_feedforward``, ``dbm_feedforward``, ``servo``,
``recorder``, ``move``) and each fault (a ``--params-file`` that does not exist, one that is not
valid YAML, a value of the wrong type, a value out of its range or a file it points to that is
missing or broken):

* the node exits by itself, before it creates a publisher (so the arm never moves: no node
  that could command it is running), with a non-zero status: 2 (usage/data error);
* stderr says ``error: ...`` and names the parameter or the file; no Python traceback.

All cases run at once (in parallel, one process each) in a module fixture; each case is one test.
Cases that currently fail the "exit 2, no traceback" rule are marked ``xfail(strict=True)`` with
the bug (see docs/RELIABILITY.md): they turn into failures the day the bug is fixed, so the marker
gets removed then.
"""

from __future__ import annotations

import os
import subprocess
import time
from typing import Any

import pytest
from systest import exe

pytestmark = pytest.mark.ros

NODES = {
    "daq_bridge": ("arm_daq_bridge", "daq_bridge"),
    "fem_feedforward": ("arm_fem_model", "fem_feedforward"),
    "dbm_feedforward": ("arm_dbm_model", "dbm_feedforward"),
    "servo": ("arm_supervisor", "servo"),
    "recorder": ("arm_supervisor", "recorder"),
    "move": ("arm_supervisor", "move"),
}

RCL_INIT_BUG = (
    "bug: a --params-file rcl cannot read (missing or not YAML) makes rclpy.init raise "
    "RCLError before main's error handling: traceback, exit 1 (every node's main)"
)
TYPE_BUG = (
    "bug: a parameter of the wrong type raises InvalidParameterTypeException, which main "
    "does not catch: traceback, exit 1"
)

# case id -> (node, params file text or None for a missing file, expected text in stderr)
CASES: dict[str, tuple[str, str | None, str]] = {}
for _n in NODES:
    CASES[f"{_n}-missing-file"] = (_n, None, "nonexistent_params.yaml")
    CASES[f"{_n}-not-yaml"] = (_n, f"{_n}:\n  ros__parameters:\n    x: [1, \n", f"{_n}-not-yaml.yaml")
CASES.update(
    {
        "daq_bridge-rate-negative": (
            "daq_bridge",
            "daq_bridge:\n  ros__parameters:\n    rate: -5.0\n",
            "rate",
        ),
        "daq_bridge-backend-unknown": (
            "daq_bridge",
            "daq_bridge:\n  ros__parameters:\n    backend: bogus\n",
            "bogus",
        ),
        "daq_bridge-rate-wrong-type": (
            "daq_bridge",
            "daq_bridge:\n  ros__parameters:\n    rate: fast\n",
            "rate",
        ),
        "fem_feedforward-arm-file-missing": (
            "fem_feedforward",
            "fem_feedforward:\n  ros__parameters:\n    arm_file: {tmp}/no_arm.yaml\n",
            "no_arm.yaml",
        ),
        "fem_feedforward-arm-file-broken": (
            "fem_feedforward",
            "fem_feedforward:\n  ros__parameters:\n    arm_file: {tmp}/broken_arm.yaml\n",
            "broken_arm.yaml",
        ),
        "fem_feedforward-voltage-wrong-type": (
            "fem_feedforward",
            "fem_feedforward:\n  ros__parameters:\n    supply_voltage: twelve\n",
            "supply_voltage",
        ),
        "dbm_feedforward-models-missing": (
            "dbm_feedforward",
            "dbm_feedforward:\n  ros__parameters:\n    models_file: {tmp}/no_models.yaml\n",
            "no_models.yaml",
        ),
        "dbm_feedforward-models-not-yaml": (
            "dbm_feedforward",
            "dbm_feedforward:\n  ros__parameters:\n    models_file: {tmp}/garbage_models.yaml\n",
            "garbage_models.yaml",
        ),
        "dbm_feedforward-model-wrong-type": (
            "dbm_feedforward",
            "dbm_feedforward:\n  ros__parameters:\n    model: 3\n",
            "model",
        ),
        "servo-feedforward-unknown": (
            "servo",
            "servo:\n  ros__parameters:\n    feedforward: bogus\n",
            "feedforward",
        ),
        "servo-kp-wrong-length": ("servo", "servo:\n  ros__parameters:\n    kp: [1.0, 2.0]\n", "kp"),
        "recorder-queue-depth-zero": (
            "recorder",
            "recorder:\n  ros__parameters:\n    queue_depth: 0\n",
            "queue_depth",
        ),
        "recorder-flush-wrong-type": (
            "recorder",
            "recorder:\n  ros__parameters:\n    flush_interval: soon\n",
            "flush_interval",
        ),
        "move-duration-negative": ("move", "move:\n  ros__parameters:\n    duration: -1.0\n", "duration"),
        "move-goal-unreachable": (
            "move",
            "move:\n  ros__parameters:\n    goal_xyz: [5.0, 5.0, 5.0]\n",
            "reach",
        ),
    }
)
# Fixed (arm_description.ros_common.init_ros / parameter_errors in every main): RCL_INIT_BUG, TYPE_BUG.
XFAIL: dict[str, str] = {}


@pytest.fixture(scope="module")
def outcomes(tmp_path_factory: pytest.TempPathFactory) -> dict[str, tuple[int | None, str, float]]:
    """Run every case at once; case id -> (exit status, stderr+stdout, seconds)."""
    from arm_description.rosenv import network_env_problem

    env = dict(os.environ)
    problem = network_env_problem(env)
    if problem is not None:
        pytest.fail(f"refusing to start a ROS process: {problem}", pytrace=False)
    env["PYTHONUNBUFFERED"] = "1"
    tmp = tmp_path_factory.mktemp("params")
    (tmp / "broken_arm.yaml").write_text("links: [1, 2\n")
    (tmp / "garbage_models.yaml").write_text("joints: [1, 2\n")
    procs: dict[str, tuple[subprocess.Popen[str], float]] = {}
    for cid, (node, text, _want) in CASES.items():
        pkg, name = NODES[node]
        if text is None:
            pfile = tmp / "nonexistent_params.yaml"
        else:
            pfile = tmp / f"{cid}.yaml"
            pfile.write_text(text.replace("{tmp}", str(tmp)))
        argv = [exe(pkg, name), "--ros-args", "--params-file", str(pfile)]
        if node == "recorder":
            argv += ["-p", f"output:={tmp / cid / 'bag'}"]
        if node == "move":
            argv += ["-p", "wait_timeout:=3.0"]
        procs[cid] = (
            subprocess.Popen(
                argv,
                env=env,
                stdout=subprocess.PIPE,
                stderr=subprocess.STDOUT,
                text=True,
                start_new_session=True,
            ),
            time.monotonic(),
        )
    results: dict[str, tuple[int | None, str, float]] = {}
    for cid, (p, t0) in procs.items():
        try:
            out, _ = p.communicate(timeout=60)
        except subprocess.TimeoutExpired:
            p.kill()
            out, _ = p.communicate()
            results[cid] = (None, out, time.monotonic() - t0)
            continue
        results[cid] = (p.returncode, out, time.monotonic() - t0)
    return results


def _params() -> list[Any]:
    out = []
    for cid in CASES:
        marks = [pytest.mark.xfail(strict=True, reason=XFAIL[cid])] if cid in XFAIL else []
        out.append(pytest.param(cid, id=cid, marks=marks))
    return out


@pytest.mark.parametrize("case", _params())
def test_bad_parameters_stop_the_node_with_a_clear_error(
    case: str, outcomes: dict[str, tuple[int | None, str, float]]
) -> None:
    """Expected: the node exits by itself with status 2, ``error: ...`` naming the key or file."""
    code, text, _secs = outcomes[case]
    node, _content, want = CASES[case]
    assert code is not None, f"{node} kept running on bad parameters:\n{text[-2000:]}"
    assert code != 0, text[-2000:]
    assert want in text, f"the error does not name {want!r}:\n{text[-2000:]}"
    assert "Traceback" not in text, f"{node}: a traceback instead of an error message:\n{text[-2000:]}"
    assert "error:" in text, text[-2000:]
    assert code == 2, f"{node}: exit {code}, expected 2 (usage/data error):\n{text[-1500:]}"
