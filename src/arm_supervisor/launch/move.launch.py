"""The whole graph of the move on a full ROS 2 install: ``ros2 launch arm_supervisor move.launch.py``.

The same nodes and the same parameters as ``ros2 run arm_supervisor graph`` (the process manager
used where launch is not available): both come from :data:`arm_supervisor.graph.NODES` and
:func:`arm_supervisor.graph.node_parameters`, each node with ``config/<node>.yaml`` of this package
under them; the launch arguments' defaults are ``graph``'s option defaults (a test compares them),
the discovery profile is the graph's (``config/fastdds_discovery.xml`` unless
``FASTRTPS_DEFAULT_PROFILES_FILE`` is set), and when ``move`` exits the launch shuts down (the
recorder finalises its bag on SIGINT).

Arguments: ``plant:=physics|table2``, ``feedforward:=none|fem|dbm``, ``timing:=lockstep|realtime``,
``out:=DIR`` (the bag is DIR/bag; default: a new ``runs/<UTC timestamp>/``, as ``graph``),
``models_file:=FILE`` (DBM models; default: ``graph``'s choice for the plant), ``rig:=...``,
``rig_seed:=N``, ``namespace:=NS`` (every node under ``/NS``, its clock ``/NS/clock``, as
``graph --namespace``: :mod:`arm_supervisor.namespaces`). The comparison report is written afterwards with
``ros2 run arm_supervisor compare DIR/bag``.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import (
    DeclareLaunchArgument,
    EmitEvent,
    OpaqueFunction,
    RegisterEventHandler,
    SetEnvironmentVariable,
)
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from arm_description.interfaces import clock_topic
from arm_supervisor import graph
from arm_supervisor.namespaces import check_namespace, rekeyed_params

#: launch argument -> graph option (the defaults are the graph's own)
ARGUMENTS = {"plant": "plant", "feedforward": "feedforward", "timing": "timing", "out": "out",
             "models_file": "models", "rig": "rig", "rig_seed": "rig_seed", "namespace": "namespace"}


def _config(node: str) -> str:
    return os.path.join(get_package_share_directory("arm_supervisor"), "config", f"{node}.yaml")


def _nodes(context: Any) -> list[Any]:
    """Return the graph's nodes with the graph's parameters for the given arguments."""
    argv = []
    for arg, option in ARGUMENTS.items():
        value = LaunchConfiguration(arg).perform(context)
        if value:
            argv += [f"--{option.replace('_', '-')}", value]
    ns = graph.argument_parser().parse_args(argv)
    ns.namespace = check_namespace(ns.namespace)
    out = Path(ns.out) if ns.out else graph.default_out_dir(namespace=ns.namespace)
    chosen = graph.node_parameters(ns, out, dict(os.environ))
    # graph looks for another bridge itself and lets its bridge check only briefly; launched, the
    # bridge does the whole check (its default discovery_wait)
    chosen["params"]["daq_bridge"].pop("discovery_wait", None)
    out.mkdir(parents=True, exist_ok=True)
    if chosen["rig"] is not None:  # the concrete rig, as graph writes it
        (out / "rig.yaml").write_text(chosen["rig"].to_yaml(), encoding="utf-8")
    configs = {name: _config(name) for name in graph.NODES}
    if ns.namespace != "/":  # config/<node>.yaml is keyed `node:`, which /NS/node does not match
        (out / "params").mkdir(parents=True, exist_ok=True)
        for name, path in configs.items():
            copy = out / "params" / f"{name}.config.yaml"
            copy.write_text(rekeyed_params(Path(path), name, ns.namespace), encoding="utf-8")
            configs[name] = str(copy)
    remap = [("/clock", clock_topic(ns.namespace))] if ns.namespace != "/" else []
    nodes = {name: Node(package=pkg, executable=exe, name=name, output="screen",
                        namespace=ns.namespace.lstrip("/"), remappings=remap,
                        parameters=[configs[name], chosen["params"].get(name, {})])
             for name, (pkg, exe) in graph.NODES.items()}
    return [*nodes.values(), RegisterEventHandler(OnProcessExit(
        target_action=nodes["move"], on_exit=[EmitEvent(event=Shutdown(reason="move finished"))]))]


def generate_launch_description() -> LaunchDescription:
    """Declare the graph's options as launch arguments, then start its nodes."""
    defaults = graph.argument_parser()
    profile = os.path.join(get_package_share_directory("arm_supervisor"), "config", "fastdds_discovery.xml")
    actions: list[Any] = []
    if "FASTRTPS_DEFAULT_PROFILES_FILE" not in os.environ:
        actions.append(SetEnvironmentVariable("FASTRTPS_DEFAULT_PROFILES_FILE", profile))
    for arg, option in ARGUMENTS.items():
        default = defaults.get_default(option)
        actions.append(DeclareLaunchArgument(arg, default_value="" if default is None else str(default),
                                             description=f"graph --{option.replace('_', '-')}"))
    return LaunchDescription([*actions, OpaqueFunction(function=_nodes)])
