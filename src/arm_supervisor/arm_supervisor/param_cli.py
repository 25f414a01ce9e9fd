"""``param``: ``ros2 param list|get|set`` like ros2cli, through the node's rcl_interfaces services.

::

    param list [NODE] [--filter REGEX] [--param-prefixes P ...] [--param-type] [--include-hidden-nodes]
    param get NODE NAME [--hide-type] [--timeout S]
    param set NODE NAME VALUE [--timeout S]

Output as ros2cli prints it: ``list`` gives ``/node:`` then ``  name`` lines (``  name (type:
integer)`` with ``--param-type``); ``get`` gives ``Integer value is: 25``, ``Double value is: 0.5``,
``String value is: ...``, ``Boolean value is: True``, ``... values are: [...]``; ``set`` parses
VALUE as YAML like rclpy's ``get_parameter_value`` and prints ``Set parameter successful`` or
``Setting parameter failed: <reason>`` (stderr, exit 1). A node that is not in the graph or
does not answer: ``error: Node not found`` / ``Wait for service timed out ...``, exit 2.
"""

from __future__ import annotations

import argparse
import re
import sys
from typing import Any

from .rosgraph_cli import (
    EXIT_FAIL,
    EXIT_OK,
    CliError,
    Parser,
    absolute,
    full_name,
    init_node,
    run,
    seconds,
    settled,
    shutdown,
    wait_for,
)

SERVICE_TIMEOUT = 5.0  # s, as ros2param's wait_for_services


def build_parser() -> argparse.ArgumentParser:
    """Build the argument parser of ``param``."""
    p = Parser(prog="ros2 param", description="Various param related sub-commands (armlab's front-end).")
    sub = p.add_subparsers(dest="verb", required=True, parser_class=Parser)
    ls = sub.add_parser("list", help="Output a list of available parameters")
    ls.add_argument("node_name", nargs="?", help="Name of the ROS node")
    ls.add_argument("--filter", default=None, help="Only parameters matching the regex are shown")
    ls.add_argument("--include-hidden-nodes", action="store_true", help="Consider hidden nodes as well")
    ls.add_argument(
        "--param-prefixes", nargs="+", default=[], help="Only list parameters with these prefixes"
    )
    ls.add_argument("--param-type", action="store_true", help="Print parameter types with parameter names")
    ls.add_argument("--spin-time", type=seconds, default=5.0, help="at most S seconds to wait for the graph")
    g = sub.add_parser("get", help="Get parameter")
    g.add_argument("node_name", help="Name of the ROS node")
    g.add_argument("parameter_name", help="Name of the parameter")
    g.add_argument("--hide-type", action="store_true", help="Hide the type information")
    g.add_argument("--include-hidden-nodes", action="store_true")
    g.add_argument(
        "--timeout", type=seconds, default=5.0, help="Wait for S seconds until the node is available"
    )
    s = sub.add_parser("set", help="Set parameter")
    s.add_argument("node_name", help="Name of the ROS node")
    s.add_argument("parameter_name", help="Name of the parameter")
    s.add_argument("value", help="Value of the parameter (YAML: 25, 0.5, true, '[1, 2]', text)")
    s.add_argument("--include-hidden-nodes", action="store_true")
    s.add_argument(
        "--timeout", type=seconds, default=5.0, help="Wait for S seconds until the node is available"
    )
    return p


TYPE_NAMES = {
    1: "boolean",
    2: "integer",
    3: "double",
    4: "string",
    5: "byte array",
    6: "boolean array",
    7: "integer array",
    8: "double array",
    9: "string array",
    0: "not set",
}


def value_text(pvalue: Any) -> tuple[str, Any]:
    """ros2cli get's (label, value) for an rcl_interfaces/ParameterValue."""
    t = pvalue.type
    table = {
        1: ("Boolean value is:", lambda: pvalue.bool_value),
        2: ("Integer value is:", lambda: pvalue.integer_value),
        3: ("Double value is:", lambda: pvalue.double_value),
        4: ("String value is:", lambda: pvalue.string_value),
        5: ("Byte values are:", lambda: pvalue.byte_array_value),
        6: ("Boolean values are:", lambda: pvalue.bool_array_value),
        7: ("Integer values are:", lambda: pvalue.integer_array_value.tolist()),
        8: ("Double values are:", lambda: pvalue.double_array_value.tolist()),
        9: ("String values are:", lambda: pvalue.string_array_value),
        0: ("Parameter not set.", lambda: None),
    }
    if t not in table:
        raise CliError(f"Unknown parameter type '{t}'")
    label, get = table[t]
    return label, get()


def _nodes(node: Any, hidden: bool) -> list[str]:
    return sorted(
        full_name(n, ns)
        for n, ns in node.get_node_names_and_namespaces()
        if n and (hidden or not n.startswith("_"))
    )


def _client(node: Any, target: str) -> Any:
    from rclpy.parameter_client import AsyncParameterClient

    client = AsyncParameterClient(node, target)
    if not client.wait_for_services(timeout_sec=SERVICE_TIMEOUT):
        raise CliError(f"Wait for service timed out waiting for parameter services for node {target}")
    return client


def _call(rclpy: Any, node: Any, future: Any, target: str) -> Any:
    rclpy.spin_until_future_complete(node, future, timeout_sec=SERVICE_TIMEOUT)
    if not future.done() or future.result() is None:
        raise CliError(
            f"Exception while calling service of node {target}: "
            f"{future.exception() if future.done() else 'no answer in 5 s'}"
        )
    return future.result()


def _require_node(node: Any, name: str, hidden: bool, timeout: float) -> None:
    if not wait_for(lambda: name in _nodes(node, hidden), timeout):
        raise CliError(f"Node not found: {name}")


def cmd_list(args: argparse.Namespace) -> int:
    """``param list``."""
    regex = None
    if args.filter is not None:
        try:
            regex = re.compile(args.filter)
        except re.error as exc:
            raise CliError(f"--filter {args.filter!r}: not a regular expression ({exc})") from None
    rclpy, node = init_node("param")
    try:
        target = absolute(args.node_name) if args.node_name else None
        if target:
            _require_node(node, target, args.include_hidden_nodes, args.spin_time)
            names = [target]
        else:
            names = list(
                settled(node, lambda: tuple(_nodes(node, args.include_hidden_nodes)), args.spin_time)
            )
        for name in names:
            try:
                client = _client(node, name)
            except CliError:
                print(f"Wait for service timed out waiting for parameter services for node {name}")
                continue
            result = _call(rclpy, node, client.list_parameters(prefixes=args.param_prefixes), name)
            found = sorted(result.result.names)
            if regex is not None:
                found = [n for n in found if regex.match(n)]
            if not target and found:
                print(f"{name}:")
            types = {}
            if args.param_type and found:
                desc = _call(rclpy, node, client.describe_parameters(found), name)
                types = {d.name: TYPE_NAMES.get(d.type, str(d.type)) for d in desc.descriptors}
            for n in found:
                print(f"  {n} (type: {types[n]})" if args.param_type else f"  {n}")
    finally:
        shutdown(rclpy, node)
    return EXIT_OK


def cmd_get(args: argparse.Namespace) -> int:
    """``param get``."""
    target = absolute(args.node_name)
    rclpy, node = init_node("param")
    try:
        _require_node(node, target, args.include_hidden_nodes, args.timeout)
        client = _client(node, target)
        resp = _call(rclpy, node, client.get_parameters([args.parameter_name]), target)
    finally:
        shutdown(rclpy, node)
    if not resp.values:
        raise CliError("Parameter not set")
    label, value = value_text(resp.values[0])
    if args.hide_type:
        print(value)
    else:
        print(label, value) if value is not None else print(label)
    return EXIT_OK


def cmd_set(args: argparse.Namespace) -> int:
    """``param set``."""
    from rcl_interfaces.msg import Parameter
    from rclpy.parameter import get_parameter_value

    target = absolute(args.node_name)
    param = Parameter()
    param.name = args.parameter_name
    try:
        param.value = get_parameter_value(string_value=args.value)
    except Exception as exc:  # a YAML list of mixed types, ...
        raise CliError(f"value {args.value!r} of parameter {args.parameter_name!r}: {exc}") from None
    rclpy, node = init_node("param")
    try:
        _require_node(node, target, args.include_hidden_nodes, args.timeout)
        client = _client(node, target)
        resp = _call(rclpy, node, client.set_parameters([param]), target)
    finally:
        shutdown(rclpy, node)
    result = resp.results[0]
    if result.successful:
        print("Set parameter successful" + (f": {result.reason}" if result.reason else ""))
        return EXIT_OK
    print("Setting parameter failed" + (f": {result.reason}" if result.reason else ""), file=sys.stderr)
    return EXIT_FAIL


HANDLERS = {"list": cmd_list, "get": cmd_get, "set": cmd_set}


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``param`` executable."""
    args = build_parser().parse_args(sys.argv[1:] if argv is None else argv)
    return run(HANDLERS[args.verb], args)


if __name__ == "__main__":
    sys.exit(main())
