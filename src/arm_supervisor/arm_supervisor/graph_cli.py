"""``ros2 run arm_supervisor graph`` (the README's ``make run``): the whole graph with one command.

Starts every node as its own process with its parameters (:mod:`arm_supervisor.procman`), in
this order: ``recorder`` (first, so it records everything), ``daq_bridge`` (simulated arm,
lockstep by default; it runs the joint servo in its sample loop), ``fem_feedforward``,
``dbm_feedforward``, then the supervisor ``move`` (once the domain check below has passed);
forwards their output prefixed with the node's name; tears everything down (SIGINT,
SIGTERM, SIGKILL) when ``move`` ends, on Ctrl-C, or when any node fails; then prints where the
bag is and, if the comparison (``arm_supervisor.compare_cli``) is available, writes the report and
prints where it is.

Usage::

    graph [--plant physics|table2] [--feedforward none|fem|dbm] [--open-loop] [--timing lockstep|realtime]
          [--rig default|nominal|PATH] [--rig-seed N]
          [--out DIR] [--models FILE] [--dbm-model linear|sdp] [--no-compare] [--no-figures]
          [--domain-check-only]
          [--foxglove [--foxglove-port 8765]] [--namespace NS] [-- MOVE ARGS...]

``--foxglove`` also starts ``foxglove_bridge`` (the live view, :mod:`arm_supervisor.foxglove_node`):
open ``ws://localhost:8765`` in the Foxglove app (docs/RUNNING.md).

Unknown options and everything after ``--`` go to ``move`` (``--duration 4``, ``--goal X Y Z`` ...).
Every node reads its defaults from ``config/<node>.yaml`` of this package (the same files the
``launch/move.launch.py`` of a full ROS install uses); the options above override them.

Fast DDS discovery timing: unless ``FASTRTPS_DEFAULT_PROFILES_FILE`` is set, the children get
``config/fastdds_discovery.xml`` (announcements every 0.5 s instead of 3 s; the discovery range stays
LOCALHOST), so that every node matches every other before the move starts.

``--namespace NS`` runs the whole graph under the ROS namespace ``/NS`` (every child gets
``--ros-args -r __ns:=/NS -r /clock:=/NS/clock``: :mod:`arm_supervisor.namespaces`), so a second arm
runs beside the first on one ROS domain: its topics are ``/NS/joint_states``, ``/NS/arm/reference``
..., its services ``/NS/arm/activate`` ..., its simulated clock ``/NS/clock``; the bag records
these full names and the bag check and the report read them. The domain check then refuses only
a bridge in the same namespace (and names the other arms it saw).

Output folder (default ``runs/<UTC timestamp>/``, ``runs/<UTC timestamp>_NS/`` with a namespace):
``bag/`` (the rosbag2 recording),
``summary.json`` (the move's summary), ``logs/<node>.log``, ``graph.json`` (what ran, with the DBM
models file and kind the comparison reuses), ``rig.yaml`` (the concrete simulated rig, physics
plant), and ``report/`` (the comparison report). The report is written whenever the run recorded
a move (the bag is finalised and the move wrote its summary), also when the move missed its goal
(stated at the report's top).

``--dbm-model``: which models of the models file the DBM node inverts; default ``sdp`` for
``--plant table2`` (the plant *is* Table 2's SDP models), otherwise the node's configured default
(``config/dbm_feedforward.yaml`` ``model:``, ``linear``). A models file without that kind for every
joint is refused before anything starts (exit 2).

Parameters reach the nodes through generated parameter files (``params/<node>.yaml`` of the output
folder, :func:`arm_supervisor.paramfile.params_yaml`), never as ``-p key:=value``: rcl would re-read
a value such as ``runs/a #b`` or ``20261216`` as YAML (a comment, an integer).

``--feedforward`` is the model input the bridge's servo adds to its PI; ``--open-loop`` applies that
input alone, with no feedback (``control: open_loop``: the purest test of a feedforward model).

While the other nodes start, the graph looks for another ``daq_bridge`` (or ``/joint_states``
publisher) on its ROS domain for 3.5 s; ``move`` starts only after that, and the graph stops with
exit 2 if there is one (``--domain-check-only`` does only that). Nothing moves before ``move``
activates the bridge, and the graph's own bridge listens for another one before it publishes.
After the run, the bag is checked against the move's summary
(:func:`arm_supervisor.bagcheck.check_run`): every sample the supervisor answered must have its
``/arm/reference`` and ``/joint_states`` in the bag, else ``bag incomplete: N of M samples (...)``.

Exit status: 0 when the move succeeded, no node failed and the bag holds the whole run; 3 when the
move completed outside its goal tolerance (the move's own status) and no node failed; 1 when a
node failed, the move did not succeed otherwise or the bag is incomplete; 2 for usage errors (an
``--out`` that cannot be created, another bridge on the domain, a move that ``move`` would refuse:
:func:`check_move` plans it before anything starts, leaving no output folder behind), including an
environment that breaks the network rule (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and a
``ROS_DOMAIN_ID`` of its own are required); 130 on Ctrl-C.

This module is the command's ROS part (the domain check, :func:`other_bridges`) and its ``main``;
the plan is :mod:`arm_supervisor.graph` and the decisions :mod:`arm_supervisor.graph_checks` (both
ROS-free).
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import sys
import threading
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from arm_description.rosenv import network_env_problem

from .graph import (
    DOMAIN_CHECK_WAIT,
    PACKAGE,
    GraphError,
    argument_parser,
    build_specs,
    default_out_dir,
    share_file,
)
from .graph_checks import (
    ChildOutcome,
    busy_message,
    check_move_args,
    discovery_profile,
    domain_wait_problem,
    foreign_endpoints,
    outcome,
    split_argv,
)
from .namespaces import NamespaceError, check_namespace, other_arms
from .procman import ProcessManager


def other_bridges(env: dict[str, str], wait: float = DOMAIN_CHECK_WAIT,
                  own_pids: Callable[[], set[int]] | None = None, namespace: str = "/",
                  seen: list[str] | None = None) -> str:
    """Describe what already drives an arm on this ROS domain ('' if nothing does).

    A ``daq_bridge`` node's endpoint on ``/joint_states`` or ``/arm/status`` (publisher, or the
    subscription of a bridge still checking for another), or any ``/joint_states`` publisher, seen
    within ``wait`` seconds (a short-lived rclpy node, same discovery profile as the children).
    Endpoints of the graph's own children (``own_pids``: they start while the check runs) are
    recognised by the process id Fast DDS puts in their GID
    (:func:`arm_supervisor.graph_checks.foreign_endpoints`); with another middleware the graph does
    not start its bridge before the check is over (``main``). Two bridges on one domain would both
    follow the references. The topics are those of ``namespace`` (the check's node runs in it): a
    bridge of another namespace is another arm, not refused; their namespaces go to ``seen``.
    '' also when the check itself cannot run (it then says why on stderr):
    the bridge refuses a second bridge on its own as well.
    """
    import time

    try:
        import rclpy
        from rclpy.context import Context
        from rclpy.signals import SignalHandlerOptions
    except ImportError as exc:
        print(f"graph: cannot check the domain for another bridge ({exc})", file=sys.stderr)
        return ""
    from arm_description.interfaces import JOINT_STATES, STATUS

    def foreign(infos: Any, bridge_only: bool) -> list[str]:
        return foreign_endpoints(infos, own_pids() if own_pids is not None else set(), bridge_only)

    saved = {k: os.environ.get(k) for k in ("FASTRTPS_DEFAULT_PROFILES_FILE",)}
    os.environ.update({k: env[k] for k in saved if k in env})
    ctx = Context()
    found: list[str] = []
    try:
        rclpy.init(args=["--ros-args"], context=ctx, signal_handler_options=SignalHandlerOptions.NO)
        node = rclpy.create_node("graph_domain_check", context=ctx, start_parameter_services=False,
                                 enable_rosout=False, namespace=namespace)
        try:
            deadline = time.monotonic() + wait
            while not found and time.monotonic() < deadline:
                found = foreign(node.get_publishers_info_by_topic(JOINT_STATES), False)
                for topic in (JOINT_STATES, STATUS):
                    found += foreign(node.get_publishers_info_by_topic(topic), True)
                    found += foreign(node.get_subscriptions_info_by_topic(topic), True)
                time.sleep(0.05)
            if seen is not None:  # the other arms on the domain (bridges in other namespaces)
                seen += other_arms(node.get_node_names_and_namespaces(), namespace)
        finally:
            node.destroy_node()
    except Exception as exc:  # an rmw that cannot start here: the nodes will say more
        print(f"graph: cannot check the domain for another bridge ({type(exc).__name__}: {exc})",
              file=sys.stderr)
        return ""
    finally:
        with contextlib.suppress(Exception):
            rclpy.shutdown(context=ctx)
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    return busy_message(found, env.get("ROS_DOMAIN_ID"), namespace)


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``graph``; returns (and exits with) the status."""
    argv, move_args = split_argv(sys.argv[1:] if args is None else args)
    ap = argument_parser()
    ns, unknown = ap.parse_known_args(argv)
    move_args = unknown + move_args
    try:  # a ROS namespace name, else exit 2 before anything is created
        ns.namespace = check_namespace(ns.namespace)
    except NamespaceError as exc:
        print(f"error: graph: {exc}", file=sys.stderr)
        return _exit(2, args)
    if (code := check_move_args(move_args)) is not None:  # a bad option: exit 2 before anything starts
        return _exit(code, args)
    env = dict(os.environ)
    problem = network_env_problem(env)
    if problem is not None:
        print(f"error: graph: refusing to start ROS processes: {problem}", file=sys.stderr)
        return _exit(2, args)
    child_env = discovery_profile(env, share_file(PACKAGE, "config/fastdds_discovery.xml", env))
    if problem := domain_wait_problem(ns.domain_check_wait):
        print(f"error: graph: {problem}", file=sys.stderr)
        return _exit(2, args)
    if ns.domain_check_only:
        busy = other_bridges(child_env, ns.domain_check_wait, namespace=ns.namespace)
        print(f"error: graph: {busy}" if busy else
              f"graph: no daq_bridge on ROS_DOMAIN_ID={env.get('ROS_DOMAIN_ID')}",
              file=sys.stderr if busy else sys.stdout)
        return _exit(2 if busy else 0, args)
    out = Path(ns.out) if ns.out else default_out_dir(namespace=ns.namespace)
    if (out / "bag").exists():
        print(f"error: graph: {out / 'bag'} already exists; choose another --out", file=sys.stderr)
        return _exit(2, args)
    created = not out.exists()
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        print(f"error: graph: --out {out}: cannot create the output folder: {exc}", file=sys.stderr)
        return _exit(2, args)

    def refuse(message: str) -> int:  # nothing started: leave no output folder behind that we made
        print(f"error: graph: {message}", file=sys.stderr)
        if created:
            shutil.rmtree(out, ignore_errors=True)
        return _exit(2, args)

    if ns.open_loop and ns.feedforward == "none":
        return refuse("--open-loop applies the feedforward alone: choose --feedforward fem or dbm")
    try:  # every option and file is checked before anything starts, and before the domain check
        specs, info = build_specs(ns, move_args, out, env)
    except GraphError as exc:
        return refuse(str(exc))
    # The domain check runs while the nodes start; move (the only node that activates the bridge)
    # starts once it has passed, and a busy domain stops the graph before anything moved.
    checked = threading.Event()
    busy_box: list[str] = []
    arms_seen: list[str] = []
    fast_dds = child_env.get("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp") == "rmw_fastrtps_cpp"
    for spec in specs:  # Fast DDS: own endpoints are told apart by pid (other_bridges), else wait
        if spec.name == "move" or (spec.name == "daq_bridge" and not fast_dds):
            specs[specs.index(spec)] = replace(spec, gate=checked)
    try:
        if info["rig"] is not None:  # the concrete rig (arm_daq_bridge.rig.load_run_rig reads it back)
            (out / "rig.yaml").write_text(info["rig"].pop("yaml"), encoding="utf-8")
        (out / "graph.json").write_text(json.dumps(info, indent=2) + "\n", encoding="utf-8")
    except OSError as exc:
        print(f"error: graph: --out {out}: cannot write {out / 'graph.json'}: {exc}", file=sys.stderr)
        return _exit(2, args)
    pm = ProcessManager(specs, env=child_env, log_dir=out / "logs", drain_time=0.3,
                        task_grace=5.0)

    def own_pids() -> set[int]:
        return set(pm.pids().values())

    def domain_check() -> None:
        busy_box.append(other_bridges(child_env, ns.domain_check_wait, own_pids, ns.namespace, arms_seen))
        if busy_box[0]:
            pm.request_stop(signal.SIGTERM)
        checked.set()

    threading.Thread(target=domain_check, name="graph-domain-check", daemon=True).start()
    pm.say(f"plant {ns.plant}, timing {ns.timing}, feedforward {ns.feedforward}; output {out}"
           + ("" if ns.namespace == "/" else f"; namespace {ns.namespace}"))
    pm.say(f"DBM models: {info['dbm_models_note']}")
    if info["rig"] is not None:
        pm.say(f"rig: {info['rig']['name']}, seed {info['rig']['seed']} ({out / 'rig.yaml'})")
    result = pm.run()
    checked.wait(ns.domain_check_wait + 5.0)
    if busy_box and busy_box[0]:  # nothing moved: move never started
        return refuse(busy_box[0])
    if arms_seen:
        pm.say(f"other arms on this ROS domain (not ours): namespace {', '.join(arms_seen)}")
    children = [ChildOutcome(c.name, c.returncode, c.failed) for c in result.children]
    code = outcome(result.returncode, result.reason, children, out, not ns.no_compare, pm.say,
                   figures=not ns.no_figures)
    return _exit(code, args)


def _exit(code: int, args: Sequence[str] | None) -> int:
    if args is None:
        sys.exit(code)
    return code


if __name__ == "__main__":
    main()
