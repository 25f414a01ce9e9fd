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
          [--out DIR] [--models FILE] [--dbm-model linear|sdp] [--no-compare] [--domain-check-only]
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
"""

from __future__ import annotations

import argparse
import contextlib
import datetime as _dt
import importlib
import importlib.util
import json
import math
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

from .namespaces import (
    NamespaceError,
    check_namespace,
    child_ros_args,
    namespaced_params_yaml,
    other_arms,
    out_dir_name,
    rekeyed_params,
)
from .procman import ProcessManager, ProcessSpec

PACKAGE = "arm_supervisor"
PLANTS = ("physics", "table2")
TIMINGS = ("lockstep", "realtime")
FEEDFORWARDS = ("none", "fem", "dbm")
DBM_MODELS = ("linear", "sdp")
#: The move's exit status when it completed outside the goal tolerance (arm_supervisor.move).
EXIT_GOAL = 3
#: s the graph looks for another bridge on its domain (while its nodes start; move waits for it).
#: Every armlab process runs with the shipped Fast DDS profile (announcements every 0.5 s): a bridge
#: started so was seen after 0.06-0.72 s (20 tries, idle and at load 7). A participant with Fast
#: DDS's default profile announces every 3 s and was seen after 0.16-2.97 s: for such a neighbour,
#: ``--domain-check-wait 3.5`` (the bridge also refuses activation while it sees another one).
DOMAIN_CHECK_WAIT = 1.5
#: s the graph's own bridge looks for another one (the graph's check just covered DOMAIN_CHECK_WAIT)
BRIDGE_DISCOVERY_WAIT = 0.5
#: how far ahead move streams the references (s): the whole paper move in lockstep (move caps it at
#: half the topics' depth in samples), half a second in real time (a stalled supervisor costs nothing)
LOCKSTEP_LOOKAHEAD = 60.0
REALTIME_LOOKAHEAD = 0.5
#: lockstep: the nodes that read their clock get ``use_sim_time`` (the recorder's log times, move's
#: and the live view's time); the model nodes and the description publisher never read theirs (their
#: outputs carry the reference's stamp) and stay off /clock: each /clock subscriber is one more
#: process woken every simulated sample, which halved the lockstep speed (9-14x against 21-27x)
SIM_TIME_NODES = ("recorder", "move", "foxglove_bridge")

#: node name -> (package, executable); the order is the start order.
NODES: dict[str, tuple[str, str]] = {
    "recorder": ("arm_supervisor", "recorder"),
    "description_publisher": ("arm_description", "description_publisher"),
    "daq_bridge": ("arm_daq_bridge", "daq_bridge"),
    "fem_feedforward": ("arm_fem_model", "fem_feedforward"),
    "dbm_feedforward": ("arm_dbm_model", "dbm_feedforward"),
    "move": ("arm_supervisor", "move"),
}


class GraphError(RuntimeError):
    """The graph cannot be started (exit 2); the message says why."""


def find_executable(pkg: str, exe: str, env: dict[str, str] | None = None) -> str:
    """``<prefix>/lib/<pkg>/<exe>`` for the first ament prefix that has ``pkg`` (as ``ros2 run``)."""
    env = dict(os.environ) if env is None else env
    for prefix in env.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if not prefix:
            continue
        marker = Path(prefix) / "share" / "ament_index" / "resource_index" / "packages" / pkg
        path = Path(prefix) / "lib" / pkg / exe
        if marker.is_file() and path.is_file():
            return str(path)
    raise GraphError(f"executable {exe!r} of package {pkg!r} not found on AMENT_PREFIX_PATH "
                     "(build with `make build` and `source install/setup.bash`)")


def share_file(pkg: str, rel: str, env: dict[str, str] | None = None) -> Path | None:
    """Return a file of ``pkg``'s share directory (the first prefix that has the package), else None.

    Only when no ament prefix has ``pkg`` at all is the source tree searched (running from source).
    """
    env = dict(os.environ) if env is None else env
    for prefix in env.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if prefix and (Path(prefix) / "share" / pkg).is_dir():
            cand = Path(prefix) / "share" / pkg / rel
            return cand if cand.is_file() else None
    spec = importlib.util.find_spec(pkg)
    if spec is not None and spec.origin:
        here = Path(spec.origin).resolve().parent
        for cand in (here / rel, here.parent / rel):
            if cand.is_file():
                return cand
    return None


def config_file(node: str, env: dict[str, str] | None = None) -> Path | None:
    """Return this package's default parameter file of ``node`` (``config/<node>.yaml``)."""
    return share_file(PACKAGE, f"config/{node}.yaml", env)


def dbm_models_file(plant: str, env: dict[str, str] | None = None, rig: str | None = None
                    ) -> tuple[Path | None, str]:
    """Return the DBM models file for ``plant`` (and ``rig``) and a note saying where it comes from.

    table2 plant -> Table 2 of the paper (arm_dbm_model's ``config/table2.yaml``); physics plant ->
    the models identified on the simulated rig by ``identify`` (``make models``): on the default rig
    (its default seed) ``config/physics_models.yaml``, on the nominal rig
    ``config/physics_models_nominal.yaml``; falling back to Table 2 (with a note) where none exists.
    A rig spec file or another rig seed gets the default rig's models: identify that rig with
    ``identify --rig ... --rig-seed ...`` and pass ``--models`` for its own.
    """
    table2 = share_file("arm_dbm_model", "config/table2.yaml", env)
    if plant == "physics":
        name = "physics_models_nominal.yaml" if rig == "nominal" else "physics_models.yaml"
        ident = share_file(PACKAGE, f"config/{name}", env)
        if ident is not None:
            which = "nominal rig" if rig == "nominal" else "default rig, seed 1"
            return ident, f"models identified on the simulated {which} ({ident})"
        return table2, (f"no models identified from the physics sim yet (config/{name}); "
                        f"using Table 2 of the paper ({table2})")
    return table2, f"Table 2 of the paper ({table2})"


def default_out_dir(now: _dt.datetime | None = None, namespace: str = "/") -> Path:
    """``runs/<UTC timestamp>/`` under the current directory (``..._NS/`` in a namespace)."""
    now = now or _dt.datetime.now(_dt.UTC)
    return Path("runs") / out_dir_name(now.strftime("%Y%m%dT%H%M%SZ"), namespace)


def argument_parser() -> argparse.ArgumentParser:
    """Build the parser of the graph's options; anything unknown goes to ``move``."""
    ap = argparse.ArgumentParser(
        prog="graph", description="Run the whole armlab graph (bridge with its servo, FEM, DBM, recorder, "
        "move), "
        "each node its own process; unknown options and everything after -- go to move.")
    ap.add_argument("--plant", choices=PLANTS, default="physics", help="simulated plant (default physics)")
    ap.add_argument("--feedforward", choices=FEEDFORWARDS, default="none",
                    help="feedforward the bridge's servo adds to its PI (default none: model-free input)")
    ap.add_argument("--open-loop", action="store_true",
                    help="apply the --feedforward input alone, without feedback (needs fem or dbm)")
    ap.add_argument("--timing", choices=TIMINGS, default="lockstep", help="bridge timing (default lockstep)")
    ap.add_argument("--out", metavar="DIR", help="output folder (default runs/<UTC timestamp>/)")
    ap.add_argument("--models", metavar="FILE", help="DBM models file (default: depends on --plant)")
    ap.add_argument("--dbm-model", choices=DBM_MODELS, default=None,
                    help="models the DBM node inverts (default: sdp for --plant table2, else the node's "
                    "config, linear)")
    ap.add_argument("--seed", type=int, default=None, help="simulation seed of the bridge")
    ap.add_argument("--rig", metavar="default|nominal|PATH", default=None,
                    help="simulated rig of the physics plant: the shipped default rig spec (default), the "
                    "arm as drawn (nominal, the FEM's own arm) or a rig spec file (docs/DAQ.md)")
    ap.add_argument("--rig-seed", type=int, default=None, metavar="N", help="seed of the rig (default 1)")
    ap.add_argument("--no-compare", action="store_true", help="do not write the comparison report")
    ap.add_argument("--wait-timeout", type=float, default=60.0, metavar="S",
                    help="how long move waits for the graph (s, default 60)")
    ap.add_argument("--foxglove", action="store_true",
                    help="serve the live view (Foxglove WebSocket, 127.0.0.1) while the graph runs")
    ap.add_argument("--foxglove-port", type=int, default=8765, metavar="PORT",
                    help="port of the live view (default 8765)")
    ap.add_argument("--domain-check-wait", type=float, default=DOMAIN_CHECK_WAIT, metavar="S",
                    help="how long to look for another bridge on the domain "
                    f"(s, default {DOMAIN_CHECK_WAIT:g}; "
                    "3.5 also finds participants without armlab's discovery profile)")
    ap.add_argument("--namespace", metavar="NS", default=None,
                    help="run the graph under the ROS namespace /NS (a second arm beside the first on "
                    "one domain; its clock is /NS/clock)")
    ap.add_argument("--domain-check-only", action="store_true",
                    help="only check for a daq_bridge on this ROS domain (exit 0 if none, 2 if one runs)")
    return ap


def _ros_args(node: str, env: dict[str, str], params_file: Path, namespace: str = "/") -> list[str]:
    args = ["--ros-args", "-r", f"__node:={node}", *child_ros_args(namespace)]
    cfg = config_file(node, env)
    if cfg is not None and namespace != "/":  # its key `node:` would not match /NS/node: rekeyed copy
        copy = params_file.with_name(f"{node}.config.yaml")
        try:
            copy.parent.mkdir(parents=True, exist_ok=True)
            copy.write_text(rekeyed_params(cfg, node, namespace), encoding="utf-8")
        except (OSError, NamespaceError) as exc:
            raise GraphError(f"cannot write the parameter files: {exc}") from None
        cfg = copy
    if cfg is not None:
        args += ["--params-file", str(cfg)]
    return [*args, "--params-file", str(params_file)]


def node_parameters(ns: argparse.Namespace, out: Path, env: dict[str, str]) -> dict[str, Any]:
    """Return every node's parameters for the options ``ns`` (the graph's and the launch file's).

    The result: ``params`` (node -> its parameters on top of ``config/<node>.yaml``), ``rig`` (the
    concrete rig of the physics plant or None), ``models``, ``models_note``, ``dbm_kind``. Raises
    :class:`GraphError` for a bad option or file. ``launch/move.launch.py`` calls it too, so the
    launched graph has the same parameters as ``graph``'s.
    """
    models: Path | None
    if ns.models:
        given = Path(ns.models)
        if not given.is_file():
            raise GraphError(f"--models {ns.models}: no such file")
        models, models_note = given, f"models file given on the command line ({given})"
    else:
        models, models_note = dbm_models_file(ns.plant, env, getattr(ns, "rig", None))
    if models is None:
        raise GraphError("the DBM models file (arm_dbm_model config/table2.yaml) was not found; build first")
    dbm_kind = dbm_model_kind(ns, env)
    check_dbm_models(models, dbm_kind)
    params: dict[str, dict[str, Any]] = {
        "recorder": {"output": str((out / "bag").resolve())},
        # The graph has just looked for another bridge on the domain for DOMAIN_CHECK_WAIT s (main),
        # so its own bridge repeats that check only briefly; it still refuses activation while
        # another bridge publishes its topics.
        "daq_bridge": {"backend": "sim", "plant": ns.plant, "timing": ns.timing,
                       "discovery_wait": BRIDGE_DISCOVERY_WAIT,
                       "control": "open_loop" if ns.open_loop else "servo", "feedforward": ns.feedforward},
        "description_publisher": {},
        "fem_feedforward": {},
        "dbm_feedforward": {"models_file": str(models), "model": dbm_kind},
        "move": {"summary_file": str((out / "summary.json").resolve()), "wait_for_recorder": True,
                 "models": ["fem", "dbm"], "wait_timeout": float(ns.wait_timeout),
                 # lockstep: the whole run is streamed at once (the bridge then steps as fast as the plant)
                 "lookahead": LOCKSTEP_LOOKAHEAD if ns.timing == "lockstep" else REALTIME_LOOKAHEAD},
    }
    if ns.seed is not None:
        params["daq_bridge"]["seed"] = int(ns.seed)
    if ns.timing == "lockstep":  # the nodes that read their clock run on /clock (the bridge is the clock)
        for node in SIM_TIME_NODES:
            if node in params:
                params[node]["use_sim_time"] = True
    rig, rig_name, rig_seed = None, getattr(ns, "rig", None), getattr(ns, "rig_seed", None)
    if ns.plant == "physics":  # the rig the bridge simulates; graph writes it to OUT/rig.yaml
        from arm_daq_bridge.rig import RigError, rig_for_run
        try:
            rig, params["daq_bridge"]["rig"] = rig_for_run(rig_name, rig_seed)
        except RigError as exc:
            raise GraphError(str(exc)) from None
        params["daq_bridge"]["rig_seed"] = rig.seed
    elif rig_name is not None or rig_seed is not None:
        raise GraphError(
            f"--rig/--rig-seed: the rig is simulated by --plant physics only, got --plant {ns.plant}")
    return {"params": params, "rig": rig, "models": models, "models_note": models_note, "dbm_kind": dbm_kind}


def build_specs(ns: argparse.Namespace, move_args: Sequence[str], out: Path, env: dict[str, str]
                ) -> tuple[list[ProcessSpec], dict[str, Any]]:
    """Return the process list of the graph and a description of it (for graph.json)."""
    chosen = node_parameters(ns, out, env)
    params, rig, models = chosen["params"], chosen["rig"], chosen["models"]
    models_note, dbm_kind = chosen["models_note"], chosen["dbm_kind"]
    check_move(move_args, params["move"], env)
    specs = []
    params_dir = out.resolve() / "params"
    namespace = getattr(ns, "namespace", None) or "/"
    for node, (pkg, exe) in NODES.items():
        argv = [find_executable(pkg, exe, env)]
        if node == "move":
            argv += list(move_args)
        argv += _ros_args(node, env, params_dir / f"{node}.yaml", namespace)
        specs.append(ProcessSpec(node, tuple(argv), kind="task" if node == "move" else "daemon"))
    try:
        params_dir.mkdir(parents=True, exist_ok=True)
        for node in params:
            (params_dir / f"{node}.yaml").write_text(namespaced_params_yaml(node, params[node], namespace),
                                                     encoding="utf-8")
    except OSError as exc:
        raise GraphError(f"--out {out}: cannot write the parameter files: {exc}") from None
    if getattr(ns, "foxglove", False):  # the live view, started before move
        params["foxglove_bridge"] = {"port": int(ns.foxglove_port)}
        try:
            (params_dir / "foxglove_bridge.yaml").write_text(
                namespaced_params_yaml("foxglove_bridge", params["foxglove_bridge"], namespace),
                encoding="utf-8")
        except OSError as exc:
            raise GraphError(f"--out {out}: cannot write the parameter files: {exc}") from None
        specs.insert(len(specs) - 1, ProcessSpec("foxglove_bridge", (
            find_executable(PACKAGE, "foxglove_bridge", env),
            *_ros_args("foxglove_bridge", env, params_dir / "foxglove_bridge.yaml", namespace)),
            kind="daemon"))
    info = {"plant": ns.plant, "feedforward": ns.feedforward, "timing": ns.timing, "namespace": namespace,
            "control": params["daq_bridge"]["control"],
            "dbm_models": str(models), "dbm_models_note": models_note, "dbm_model": dbm_kind,
            "move_args": list(move_args),
            "processes": {s.name: list(s.argv) for s in specs},
            "rig": None if rig is None else {"name": rig.name, "seed": rig.seed, "file": "rig.yaml",
                                             "sha256": rig.sha256(), "yaml": rig.to_yaml()}}
    return specs, info


def check_move(move_args: Sequence[str], graph_params: dict[str, Any], env: dict[str, str] | None = None
               ) -> None:
    """Refuse (GraphError) a move that ``move`` itself would refuse before anything moved.

    ``move`` checks its arguments and plans (reachability, joint limits, motor speeds) only once the
    graph runs; refused there, it left an output folder with a bag behind that made the same command
    fail the next time (``OUT/bag already exists``). The same checks run here first, on the
    parameters ``move`` will get: its defaults, ``config/move.yaml``, the graph's own ones, then the
    arguments. ``--help`` and ``--from-current`` moves (planned from the measured pose) are left to
    ``move``.
    """
    if "-h" in move_args or "--help" in move_args:
        return
    import yaml

    from arm_description import kinematics as kin
    from arm_description.params import ParameterError, load_arm
    from arm_description.trajectory import PlanError

    from .bridge_client import UsageError
    from .move_config import PARAMETERS, build_config
    from .supervisor import plan_move

    params = dict(PARAMETERS)
    cfg_file = config_file("move", env)
    if cfg_file is not None:
        try:
            doc = yaml.safe_load(cfg_file.read_text(encoding="utf-8")) or {}
            params.update(doc.get("move", {}).get("ros__parameters", {}) or {})
        except (OSError, yaml.YAMLError, AttributeError) as exc:
            raise GraphError(f"{cfg_file}: cannot read the move's parameters: {exc}") from None
    params.update(graph_params)
    try:
        cfg = build_config(params, list(move_args))
        if not cfg.from_current:
            plan_move(cfg.request, load_arm(cfg.arm_file or None))
    except (UsageError, ParameterError) as exc:
        raise GraphError(f"move: {exc}") from None
    except (PlanError, kin.KinematicsError) as exc:
        raise GraphError(f"move refused before anything started: {exc}") from None


def dbm_model_kind(ns: argparse.Namespace, env: dict[str, str] | None = None) -> str:
    """Return the DBM node's ``model``: ``--dbm-model``, else sdp on table2, else the node's config."""
    if ns.dbm_model:
        return str(ns.dbm_model)
    if ns.plant == "table2":
        return "sdp"
    cfg = config_file("dbm_feedforward", env)
    if cfg is not None:
        import yaml

        try:
            doc = yaml.safe_load(cfg.read_text(encoding="utf-8")) or {}
            kind = doc.get("dbm_feedforward", {}).get("ros__parameters", {}).get("model")
        except (OSError, yaml.YAMLError, AttributeError):
            kind = None
        if kind in DBM_MODELS:
            return str(kind)
    return "linear"


def check_dbm_models(models: Path, kind: str) -> None:
    """Refuse a models file that the DBM node could not load, or that lacks ``kind`` for a joint."""
    from arm_dbm_model.models_io import ModelFileError, load_models

    try:
        ms = load_models(models)
    except ModelFileError as exc:
        raise GraphError(f"DBM models: {exc}") from None
    missing = [name for name, jm in ms.joints.items() if getattr(jm, kind, None) is None]
    if missing:
        raise GraphError(f"--dbm-model {kind}: {models} has no {kind} model for joint(s) {missing}; "
                         f"choose --dbm-model {'linear' if kind == 'sdp' else 'sdp'} or another --models")


def endpoint_pid16(gid: bytes) -> int | None:
    """Return the low 16 bits of the process id in a Fast DDS endpoint GID (None for other vendors).

    Fast DDS builds a participant's GUID prefix as vendor id (0x01 0x0f), host id (2 bytes), the
    process id's low 16 bits (little endian), then random and counter bytes (measured here: a
    publisher of pid 16606 = 0x40de had GID 010f7f01de40...).
    """
    if len(gid) < 6 or gid[0] != 0x01 or gid[1] != 0x0F:
        return None
    return int.from_bytes(gid[4:6], "little")


def other_bridges(env: dict[str, str], wait: float = DOMAIN_CHECK_WAIT,
                  own_pids: Callable[[], set[int]] | None = None, namespace: str = "/",
                  seen: list[str] | None = None) -> str:
    """Describe what already drives an arm on this ROS domain ('' if nothing does).

    A ``daq_bridge`` node's endpoint on ``/joint_states`` or ``/arm/status`` (publisher, or the
    subscription of a bridge still checking for another), or any ``/joint_states`` publisher, seen
    within ``wait`` seconds (a short-lived rclpy node, same discovery profile as the children).
    Endpoints of the graph's own children (``own_pids``: they start while the check runs) are
    recognised by the process id Fast DDS puts in their GID; with another middleware the graph does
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
        mine = {p & 0xFFFF for p in (own_pids() if own_pids is not None else set())}
        out = []
        for info in infos:
            if bridge_only and info.node_name != "daq_bridge":
                continue
            if endpoint_pid16(bytes(info.endpoint_gid)) in mine:
                continue
            out.append(f"{info.node_namespace.rstrip('/')}/{info.node_name}")
        return out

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
    if not found:
        return ""
    names = ", ".join(f"node {n}" for n in sorted(set(found)))
    where = "" if namespace == "/" else f" in namespace {namespace}"
    return (f"another arm is already running{where} on ROS_DOMAIN_ID={env.get('ROS_DOMAIN_ID', '?')} "
            f"({names}); stop it first or use another ROS_DOMAIN_ID"
            + ("" if namespace == "/" else " or --namespace"))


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
    return (f"bag complete: all {res.expected} samples of the run ({res.move_expected} of the planned "
            "move) have their /arm/reference and /joint_states"), ""


def run_compare(bag: Path, report: Path) -> tuple[Path | None, str]:
    """Write the comparison report with ``arm_supervisor.compare_cli`` if it exists; (report.md, note)."""
    try:
        cli = importlib.import_module(f"{PACKAGE}.compare_cli")
    except ImportError as exc:
        return None, f"comparison not available ({exc}); skipped"
    if not hasattr(cli, "build_parser") or not hasattr(cli, "run_compare"):
        return None, "comparison not available (arm_supervisor.compare_cli lacks run_compare); skipped"
    try:
        args = cli.build_parser().parse_args([str(bag), "--out", str(report)])
        md, text = cli.run_compare(args)
    except Exception as exc:  # a report failure must not hide where the bag is
        return None, f"comparison failed: {exc}"
    return Path(md), str(text)


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``graph``; returns (and exits with) the status."""
    argv = list(sys.argv[1:] if args is None else args)
    if "--ros-args" in argv:  # tolerate `ros2 run` style ROS arguments; they mean nothing here
        argv = argv[:argv.index("--ros-args")]
    move_args: list[str] = []
    if "--" in argv:
        i = argv.index("--")
        argv, move_args = argv[:i], argv[i + 1:]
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
    child_env = dict(env)
    profile = share_file(PACKAGE, "config/fastdds_discovery.xml", env)
    if profile is not None and "FASTRTPS_DEFAULT_PROFILES_FILE" not in env \
            and env.get("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp") == "rmw_fastrtps_cpp":
        child_env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(profile)
    if not (math.isfinite(ns.domain_check_wait) and 0.1 <= ns.domain_check_wait <= 30.0):
        print(f"error: graph: --domain-check-wait: must be in [0.1, 30] s, got {ns.domain_check_wait!r}",
              file=sys.stderr)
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
    code, reason = result.returncode, result.reason
    bag_problem = ""
    bag = out / "bag"
    if (bag / "metadata.yaml").is_file():
        pm.say(f"bag: {bag}")
    elif bag.exists():
        pm.say(f"bag: {bag} (not finalised: repair it with `ros2 bag reindex {bag}`)")
    else:
        pm.say("no bag was written")
    if (out / "summary.json").is_file():
        pm.say(f"summary: {out / 'summary.json'}")
        if (bag / "metadata.yaml").is_file():
            held, bag_problem = check_bag(bag, out / "summary.json")
            pm.say(bag_problem or held)
            if bag_problem and code == 0:
                code, reason = 1, bag_problem.split(" (")[0]
    others_ok = all(not c.failed for c in result.children if c.name != "move")
    move_goal = any(c.name == "move" and c.returncode == EXIT_GOAL for c in result.children)
    if code == 1 and result.returncode == 1 and others_ok and move_goal and not bag_problem:
        code = EXIT_GOAL  # the move completed, outside its goal tolerance: its own status
    recorded_move = result.returncode == 0 or (out / "summary.json").is_file()
    if recorded_move and not ns.no_compare and (bag / "metadata.yaml").is_file():
        md, note = run_compare(bag, out / "report")
        if md is not None:
            for line in note.strip().splitlines():
                pm.say(line)
            pm.say(f"report: {md}")
        else:
            pm.say(note)
    pm.say("done" if code == 0 else f"FAILED ({reason or 'see above'}), exit {code}")
    return _exit(code, args)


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


def _exit(code: int, args: Sequence[str] | None) -> int:
    if args is None:
        sys.exit(code)
    return code


if __name__ == "__main__":
    main()
