"""The options of ``topic`` (ros2cli's, jazzy): its argparse parser and the QoS profiles they ask for.

Part of the ``topic`` command (:mod:`arm_supervisor.topic_cli`): the ``--qos-*`` choices are the
policy names of :mod:`arm_supervisor.bag.qos` (ros2cli's short keys); :func:`qos_from_args` and
:func:`choose_qos` turn them into an rclpy ``QoSProfile`` (rclpy is imported only there).
"""

from __future__ import annotations

import argparse
from typing import Any

from .bag.qos import DURABILITY, HISTORY, RELIABILITY
from .msgtext import layout as msglayout
from .rosgraph_cli import Parser, int_in, positive, seconds

TRUNCATE = msglayout.DEFAULT_TRUNCATE
MAX_DEPTH = 10000  # --qos-depth (the middleware may reserve memory for every slot)
MAX_RATE = 10000.0  # Hz, pub -r
QOS_PROFILES = (
    "unknown",
    "default",
    "system_default",
    "sensor_data",
    "services_default",
    "parameters",
    "parameter_events",
    "action_status_default",
    "best_available",
)


def _add_qos(p: argparse.ArgumentParser, what: str, default: str) -> None:
    p.add_argument(
        "--qos-profile",
        choices=QOS_PROFILES,
        default=default,
        help=f"Quality of service preset profile to {what} with (default: {default})",
    )
    p.add_argument(
        "--qos-depth",
        metavar="N",
        type=int_in(1, MAX_DEPTH),
        default=None,
        help=f"Queue size setting to {what} with (overrides depth value of --qos-profile option)",
    )
    p.add_argument(
        "--qos-history",
        choices=HISTORY,
        default=None,
        help="History of samples setting (overrides history value of --qos-profile option)",
    )
    p.add_argument(
        "--qos-reliability",
        choices=RELIABILITY,
        default=None,
        help="reliability (overrides --qos-profile; default: compatible with running endpoints)",
    )
    p.add_argument(
        "--qos-durability",
        choices=DURABILITY,
        default=None,
        help="durability (overrides --qos-profile; default: compatible with running endpoints)",
    )


def build_parser() -> argparse.ArgumentParser:
    """Build the argument parser of ``topic``."""
    p = Parser(prog="ros2 topic", description="Various topic related sub-commands (armlab's front-end).")
    sub = p.add_subparsers(dest="verb", required=True, parser_class=Parser)
    ls = sub.add_parser("list", help="Output a list of available topics")
    ls.add_argument("-t", "--show-types", action="store_true", help="Additionally show the topic type")
    ls.add_argument(
        "-c", "--count-topics", action="store_true", help="Only display the number of topics discovered"
    )
    ls.add_argument(
        "--spin-time",
        type=seconds,
        default=5.0,
        help="at most S seconds to wait for a settled graph (default 5)",
    )
    ls.add_argument("--include-hidden-topics", action="store_true", help="Consider hidden topics as well")

    e = sub.add_parser("echo", help="Output messages from a topic")
    e.add_argument("topic")
    e.add_argument("type", nargs="?", default=None, help="pkg/msg/Name (default: from the graph)")
    _add_qos(e, "subscribe", "sensor_data")
    e.add_argument("--csv", action="store_true", help="Output all recursive fields separated by commas")
    e.add_argument("--field", default=None, help="Echo a selected field of a message (a.b.c)")
    e.add_argument("--full-length", "-f", action="store_true", help="do not truncate long arrays/strings")
    e.add_argument(
        "--truncate-length",
        "-l",
        type=int_in(0, None),
        default=TRUNCATE,
        help=f"The length to truncate arrays, bytes, and string to (default: {TRUNCATE})",
    )
    e.add_argument("--no-arr", action="store_true", help="Don't print array fields of messages")
    e.add_argument("--no-str", action="store_true", help="Don't print string fields of messages")
    e.add_argument("--flow-style", action="store_true", help="Print collections in the flow style")
    e.add_argument("--no-lost-messages", action="store_true", help="Don't report when a message is lost")
    e.add_argument("--raw", action="store_true", help="Echo the raw binary representation")
    e.add_argument(
        "--filter",
        dest="filter_expr",
        default=None,
        metavar="EXPR",
        help="Python expression of m (the message) selecting the messages printed "
        "(attribute access, indexing, comparisons, arithmetic, len/abs/min/max ...)",
    )
    e.add_argument("--once", action="store_true", help="Print the first message received and then exit")
    e.add_argument(
        "--count", type=int_in(1, None), default=None, metavar="N", help="print N messages and exit"
    )
    e.add_argument(
        "--timeout",
        type=seconds,
        default=None,
        metavar="S",
        help="give up when nothing arrived (or the type is unknown) after S seconds",
    )
    e.add_argument(
        "--include-message-info", "-i", action="store_true", help="Shows the associated message info"
    )

    hz = sub.add_parser("hz", help="Print the average publishing rate to screen")
    hz.add_argument("topic")
    hz.add_argument(
        "--window",
        "-w",
        dest="window_size",
        type=int_in(1, 10**7),
        default=10000,
        metavar="WINDOW",
        help="window size, in # of messages, for calculating rate (default: 10000)",
    )
    hz.add_argument(
        "--filter",
        dest="filter_expr",
        default=None,
        metavar="EXPR",
        help="only measure messages matching the expression of m",
    )
    hz.add_argument("--wall-time", dest="use_wtime", action="store_true", help="use wall time")

    info = sub.add_parser("info", help="Print information about a topic")
    info.add_argument("topic")
    info.add_argument(
        "--verbose",
        "-v",
        action="store_true",
        help="node name, namespace, type, type hash, GID and QoS of every endpoint",
    )
    info.add_argument(
        "--spin-time", type=seconds, default=5.0, help="at most S seconds to wait for the topic"
    )

    ty = sub.add_parser("type", help="Print a topic's type")
    ty.add_argument("topic")
    ty.add_argument("--spin-time", type=seconds, default=5.0, help="at most S seconds to wait for the topic")

    pub = sub.add_parser("pub", help="Publish a message to a topic")
    pub.add_argument("topic")
    pub.add_argument("type", help="Type of the ROS message (e.g. 'std_msgs/msg/String')")
    g = pub.add_mutually_exclusive_group()
    g.add_argument("values", nargs="?", default="{}", help="Values to fill the message with in YAML format")
    g.add_argument("--stdin", action="store_true", help="Read values from standard input")
    pub.add_argument(
        "-r",
        "--rate",
        metavar="N",
        type=lambda t: positive(t, MAX_RATE),
        default=1.0,
        help="Publishing rate in Hz (default: 1)",
    )
    pub.add_argument(
        "-p",
        "--print",
        metavar="N",
        type=int_in(0, None),
        default=1,
        help="Only print every N-th published message (default: 1)",
    )
    g2 = pub.add_mutually_exclusive_group()
    g2.add_argument("-1", "--once", action="store_true", help="Publish one message and exit")
    g2.add_argument(
        "-t", "--times", type=int_in(0, None), default=0, help="Publish this number of times and then exit"
    )
    pub.add_argument(
        "-w",
        "--wait-matching-subscriptions",
        type=int_in(0, 1000),
        default=None,
        help="Wait for N matching subscriptions (default 1 with --once/--times, else 0)",
    )
    pub.add_argument(
        "--max-wait-time-secs",
        type=lambda t: positive(t, 86400),
        default=None,
        help="Give up waiting for subscriptions after S seconds",
    )
    pub.add_argument(
        "--keep-alive",
        metavar="N",
        type=seconds,
        default=0.1,
        help="Keep publishing node alive for N seconds after the last msg (default: 0.1)",
    )
    pub.add_argument("-n", "--node-name", default=None, help="Name of the created publishing node")
    _add_qos(pub, "publish", "default")
    return p


def qos_from_args(args: argparse.Namespace) -> Any:
    """ros2cli's ``qos_profile_from_short_keys``: the preset with the given overrides."""
    from rclpy.qos import QoSDurabilityPolicy, QoSHistoryPolicy, QoSPresetProfiles, QoSReliabilityPolicy

    prof = QoSPresetProfiles.get_from_short_key(args.qos_profile)
    if args.qos_history:
        prof.history = QoSHistoryPolicy.get_from_short_key(args.qos_history)
    if args.qos_durability:
        prof.durability = QoSDurabilityPolicy.get_from_short_key(args.qos_durability)
    if args.qos_reliability:
        prof.reliability = QoSReliabilityPolicy.get_from_short_key(args.qos_reliability)
    if args.qos_depth:
        prof.depth = args.qos_depth
    elif prof.durability == QoSDurabilityPolicy.TRANSIENT_LOCAL and prof.depth == 0:
        prof.depth = 1
    return prof


def choose_qos(node: Any, topic: str, args: argparse.Namespace) -> Any:
    """ros2cli echo's choice: overrides if any ``--qos-*`` is given, else adapt to the publishers."""
    from rclpy.qos import QoSDurabilityPolicy, QoSPresetProfiles, QoSReliabilityPolicy

    if any(
        getattr(args, k) is not None
        for k in ("qos_reliability", "qos_durability", "qos_depth", "qos_history")
    ):
        return qos_from_args(args)
    prof = QoSPresetProfiles.get_from_short_key(args.qos_profile)
    infos = node.get_publishers_info_by_topic(topic)
    if not infos:
        return prof
    rel = sum(1 for i in infos if i.qos_profile.reliability == QoSReliabilityPolicy.RELIABLE)
    dur = sum(1 for i in infos if i.qos_profile.durability == QoSDurabilityPolicy.TRANSIENT_LOCAL)
    if rel == len(infos):
        prof.reliability = QoSReliabilityPolicy.RELIABLE
    else:
        if rel:
            print(
                "Some, but not all, publishers are offering QoSReliabilityPolicy.RELIABLE. Falling back to "
                "QoSReliabilityPolicy.BEST_EFFORT as it will connect to all publishers"
            )
        prof.reliability = QoSReliabilityPolicy.BEST_EFFORT
    if dur == len(infos):
        prof.durability = QoSDurabilityPolicy.TRANSIENT_LOCAL
    else:
        if dur:
            print(
                "Some, but not all, publishers are offering QoSDurabilityPolicy.TRANSIENT_LOCAL. Falling "
                "back to QoSDurabilityPolicy.VOLATILE as it will connect to all publishers"
            )
        prof.durability = QoSDurabilityPolicy.VOLATILE
    return prof
