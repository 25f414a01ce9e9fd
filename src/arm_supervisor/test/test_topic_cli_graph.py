"""``ros2 topic list`` (and node/service/param list) against the graph's own running nodes, 20 of 20.

The graph's daemons (recorder, description publisher, daq_bridge, FEM and DBM nodes) run with the
exact command lines ``graph --namespace arm1`` gives them (:func:`arm_supervisor.graph.build_specs`)
and the graph's discovery profile; the front-end (``tools/ros2``) runs with
``FASTRTPS_DEFAULT_PROFILES_FILE`` cleared, so it must give the tools the profile itself. Each of
20 fresh ``ros2 topic list`` runs (two at a time) must print every topic of the graph, in
ros2cli's format (one name per line, sorted); the other listing verbs see the namespaced graph too.
"""

from __future__ import annotations

import os
import time
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import pytest
from test_ros2_verbs import ros2

from arm_supervisor import graph
from arm_supervisor.namespaces import check_namespace
from arm_supervisor.procman import ProcessManager

#: discovery timing: the listings' claims (20/20) are for this machine, not one shared with a test
#: worker running a whole graph beside them (there a node's name lagged > 1 s behind once)
pytestmark = [pytest.mark.ros, pytest.mark.quiet_machine]

ROOT = Path(__file__).resolve().parents[3]

#: every topic of the running daemons (publishers and subscriptions), as ros2cli lists them
TOPICS = {"/arm1/joint_states", "/arm1/arm/status", "/arm1/clock", "/arm1/robot_description",
          "/arm1/arm/reference", "/arm1/arm/planned_trajectory", "/arm1/arm/fem/feedforward",
          "/arm1/arm/fem/joint_torque", "/arm1/arm/dbm/feedforward", "/diagnostics", "/rosout",
          "/parameter_events"}
NODES = {"/arm1/recorder", "/arm1/description_publisher", "/arm1/daq_bridge", "/arm1/fem_feedforward",
         "/arm1/dbm_feedforward"}


@pytest.fixture(scope="module")
def daemons(tmp_path_factory: pytest.TempPathFactory) -> Iterator[ProcessManager]:
    """Run the graph's daemons under /arm1 (move left out: the graph just stands there)."""
    from arm_description.rosenv import network_env_problem

    env = dict(os.environ)
    problem = network_env_problem(env)
    if problem is not None:
        pytest.fail(f"refusing to start a ROS process: {problem}", pytrace=False)
    profile = ROOT / "src" / "arm_supervisor" / "config" / "fastdds_discovery.xml"
    env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(profile)  # the graph's children get it
    env["PYTHONUNBUFFERED"] = "1"
    ns = graph.argument_parser().parse_args(["--namespace", "arm1"])
    ns.namespace = check_namespace(ns.namespace)
    tmp = tmp_path_factory.mktemp("graph")
    specs, _ = graph.build_specs(ns, [], tmp / "out", env)
    pm = ProcessManager([s for s in specs if s.name != "move"], env=env, console=False, log_dir=tmp / "logs")
    try:
        for spec in pm.specs:
            pm.start(spec.name)
        yield pm
    finally:
        pm.teardown()


@pytest.fixture(scope="module")
def up(daemons: ProcessManager) -> ProcessManager:
    """Wait until one listing shows the whole graph (the daemons start in ~5-10 s on this machine)."""
    deadline = time.monotonic() + 90
    seen: set[str] = set()
    while time.monotonic() < deadline:
        dead = [s.name for s in daemons.specs if not daemons.alive(s.name)]
        assert not dead, f"daemons exited: {dead}"
        seen = set(ros2("topic", "list").stdout.split())
        if seen >= TOPICS:
            return daemons
        time.sleep(0.5)
    pytest.fail(f"the graph did not come up: missing {sorted(TOPICS - seen)}")


def test_topic_list_sees_the_whole_namespaced_graph_20_of_20(up: Any) -> None:
    """20 fresh ``ros2 topic list`` runs, four at a time, each print every topic of the graph."""
    misses: list[str] = []

    def one(k: int) -> None:
        out = ros2("topic", "list")  # a fresh process with its own discovery
        lines = out.stdout.splitlines()
        lost = TOPICS - set(lines)
        if out.returncode or lost:
            misses.append(f"try {k}: missing {sorted(lost)} (exit {out.returncode})")
        if lines != sorted(lines) or not all(x.startswith("/") and " " not in x for x in lines):
            misses.append(f"try {k}: not ros2cli's format: {lines}")

    with ThreadPoolExecutor(max_workers=4) as pool:  # four tools at once on two cores: a loaded machine
        list(pool.map(one, range(20)))
    assert not misses, misses


def test_the_other_listings_see_the_namespaced_graph(up: Any) -> None:
    calls = {"typed": ("topic", "list", "-t"), "nodes": ("node", "list"), "services": ("service", "list"),
             "params": ("param", "list", "/arm1/daq_bridge"),
             "get": ("param", "get", "/arm1/daq_bridge", "timing")}
    with ThreadPoolExecutor(max_workers=len(calls)) as pool:  # each a fresh process, all at once
        res = dict(zip(calls, pool.map(lambda argv: ros2(*argv), calls.values())))
    typed = res["typed"].stdout.splitlines()
    assert "/arm1/joint_states [sensor_msgs/msg/JointState]" in typed
    assert "/arm1/clock [rosgraph_msgs/msg/Clock]" in typed
    assert set(res["nodes"].stdout.split()) >= NODES
    services = set(res["services"].stdout.split())
    assert {"/arm1/arm/activate", "/arm1/arm/deactivate", "/arm1/arm/estop", "/arm1/arm/reset"} <= services
    params = res["params"]
    assert params.returncode == 0 and "  timing" in params.stdout.splitlines(), params.stdout + params.stderr
    got = res["get"]
    assert got.stdout.strip() == "String value is: lockstep", got.stdout + got.stderr
