"""Fault tests: bad and missing parameter files for every node of the graph.

Expected, for each node (``daq_bridge``, ``fem_feedforward``, ``dbm_feedforward``, ``recorder``,
``move``; the joint servo runs inside ``daq_bridge``: its choice and gains are the bridge's
``control``, ``feedforward``, ``kp``, ``ki``) and each fault (a ``--params-file`` that does not
exist, one that is not valid YAML, a value of the wrong type, a value out of its range or a file it
points to that is missing or broken):

* the node exits by itself, before it creates a publisher (so the arm never moves: no node
  that could command it is running), with a non-zero status: 2 (usage/data error);
* stderr says ``error: ...`` and names the parameter or the file; no Python traceback.

All cases run in a module fixture (one process each, ``PARALLEL`` at a time); each case is one
test. The safety knobs of the bridge (its servo gains among them) and ``move`` (``BOUNDED``) are
each tried with NaN, infinity, a negative and a huge value; the message must also state the
allowed range.
Cases that currently fail the "exit 2, no traceback" rule are marked ``xfail(strict=True)`` with
the bug (see docs/RELIABILITY.md): they turn into failures the day the bug is fixed, so the marker
gets removed then.
"""

from __future__ import annotations

import os
import signal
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
        "daq_bridge-control-unknown": (
            "daq_bridge",
            "daq_bridge:\n  ros__parameters:\n    control: bogus\n",
            "control: must be one of servo|open_loop|direct",
        ),
        "daq_bridge-feedforward-unknown": (
            "daq_bridge",
            "daq_bridge:\n  ros__parameters:\n    control: servo\n    feedforward: bogus\n",
            "feedforward: must be one of none|fem|dbm",
        ),
        "daq_bridge-open-loop-without-feedforward": (
            "daq_bridge",
            "daq_bridge:\n  ros__parameters:\n    control: open_loop\n    feedforward: none\n",
            "feedforward must be fem or dbm",
        ),
        "daq_bridge-kp-wrong-length": (
            "daq_bridge", "daq_bridge:\n  ros__parameters:\n    kp: [1.0, 2.0]\n", "kp: expected 4 values"),
        "daq_bridge-ki-wrong-length": (
            "daq_bridge", "daq_bridge:\n  ros__parameters:\n    ki: [1.0, 2.0, 3.0, 4.0, 5.0]\n",
            "ki: expected 4 values"),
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

# Safety knobs (issue 12 item 2): every one finite and bounded. Each key with NaN, +inf, a negative
# and a huge value: exit 2, the key named and, for a number of the right type, the allowed range
# (the expected ranges below are the specification, docs/DAQ.md; whole-number keys given NaN/inf
# are refused as a double for an integer parameter, naming the key).
BOUNDED: dict[str, dict[str, str]] = {
    "daq_bridge": {
        "rate": "[2, 2000] Hz", "limit_margin_deg": "[0, 20] deg", "lockstep_timeout": "(0, 10] s",
        "physics_dt": "[1e-05, 0.5] s", "command_max_age": "[0, 0.5] s",
        "start_timeout": "(0, 10] s", "discovery_wait": "[0.1, 10] s",
        "watchdog_samples": "[1, 1000] samples", "overrun_limit": "[1, 1000] samples",
        "stop_time": "[0, 10] s", "kp": "[0, 100000] u/rad", "ki": "[0, 100000] u/(rad s)",
    },
    "move": {
        "duration": "(0, 600] s", "hold_start": "[0, 600] s", "hold_goal": "[0, 600] s",
        "wait_timeout": "(0, 3600] s", "joint_state_timeout": "(0, 10] s", "service_timeout": "(0, 60] s",
        "start_tolerance_deg": "(0, 20] deg", "goal_tolerance_mm": "(0, 1000] mm",
        "goal_tolerance_deg": "(0, 180] deg", "speed_margin": "(0, 1]", "lookahead": "(0, 600] s",
    },
}
INTEGER_KEYS = {"watchdog_samples", "overrun_limit"}
LIST_KEYS = {"stop_time": 4, "kp": 4, "ki": 4}
BAD_VALUES = {"nan": ".nan", "inf": ".inf", "negative": "-1.0", "huge": "1.0e9"}
RANGE_TEXT: dict[str, str] = {}  # case id -> the range its message must state
for _node, _keys in BOUNDED.items():
    for _key, _range in _keys.items():
        for _kind, _yaml in BAD_VALUES.items():
            _val = _yaml
            if _key in INTEGER_KEYS and _kind in ("negative", "huge"):
                _val = {"negative": "-1", "huge": "1000000"}[_kind]
            if _key in LIST_KEYS:
                _val = "[" + ", ".join([_val] + ["0.3"] * (LIST_KEYS[_key] - 1)) + "]"
            _cid = f"{_node}-{_key}-{_kind}"
            CASES[_cid] = (_node, f"{_node}:\n  ros__parameters:\n    {_key}: {_val}\n", _key)
            if not (_key in INTEGER_KEYS and _kind in ("nan", "inf")):
                RANGE_TEXT[_cid] = _range
# The cases the issue reported, and the rules that join two keys (the reaction times and the
# physics step are bounded by the sample period).
CASES.update(
    {
        "daq_bridge-limit-margin-minus-1000": (
            "daq_bridge", "daq_bridge:\n  ros__parameters:\n    limit_margin_deg: -1000.0\n",
            "limit_margin_deg"),
        "daq_bridge-rate-0.001": ("daq_bridge", "daq_bridge:\n  ros__parameters:\n    rate: 0.001\n", "rate"),
        "daq_bridge-watchdog-over-0.5s": (
            "daq_bridge", "daq_bridge:\n  ros__parameters:\n    watchdog_samples: 13\n",
            "watchdog_samples: 13 samples at 25 Hz is 0.52 s; at most 0.5 s"),
        "daq_bridge-overrun-over-0.5s-at-100Hz": (
            "daq_bridge", "daq_bridge:\n  ros__parameters:\n    rate: 100.0\n    overrun_limit: 51\n",
            "overrun_limit: 51 samples at 100 Hz"),
        "daq_bridge-physics-dt-zero": (
            "daq_bridge", "daq_bridge:\n  ros__parameters:\n    physics_dt: 0.0\n", "physics_dt"),
        "daq_bridge-physics-dt-over-the-period": (
            "daq_bridge", "daq_bridge:\n  ros__parameters:\n    physics_dt: 0.05\n",
            "physics_dt: must be <= the sample period 0.04 s"),
        "daq_bridge-command-max-age-over-0.5s": (
            "daq_bridge", "daq_bridge:\n  ros__parameters:\n    command_max_age: 0.6\n", "command_max_age"),
        "daq_bridge-start-timeout-zero": (
            "daq_bridge", "daq_bridge:\n  ros__parameters:\n    start_timeout: 0.0\n", "start_timeout"),
        "daq_bridge-kp-1e6": (
            "daq_bridge", "daq_bridge:\n  ros__parameters:\n    kp: [300.0, 300.0, 1.0e6, 120.0]\n", "kp"),
    }
)
RANGE_TEXT.update({"daq_bridge-limit-margin-minus-1000": "[0, 20] deg",
                   "daq_bridge-rate-0.001": "[2, 2000] Hz", "daq_bridge-physics-dt-zero": "[1e-05, 0.5] s",
                   "daq_bridge-command-max-age-over-0.5s": "[0, 0.5] s",
                   "daq_bridge-start-timeout-zero": "(0, 10] s", "daq_bridge-kp-1e6": "[0, 100000] u/rad"})
# Command-line arguments of ``move`` override its parameters: bounded the same way.
EXTRA_ARGS: dict[str, list[str]] = {"move-duration-argument-1e9": ["--duration", "1e9"],
                                    "move-hold-goal-argument-nan": ["--hold-goal", "nan"],
                                    "move-lookahead-argument-nan": ["--lookahead", "nan"]}
CASES["move-duration-argument-1e9"] = ("move", "", "duration")
CASES["move-hold-goal-argument-nan"] = ("move", "", "hold_goal")
CASES["move-lookahead-argument-nan"] = ("move", "", "lookahead")
RANGE_TEXT.update({"move-duration-argument-1e9": "(0, 600] s", "move-hold-goal-argument-nan": "[0, 600] s",
                   "move-lookahead-argument-nan": "(0, 600] s"})

# Fixed (arm_description.ros_common.init_ros / parameter_errors in every main): RCL_INIT_BUG, TYPE_BUG.
XFAIL: dict[str, str] = {}
PARALLEL = 8  # processes at a time (the machine is shared)
HANG = 60.0  # s: a case still running this long kept running (it should exit within a few seconds)


@pytest.fixture(scope="module")
def outcomes(tmp_path_factory: pytest.TempPathFactory) -> dict[str, tuple[int | None, str, float]]:
    """Run every case at once; case id -> (exit status, stderr+stdout, seconds)."""
    from arm_description.rosenv import network_env_problem

    env = dict(os.environ)
    problem = network_env_problem(env)
    if problem is not None:
        pytest.fail(f"refusing to start a ROS process: {problem}", pytrace=False)
    env["PYTHONUNBUFFERED"] = "1"
    env["PYTHONFAULTHANDLER"] = "1"  # a case that hangs is ended with SIGABRT: its stacks show where
    tmp = tmp_path_factory.mktemp("params")
    (tmp / "broken_arm.yaml").write_text("links: [1, 2\n")
    (tmp / "garbage_models.yaml").write_text("joints: [1, 2\n")

    def start(cid: str) -> tuple[subprocess.Popen[str], float]:
        node, text, _want = CASES[cid]
        pkg, name = NODES[node]
        if text is None:
            pfile = tmp / "nonexistent_params.yaml"
        else:
            pfile = tmp / f"{cid}.yaml"
            pfile.write_text(text.replace("{tmp}", str(tmp)))
        argv = [exe(pkg, name), *EXTRA_ARGS.get(cid, []), "--ros-args", "--params-file", str(pfile)]
        if node == "recorder":
            argv += ["-p", f"output:={tmp / cid / 'bag'}"]
        if node == "move" and "wait_timeout" not in cid:
            argv += ["-p", "wait_timeout:=3.0"]
        proc = subprocess.Popen(argv, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                start_new_session=True)
        return proc, time.monotonic()

    def finish(cid: str, p: subprocess.Popen[str], t0: float) -> None:
        if p.poll() is None:  # still running after HANG s: its Python stacks, then the end
            p.send_signal(signal.SIGABRT)
            try:
                out, _ = p.communicate(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                out, _ = p.communicate()
            results[cid] = (None, out, time.monotonic() - t0)
            return
        out, _ = p.communicate()
        results[cid] = (p.returncode, out, time.monotonic() - t0)

    results: dict[str, tuple[int | None, str, float]] = {}
    queue = list(CASES)
    running: dict[str, tuple[subprocess.Popen[str], float]] = {}
    while queue or running:
        while queue and len(running) < PARALLEL:
            cid = queue.pop(0)
            running[cid] = start(cid)
        done = [cid for cid, (p, _t0) in running.items() if p.poll() is not None]
        if not done:
            oldest = min(running, key=lambda c: running[c][1])
            if time.monotonic() - running[oldest][1] > HANG:
                done = [oldest]
            else:
                time.sleep(0.05)
                continue
        for cid in done:
            finish(cid, *running.pop(cid))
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


@pytest.mark.parametrize("case", sorted(RANGE_TEXT))
def test_bounded_parameters_state_the_allowed_range(
    case: str, outcomes: dict[str, tuple[int | None, str, float]]
) -> None:
    """Expected: the message of a refused safety knob names the key and its allowed range."""
    code, text, _secs = outcomes[case]
    _node, _content, key = CASES[case]
    assert code == 2, text[-1500:]
    line = next((ln for ln in text.splitlines() if ln.startswith("error:")), "")
    assert key in line and RANGE_TEXT[case] in line, f"expected {key!r} and {RANGE_TEXT[case]!r} in {line!r}"
