"""The ``graph`` command's plan, without ROS: its options, every node's parameters, the process list.

``graph`` (:mod:`arm_supervisor.graph_cli`, whose docstring is the command's manual) and
``launch/move.launch.py`` both start :data:`NODES` with :func:`node_parameters`; :func:`build_specs`
turns the options into the :class:`arm_supervisor.procman.ProcessSpec` list (each node with its
``config/<node>.yaml`` and a generated parameter file, :func:`arm_supervisor.paramfile.params_yaml`)
after :func:`check_move` has refused a move that ``move`` would refuse. :func:`find_executable` and
:func:`share_file` find the installed executables and files as ``ros2 run`` does.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import importlib.util
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from arm_description.yamlload import safe_yaml

from .namespaces import NamespaceError, child_ros_args, namespaced_params_yaml, out_dir_name, rekeyed_params
from .procman import ProcessSpec

PACKAGE = "arm_supervisor"
PLANTS = ("physics", "table2")
TIMINGS = ("lockstep", "realtime")
FEEDFORWARDS = ("none", "fem", "dbm")
DBM_MODELS = ("linear", "sdp")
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
#: lockstep: every node runs on /clock (``use_sim_time``), the bridge included (it publishes /clock,
#: the simulated time of the sample it steps, and reads it back like every other node: its clock then
#: says the time of the arm it simulates). The recorder's log times come from it, move's and the live
#: view's times too. A node woken by /clock as well falls behind a lockstep run on a loaded machine
#: (the FEM node once by 31 references): ``move`` waits for the model nodes' last answers before it
#: leaves and the graph stops them (MoveRun.wait_models), and the bag check wants every model output.
SIM_TIME_NODES = ("recorder", "description_publisher", "daq_bridge", "fem_feedforward", "dbm_feedforward",
                  "move", "foxglove_bridge")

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
    ap.add_argument("--no-figures", action="store_true",
                    help="the comparison report without its figures (metrics.json, report.md; faster)")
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
    if ns.timing == "lockstep":  # every node on /clock (the bridge publishes it)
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
            doc = safe_yaml(cfg_file.read_text(encoding="utf-8")) or {}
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
            doc = safe_yaml(cfg.read_text(encoding="utf-8")) or {}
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
