"""A graph under a ROS namespace (``graph --namespace arm1``): its children's ROS arguments, without ROS.

Every armlab topic and service name is relative (:mod:`arm_description.interfaces`), so a node
started with ``--ros-args -r __ns:=/arm1`` publishes ``/arm1/joint_states``, serves
``/arm1/arm/activate`` and so on; two arms then share one ROS domain. Two names are global by
convention: ``/diagnostics`` (the aggregator's; the bridge's status name says which arm) and
``/clock``. Two lockstep simulations must not share a clock, so in a namespace every child also
gets ``-r /clock:=/NS/clock``: the bridge publishes ``/NS/clock`` and every ``/clock`` reader
(rclpy's TimeSource subscribes through the node, so rcl applies the remap to it) reads that one.

The nodes' parameter files are keyed by node name (``move:``), which rcl matches against the node's
fully qualified name ``/move`` only; under a namespace the graph writes them keyed
``/arm1/move`` instead (:func:`rekeyed_params`). In the default namespace ``/`` nothing changes:
no extra arguments, the same files, the same names as always.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import yaml

from arm_description.interfaces import InterfaceNameError, clock_topic, normalize_namespace
from arm_description.yamlload import safe_yaml

from .paramfile import params_yaml

#: the default namespace
DEFAULT = "/"


class NamespaceError(ValueError):
    """A ``--namespace`` that is not a ROS namespace; the message names the value."""


def check_namespace(text: str | None) -> str:
    """Return the absolute namespace of ``--namespace`` (``arm1`` -> ``/arm1``; None -> ``/``)."""
    if text is None:
        return DEFAULT
    try:
        return normalize_namespace(text)
    except InterfaceNameError as exc:
        raise NamespaceError(f"--namespace {text!r}: {exc}") from None


def child_ros_args(namespace: str) -> list[str]:
    """ROS arguments (after ``--ros-args``) that put a child into ``namespace``, its /clock with it."""
    ns = normalize_namespace(namespace)
    if ns == DEFAULT:
        return []
    return ["-r", f"__ns:={ns}", "-r", f"/clock:={clock_topic(ns)}"]


def node_key(node: str, namespace: str) -> str:
    """Return the parameter-file key of ``node`` in ``namespace``: ``move``, or ``/arm1/move``."""
    ns = normalize_namespace(namespace)
    return node if ns == DEFAULT else f"{ns}/{node}"


def namespaced_params_yaml(node: str, params: dict[str, Any], namespace: str) -> str:
    """:func:`arm_supervisor.paramfile.params_yaml` for ``node`` in ``namespace`` (key :func:`node_key`)."""
    return params_yaml(node_key(node, namespace), params)


def rekeyed_params(path: Path, node: str, namespace: str) -> str:
    """Return the parameters of ``node`` in the parameter file ``path`` as a file keyed for ``namespace``.

    ``path`` holds ``node: {ros__parameters: {...}}`` (a package's ``config/<node>.yaml``). Raises
    :class:`NamespaceError` naming the file when it cannot be read or has no section for ``node``.
    """
    try:
        doc = safe_yaml(path.read_text(encoding="utf-8")) or {}
    except (OSError, yaml.YAMLError) as exc:
        raise NamespaceError(f"{path}: cannot read the parameters of {node}: {exc}") from None
    section = doc.get(node) if isinstance(doc, dict) else None
    params = section.get("ros__parameters") if isinstance(section, dict) else None
    if not isinstance(params, dict):
        raise NamespaceError(f"{path}: no '{node}: ros__parameters:' section")
    return namespaced_params_yaml(node, params, namespace)


def out_dir_name(stamp: str, namespace: str) -> str:
    """Return the default output folder's name: the UTC stamp, with the namespace (``_arm1``) if any."""
    ns = normalize_namespace(namespace)
    return stamp if ns == DEFAULT else f"{stamp}_{ns[1:].replace('/', '_')}"


def namespace_in_ros_args(argv: Sequence[str], node: str) -> str:
    """Return the namespace a ``__ns`` remap in ``argv`` gives ``node``, as rcl does (``/`` without).

    The remaps rcl reads: ``-r``/``--remap __ns:=/NS`` (or ``NODE:__ns:=``) inside ``--ros-args``
    sections, and the deprecated bare ``__ns:=/NS`` outside them; the first that applies wins.
    Used before the node exists (a default output folder named after the namespace); the node
    itself takes rcl's answer (test_namespaces.py compares the two).
    """
    rules: list[str] = []
    in_ros, it = False, iter(argv)
    for arg in it:
        if arg == "--ros-args":
            in_ros = True
        elif arg == "--":
            in_ros = False
        elif in_ros and arg in ("-r", "--remap"):
            rules.append(next(it, ""))
        elif not in_ros and ":=" in arg:
            rules.append(arg)
    for rule in rules:
        lhs, _, rhs = rule.partition(":=")
        if lhs in ("__ns", f"{node}:__ns"):
            try:
                return normalize_namespace(rhs)
            except InterfaceNameError:
                return DEFAULT  # rcl refuses the remap itself, with its own message
    return DEFAULT


def other_arms(nodes: Iterable[tuple[str, str]], namespace: str, bridge: str = "daq_bridge") -> list[str]:
    """Namespaces of the bridges in ``nodes`` ((name, namespace) pairs) other than ``namespace``'s."""
    ns = normalize_namespace(namespace)
    return sorted({(n_ns or "/") for name, n_ns in nodes if name == bridge and (n_ns or "/") != ns})
