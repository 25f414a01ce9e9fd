"""The ``graph`` command's decisions that need no ROS: move's options, the domain check, the run's outcome.

* :func:`check_move_args`: the options that go to ``move``, parsed by move's own parser first;
* :func:`endpoint_pid16`, :func:`foreign_endpoints`, :func:`busy_message`: what the domain check
  (:func:`arm_supervisor.graph_cli.other_bridges`, which reads the endpoints off the graph) counts as
  another arm on the ROS domain;
* :func:`check_bag`, :func:`run_compare`, :func:`outcome`: after the run, the bag against the move's
  summary (:func:`arm_supervisor.bagcheck.check_run`), the comparison report, and the graph's exit
  status from the children's (docs/RUNNING.md).
"""

from __future__ import annotations

import importlib
import json
import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from arm_description.interfaces import JOINT_STATES, REFERENCE, resolve

from .bridge_client import EXIT_GOAL

PACKAGE = "arm_supervisor"


def check_move_args(move_args: Sequence[str]) -> int | None:
    """Parse the options that go to ``move`` with move's own parser, before anything starts.

    Returns None if move accepts them; else argparse's exit status after its message (2 for an
    unknown or malformed option, 0 after ``graph -- --help`` printed move's options).
    """
    from .move_config import argument_parser as move_parser

    ap = move_parser()
    ap.prog = "graph --"
    ap.description = ("The options graph passes to move (after --, and every option graph itself does not "
                      "know; graph --help lists graph's own).")
    try:
        ap.parse_args(list(move_args))
    except SystemExit as exc:
        return exc.code if isinstance(exc.code, int) else 2
    return None


def split_argv(argv: Sequence[str]) -> tuple[list[str], list[str]]:
    """Split graph's command line into (graph's own arguments, the arguments after ``--``).

    ``ros2 run`` style ROS arguments (from ``--ros-args`` on) mean nothing to graph and are dropped.
    """
    args = list(argv)
    if "--ros-args" in args:
        args = args[:args.index("--ros-args")]
    if "--" in args:
        i = args.index("--")
        return args[:i], args[i + 1:]
    return args, []


def domain_wait_problem(wait: float) -> str:
    """Why ``--domain-check-wait`` is unusable ('' if it is fine: 0.1 to 30 s)."""
    if math.isfinite(wait) and 0.1 <= wait <= 30.0:
        return ""
    return f"--domain-check-wait: must be in [0.1, 30] s, got {wait!r}"


def discovery_profile(env: dict[str, str], profile: Path | None) -> dict[str, str]:
    """Return the children's environment: ``env`` plus armlab's Fast DDS discovery profile where it applies.

    Only with Fast DDS and when ``FASTRTPS_DEFAULT_PROFILES_FILE`` is not set already.
    """
    out = dict(env)
    if profile is not None and "FASTRTPS_DEFAULT_PROFILES_FILE" not in env \
            and env.get("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp") == "rmw_fastrtps_cpp":
        out["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(profile)
    return out


def endpoint_pid16(gid: bytes) -> int | None:
    """Return the low 16 bits of the process id in a Fast DDS endpoint GID (None for other vendors).

    Fast DDS builds a participant's GUID prefix as vendor id (0x01 0x0f), host id (2 bytes), the
    process id's low 16 bits (little endian), then random and counter bytes (measured here: a
    publisher of pid 16606 = 0x40de had GID 010f7f01de40...).
    """
    if len(gid) < 6 or gid[0] != 0x01 or gid[1] != 0x0F:
        return None
    return int.from_bytes(gid[4:6], "little")


def foreign_endpoints(infos: Iterable[Any], own_pids: set[int], bridge_only: bool) -> list[str]:
    """Name the endpoints (rclpy TopicEndpointInfo-like) not of the graph's own children.

    ``bridge_only``: only ``daq_bridge`` nodes count. An endpoint whose Fast DDS GID carries the
    low 16 bits of one of ``own_pids`` is the graph's own.
    """
    mine = {p & 0xFFFF for p in own_pids}
    out = []
    for info in infos:
        if bridge_only and info.node_name != "daq_bridge":
            continue
        if endpoint_pid16(bytes(info.endpoint_gid)) in mine:
            continue
        out.append(f"{info.node_namespace.rstrip('/')}/{info.node_name}")
    return out


def busy_message(found: Sequence[str], domain: str | None, namespace: str = "/") -> str:
    """Return the refusal for another arm seen on the domain ('' when ``found`` is empty).

    ``namespace``: the graph's (a bridge there is the same arm's place; other namespaces are other arms).
    """
    if not found:
        return ""
    names = ", ".join(f"node {n}" for n in sorted(set(found)))
    where = "" if namespace == "/" else f" in namespace {namespace}"
    return (f"another arm is already running{where} on ROS_DOMAIN_ID={domain or '?'} ({names}); "
            "stop it first or use another ROS_DOMAIN_ID" + ("" if namespace == "/" else " or --namespace"))


def check_bag(bag: Path, summary_file: Path) -> tuple[str, str]:
    """Check the run's bag against the move's summary: (what it holds, problem or '')."""
    from .bagcheck import BagCheckError, check_run
    from .runio import RunError

    try:
        summary = json.loads(summary_file.read_text(encoding="utf-8"))
        if not isinstance(summary, dict):
            raise BagCheckError("not a JSON object")
        res = check_run(bag, summary)
    except (OSError, ValueError, RunError) as exc:  # BagCheckError and JSON errors are ValueErrors
        return "", f"cannot check the bag against {summary_file}: {exc}"
    if not res.complete:
        return "", res.problem()
    topics = [resolve(t, res.namespace) for t in (REFERENCE, JOINT_STATES, *(t for t, _, _ in res.models))]
    listed = ", ".join(topics[:-1]) + " and " + topics[-1]
    return (f"bag complete: all {res.expected} samples of the run ({res.move_expected} of the planned "
            f"move) have their {listed}"), ""


def run_compare(bag: Path, report: Path, figures: bool = True) -> tuple[Path | None, str]:
    """Write the comparison report with ``arm_supervisor.compare_cli`` if it exists; (report.md, note)."""
    try:
        cli = importlib.import_module(f"{PACKAGE}.compare_cli")
    except ImportError as exc:
        return None, f"comparison not available ({exc}); skipped"
    if not hasattr(cli, "build_parser") or not hasattr(cli, "run_compare"):
        return None, "comparison not available (arm_supervisor.compare_cli lacks run_compare); skipped"
    try:
        args = cli.build_parser().parse_args([str(bag), "--out", str(report),
                                              *(() if figures else ("--no-figures",))])
        md, text = cli.run_compare(args)
    except Exception as exc:  # a report failure must not hide where the bag is
        return None, f"comparison failed: {exc}"
    return Path(md), str(text)


@dataclass(frozen=True)
class ChildOutcome:
    """What the outcome needs of one child: its name, exit status and whether it failed."""

    name: str
    returncode: int | None
    failed: bool


def outcome(returncode: int, reason: str, children: Sequence[ChildOutcome], out: Path, compare: bool,
            say: Callable[[str], None], figures: bool = True) -> int:
    """After the run: where the bag is, the bag check, the report; the graph's exit status.

    ``returncode``/``reason``: the process manager's. 0 stays 0 only with a complete bag; 1 becomes
    3 (:data:`EXIT_GOAL`) when only the move failed, with its own status 3 (outside the goal
    tolerance), and the bag is whole. The report is written whenever the run recorded a move.
    """
    code = returncode
    bag_problem = ""
    bag = out / "bag"
    if (bag / "metadata.yaml").is_file():
        say(f"bag: {bag}")
    elif bag.exists():
        say(f"bag: {bag} (not finalised: repair it with `ros2 bag reindex {bag}`)")
    else:
        say("no bag was written")
    if (out / "summary.json").is_file():
        say(f"summary: {out / 'summary.json'}")
        if (bag / "metadata.yaml").is_file():
            held, bag_problem = check_bag(bag, out / "summary.json")
            say(bag_problem or held)
            if bag_problem and code == 0:
                code, reason = 1, bag_problem.split(" (")[0]
    others_ok = all(not c.failed for c in children if c.name != "move")
    move_goal = any(c.name == "move" and c.returncode == EXIT_GOAL for c in children)
    if code == 1 and returncode == 1 and others_ok and move_goal and not bag_problem:
        code = EXIT_GOAL  # the move completed, outside its goal tolerance: its own status
    recorded_move = returncode == 0 or (out / "summary.json").is_file()
    if recorded_move and compare and (bag / "metadata.yaml").is_file():
        md, note = run_compare(bag, out / "report", figures)
        if md is not None:
            for line in note.strip().splitlines():
                say(line)
            say(f"report: {md}")
        else:
            say(note)
    say("done" if code == 0 else f"FAILED ({reason or 'see above'}), exit {code}")
    return code
