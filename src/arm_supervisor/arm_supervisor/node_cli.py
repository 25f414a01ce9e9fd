"""``node``: ``ros2 node list|info`` like ros2cli (``ros2 node ...`` via tools/ros2).

::

    node list [-a] [-c] [--spin-time S]
    node info NODE [--include-hidden] [--spin-time S]

``list`` waits for a settled graph (the rule of :mod:`arm_supervisor.rosgraph_cli`: 2.5 s after
start and unchanged for 1 s, at most ``--spin-time``) and prints the full names sorted; ``info``
prints ros2cli's sections (``  Subscribers:``, ``  Publishers:``, ``  Service Servers:``,
``  Service Clients:``, ``  Action Servers:``, ``  Action Clients:``) with ``    name: type``
lines. An unknown node: ``error: Unable to find node '/x'``, exit 2.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from .rosgraph_cli import (
    EXIT_OK,
    CliError,
    Parser,
    full_name,
    init_node,
    is_hidden,
    run,
    seconds,
    settled,
    shutdown,
    wait_for,
)

INFO_NONUNIQUE_WARNING = (
    'There are {n} nodes in the graph with the exact name "{name}". '
    "You are seeing information about only one of them."
)


def build_parser() -> argparse.ArgumentParser:
    """Build the argument parser of ``node``."""
    p = Parser(prog="ros2 node", description="Various node related sub-commands (armlab's front-end).")
    sub = p.add_subparsers(dest="verb", required=True, parser_class=Parser)
    ls = sub.add_parser("list", help="Output a list of available nodes")
    ls.add_argument("-a", "--all", action="store_true", help="Display all nodes even hidden ones")
    ls.add_argument(
        "-c", "--count-nodes", action="store_true", help="Only display the number of nodes discovered"
    )
    ls.add_argument(
        "--spin-time",
        type=seconds,
        default=5.0,
        help="at most S seconds to wait for a settled graph (default 5)",
    )
    i = sub.add_parser("info", help="Output information about a node")
    i.add_argument("node_name", help="Node name to request information")
    i.add_argument(
        "--include-hidden", action="store_true", help="Display hidden topics, services, and actions"
    )
    i.add_argument("--spin-time", type=seconds, default=5.0, help="at most S seconds to wait for the node")
    return p


def _names(node: Any, hidden: bool) -> list[str]:
    me = node.get_fully_qualified_name()
    return sorted(
        full_name(n, ns)
        for n, ns in node.get_node_names_and_namespaces()
        if full_name(n, ns) != me and n and (hidden or not n.startswith("_"))
    )


def cmd_list(args: argparse.Namespace) -> int:
    """``node list``."""
    rclpy, node = init_node("node")
    try:
        names = settled(node, lambda: tuple(_names(node, True)), args.spin_time)
    finally:
        shutdown(rclpy, node)
    shown = [n for n in names if args.all or not n.rsplit("/", 1)[-1].startswith("_")]
    if args.count_nodes:
        print(len(shown))
        return EXIT_OK
    if len(set(shown)) < len(shown):
        print(
            "WARNING: Be aware that there are nodes in the graph that share an exact name, which can have "
            "unintended side effects.",
            file=sys.stderr,
        )
    for n in shown:
        print(n)
    return EXIT_OK


def _section(title: str, items: list[tuple[str, list[str]]], hidden: bool) -> None:
    print(f"  {title}:")
    # print(*[], sep='\n') in ros2cli prints an empty line for an empty section
    print(*["    " + n + ": " + ", ".join(t) for n, t in items if hidden or not is_hidden(n)], sep="\n")


def cmd_info(args: argparse.Namespace) -> int:
    """``node info``."""
    from rclpy.action.graph import (
        get_action_client_names_and_types_by_node,
        get_action_server_names_and_types_by_node,
    )

    name = args.node_name
    if not name.startswith("/"):
        name = "/" + name
    ns, base = name.rsplit("/", 1)
    ns = ns or "/"
    rclpy, node = init_node("node")
    try:
        if not wait_for(lambda: name in _names(node, True), args.spin_time):
            raise CliError(f"Unable to find node '{args.node_name}'")
        settled(
            node,
            lambda: (
                tuple(sorted(map(str, node.get_publisher_names_and_types_by_node(base, ns)))),
                tuple(sorted(map(str, node.get_subscriber_names_and_types_by_node(base, ns)))),
                tuple(sorted(map(str, node.get_service_names_and_types_by_node(base, ns)))),
            ),
            args.spin_time,
            need_others=False,
        )
        count = _names(node, True).count(name)
        if count > 1:
            print(INFO_NONUNIQUE_WARNING.format(n=count, name=name), file=sys.stderr)
        h = args.include_hidden
        print(name)
        _section("Subscribers", node.get_subscriber_names_and_types_by_node(base, ns), h)
        _section("Publishers", node.get_publisher_names_and_types_by_node(base, ns), h)
        _section("Service Servers", node.get_service_names_and_types_by_node(base, ns), h)
        _section("Service Clients", node.get_client_names_and_types_by_node(base, ns), h)
        _section("Action Servers", get_action_server_names_and_types_by_node(node, base, ns), h)
        _section("Action Clients", get_action_client_names_and_types_by_node(node, base, ns), h)
    finally:
        shutdown(rclpy, node)
    return EXIT_OK


HANDLERS = {"list": cmd_list, "info": cmd_info}


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``node`` executable."""
    args = build_parser().parse_args(sys.argv[1:] if argv is None else argv)
    return run(HANDLERS[args.verb], args)


if __name__ == "__main__":
    sys.exit(main())
