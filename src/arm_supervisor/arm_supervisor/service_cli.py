"""``service``: ``ros2 service list|type|call`` like ros2cli (``ros2 service ...`` via tools/ros2).

::

    service list [-t] [-c] [--include-hidden-services] [--spin-time S]
    service type SERVICE
    service call SERVICE TYPE [VALUES] [--stdin] [-r HZ] [--timeout S]

``call`` fills the request from VALUES (YAML, ``yaml.safe_load``; unknown fields, wrong types and
NaN are refused with the field named) and prints what ros2cli prints::

    requester: making request: std_srvs.srv.Trigger_Request()

    response:
    std_srvs.srv.Trigger_Response(success=True, message='e-stop latched')

so ``ros2 service call /arm/estop std_srvs/srv/Trigger`` e-stops the arm from a shell.
``--timeout`` (an armlab extension; ros2cli waits forever) bounds the wait for the server and
the response. Exit status: 0 success; 2 bad input, unknown service or timeout.
"""

from __future__ import annotations

import argparse
import sys
import time
from typing import Any

from .msgtext import fill as msgfill
from .rosgraph_cli import (
    EXIT_OK,
    CliError,
    Parser,
    absolute,
    init_node,
    interface_class,
    is_hidden,
    positive,
    run,
    seconds,
    settled,
    shutdown,
    wait_for,
)


def build_parser() -> argparse.ArgumentParser:
    """Build the argument parser of ``service``."""
    p = Parser(prog="ros2 service", description="Various service related sub-commands (armlab's front-end).")
    sub = p.add_subparsers(dest="verb", required=True, parser_class=Parser)
    ls = sub.add_parser("list", help="Output a list of available services")
    ls.add_argument("-t", "--show-types", action="store_true", help="Additionally show the service type")
    ls.add_argument(
        "-c", "--count-services", action="store_true", help="Only display the number of services discovered"
    )
    ls.add_argument("--include-hidden-services", action="store_true", help="Consider hidden services as well")
    ls.add_argument(
        "--spin-time",
        type=seconds,
        default=5.0,
        help="at most S seconds to wait for a settled graph (default 5)",
    )
    ty = sub.add_parser("type", help="Output a service's type")
    ty.add_argument("service")
    ty.add_argument(
        "--spin-time", type=seconds, default=5.0, help="at most S seconds to wait for the service"
    )
    c = sub.add_parser("call", help="Call a service")
    c.add_argument("service", help="Name of the ROS service to call to (e.g. '/arm/estop')")
    c.add_argument("type", help="Type of the ROS service (e.g. 'std_srvs/srv/Trigger')")
    g = c.add_mutually_exclusive_group()
    g.add_argument(
        "values", nargs="?", default="{}", help="Values to fill the service request with in YAML format"
    )
    g.add_argument("--stdin", action="store_true", help="Read values from standard input")
    c.add_argument(
        "-r",
        "--rate",
        metavar="N",
        type=lambda t: positive(t, 1000.0),
        default=None,
        help="Repeat the call at a specific rate in Hz",
    )
    c.add_argument(
        "--timeout",
        type=seconds,
        default=None,
        metavar="S",
        help="give up after S seconds without the service or its response (default: wait)",
    )
    return p


def _services(node: Any, hidden: bool) -> list[tuple[str, list[str]]]:
    return [(n, list(t)) for n, t in sorted(node.get_service_names_and_types()) if hidden or not is_hidden(n)]


def cmd_list(args: argparse.Namespace) -> int:
    """``service list``."""
    rclpy, node = init_node("service")
    try:
        found = settled(node, lambda: tuple((n, tuple(t)) for n, t in _services(node, True)), args.spin_time)
    finally:
        shutdown(rclpy, node)
    shown = [(n, t) for n, t in found if args.include_hidden_services or not is_hidden(n)]
    if args.count_services:
        print(len(shown))
        return EXIT_OK
    for name, types in shown:
        print(f"{name} [{', '.join(types)}]" if args.show_types else name)
    return EXIT_OK


def cmd_type(args: argparse.Namespace) -> int:
    """``service type``."""
    name = absolute(args.service)
    rclpy, node = init_node("service")
    try:
        found: dict[str, list[str]] = {}
        wait_for(
            lambda: bool(found.update({n: t for n, t in _services(node, True) if n == name}) or found),
            args.spin_time,
        )
    finally:
        shutdown(rclpy, node)
    if name not in found:
        raise CliError(f"Unknown service '{args.service}'")
    for t in found[name]:
        print(t)
    return EXIT_OK


def cmd_call(args: argparse.Namespace) -> int:
    """``service call``: ros2cli's requester loop and output."""
    srv = interface_class(args.type, "srv")
    text = sys.stdin.read() if args.stdin else args.values
    request = srv.Request()
    try:
        values = msgfill.parse_yaml_values(text)
        msgfill.set_message_fields(request, values)
    except msgfill.MessageValueError as exc:
        raise CliError(f"Failed to populate field: {exc}") from None
    name = absolute(args.service)
    rclpy, node = init_node("service_requester")
    try:
        cli = node.create_client(srv, name)
        if not cli.service_is_ready():
            print("waiting for service to become available...", flush=True)
            if not cli.wait_for_service(timeout_sec=args.timeout):
                raise CliError(
                    f"service {name} ({args.type}) did not become available within {args.timeout} s"
                )
        period = 1.0 / args.rate if args.rate else None
        while True:
            print(f"requester: making request: {request!r}\n", flush=True)
            last = time.monotonic()
            future = cli.call_async(request)
            rclpy.spin_until_future_complete(node, future, timeout_sec=args.timeout)
            if not future.done():
                cli.remove_pending_request(future)
                raise CliError(f"no response from {name} within {args.timeout} s")
            if future.result() is None:
                raise CliError(f"Exception while calling service: {future.exception()!r}")
            print(f"response:\n{future.result()!r}\n", flush=True)
            if period is None:
                break
            time.sleep(max(0.0, last + period - time.monotonic()))
    finally:
        shutdown(rclpy, node)
    return EXIT_OK


HANDLERS = {"list": cmd_list, "type": cmd_type, "call": cmd_call}


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``service`` executable."""
    args = build_parser().parse_args(sys.argv[1:] if argv is None else argv)
    return run(HANDLERS[args.verb], args)


if __name__ == "__main__":
    sys.exit(main())
