#!/usr/bin/env python3
"""How long a fresh process takes to see the whole running graph, and what the listing rule costs.

Run (the network rule applies: it starts the graph's daemons and fresh ROS processes)::

    source tools/ros_env.sh && source install/setup.bash \
        && tools/in_netns.sh .venv/bin/python bench/bench_discovery.py [--starts 60] [--lists 20]

Starts the daemons of ``graph --namespace arm1`` (recorder, description publisher, bridge, FEM and
DBM nodes: the command lines :func:`arm_supervisor.graph.build_specs` gives them, the shipped
discovery profile) and lets them settle. Then, side by side in one run:

1. ``--starts`` fresh probe processes, each polling the graph every 20 ms for 4 s and noting when
   every topic and node name first appeared (seconds after its node was created). Printed: the
   distribution of the last arrival, and for each listing rule (print once the process is
   ``min_age`` s old and the graph has been unchanged for ``settle`` s) how many starts it would
   have printed before something arrived, and its wait.
2. ``--lists`` real ``ros2 topic list`` runs (the front-end, its rule ``rosgraph_cli.MIN_AGE`` /
   ``SETTLE``): misses and wall time.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT / "src" / "arm_supervisor"), str(ROOT / "src" / "arm_description")]

from arm_description.rosenv import require_network_env  # noqa: E402
from arm_supervisor import graph  # noqa: E402
from arm_supervisor.namespaces import check_namespace  # noqa: E402
from arm_supervisor.procman import ProcessManager  # noqa: E402

PROBE = r"""
import json, sys, time
import rclpy
rclpy.init(args=["--ros-args"])
node = rclpy.create_node("_bench_probe")
t1 = time.monotonic()
first = {}
while time.monotonic() - t1 < float(sys.argv[1]):
    now = time.monotonic() - t1
    for t, _ in node.get_topic_names_and_types():
        first.setdefault("topic " + t, now)
    for n, ns in node.get_node_names_and_namespaces():
        first.setdefault("node " + ns + "/" + n, now)
    time.sleep(0.02)
print(json.dumps(first))
node.destroy_node()
rclpy.shutdown()
"""

#: topics the daemons publish or subscribe (``ros2 topic list`` must print all of them)
TOPICS = {
    "/arm1/joint_states",
    "/arm1/arm/status",
    "/arm1/clock",
    "/arm1/robot_description",
    "/arm1/arm/reference",
    "/arm1/arm/planned_trajectory",
    "/arm1/arm/fem/feedforward",
    "/arm1/arm/fem/joint_torque",
    "/arm1/arm/dbm/feedforward",
    "/diagnostics",
    "/rosout",
    "/parameter_events",
}


def print_time(arrivals: list[float], min_age: float, settle: float) -> float:
    """When the rule (at least ``min_age`` s old, unchanged for ``settle`` s) would print."""
    t = min_age
    while True:
        last = max((a for a in arrivals if a <= t), default=0.0)
        if t - last >= settle:
            return t
        t = last + settle


def pct(xs: list[float], q: float) -> float:
    s = sorted(xs)
    return s[min(len(s) - 1, int(q * len(s)))]


def report_starts(rows: list[list[float]]) -> None:
    """Print the arrival distribution of the probes and what each listing rule would have done."""
    if not rows:
        return
    last = [max(a) for a in rows]
    print(
        f"fresh starts: {len(rows)}; last arrival after node creation:"
        f" median {statistics.median(last):.2f} s, p90 {pct(last, 0.9):.2f} s, max {max(last):.2f} s;"
        f" starts with something > 1.0 s: {sum(x > 1.0 for x in last)}"
    )
    for min_age, settle in ((0.0, 0.5), (0.0, 1.0), (1.5, 1.0), (2.0, 1.0), (2.5, 1.0), (3.0, 1.0)):
        waits = [print_time(a, min_age, settle) for a in rows]
        missed = sum(any(x > w for x in a) for a, w in zip(rows, waits))
        print(
            f"rule min_age {min_age:.1f} s + settle {settle:.1f} s: printed too early in {missed}"
            f" of {len(rows)} starts, wait median {statistics.median(waits):.2f} s, max {max(waits):.2f} s"
        )


def installed_rule(env: dict[str, str]) -> str:
    """The listing rule of the installed tools the front-end runs (not this source tree's)."""
    code = (
        "from arm_supervisor import rosgraph_cli as r; print(f'MIN_AGE {r.MIN_AGE} s, SETTLE {r.SETTLE} s')"
    )
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, cwd="/")
    return out.stdout.strip() or f"unknown ({out.stderr.strip()[-200:]})"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    ap.add_argument("--starts", type=int, default=60, help="fresh probe processes (default 60)")
    ap.add_argument("--lists", type=int, default=20, help="real `ros2 topic list` runs (default 20)")
    ap.add_argument("--probe-seconds", type=float, default=4.0)
    args = ap.parse_args(argv)
    env = dict(os.environ)
    require_network_env(env)
    env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(ROOT / "src/arm_supervisor/config/fastdds_discovery.xml")
    env["PYTHONUNBUFFERED"] = "1"
    ns = graph.argument_parser().parse_args(["--namespace", "arm1"])
    ns.namespace = check_namespace(ns.namespace)
    with tempfile.TemporaryDirectory() as tmp:
        specs, _ = graph.build_specs(ns, [], Path(tmp) / "out", env)
        daemons = [s for s in specs if s.name != "move"]
        pm = ProcessManager(daemons, env=env, console=False, log_dir=Path(tmp) / "logs")
        for spec in daemons:
            pm.start(spec.name)
        try:
            time.sleep(15)  # the daemons start in ~5-10 s on a 2-core machine
            if not all(pm.alive(spec.name) for spec in daemons):
                print("a daemon exited during start-up", file=sys.stderr)
                return 1
            rows = []
            for _ in range(args.starts):
                r = subprocess.run(
                    [sys.executable, "-c", PROBE, str(args.probe_seconds)],
                    env=env,
                    capture_output=True,
                    text=True,
                    timeout=60,
                )
                if r.returncode == 0 and r.stdout.strip():
                    rows.append(sorted(json.loads(r.stdout).values()))
            report_starts(rows)
            misses, walls = [], []
            for k in range(args.lists):
                t0 = time.perf_counter()
                out = subprocess.run(
                    [sys.executable, str(ROOT / "tools" / "ros2"), "topic", "list"],
                    env=env,
                    capture_output=True,
                    text=True,
                    timeout=60,
                )
                walls.append(time.perf_counter() - t0)
                lost = TOPICS - set(out.stdout.split())
                if lost or out.returncode:
                    misses.append(
                        f"list {k}: missing {sorted(lost)}, exit {out.returncode}, {walls[-1]:.2f} s"
                    )
            if walls:
                print(
                    f"`ros2 topic list` (installed rule: {installed_rule(env)}):"
                    f" {args.lists - len(misses)} of {args.lists} saw all {len(TOPICS)} topics;"
                    f" wall median {statistics.median(walls):.2f} s, max {max(walls):.2f} s"
                )
                for m in misses:
                    print("  " + m)
        finally:
            pm.teardown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
