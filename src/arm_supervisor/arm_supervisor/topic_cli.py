"""``topic``: list and echo topics like ``ros2 topic list/echo`` (``ros2 topic ...`` via tools/ros2).

Subcommands::

    topic list [-t] [--spin-time S]
    topic echo TOPIC [TYPE] [--once] [--count N] [--field a.b] [--timeout S]
               [--qos-reliability reliable|best_effort] [--qos-durability volatile|transient_local]
               [--qos-depth N] [--full-length] [--no-arr] [--no-str]

``echo`` prints each message as YAML followed by a ``---`` line, the layout of
``ros2 topic echo``; arrays and strings longer than 128 items/characters are cut with ``...``
unless ``--full-length``. Without TYPE the type comes from the graph (the command waits for a
publisher; ``--timeout`` gives up). QoS: depth 10, reliability and durability adapted to the
publishers' offers (as ros2cli does) unless given. No rosidl_runtime_py needed: messages are
converted with their classes' ``get_fields_and_field_types()``.

Exit status: 0 success (also Ctrl-C); 2 usage errors (bad field, unknown type, timeout).
"""

from __future__ import annotations

import argparse
import array
import math
import signal
import sys
import time
from typing import Any

EXIT_OK, EXIT_USAGE = 0, 2
TRUNCATE = 128


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        self.print_usage(sys.stderr)
        print(f"error: {message}", file=sys.stderr)
        raise SystemExit(EXIT_USAGE)


class TopicError(Exception):
    """A usage or data problem the tool reports as ``error: ...``."""


MAX_SECONDS = 86400.0  # --timeout / --spin-time: a day; NaN, inf and negatives are refused
MAX_DEPTH = 10000  # --qos-depth (the middleware may reserve memory for every slot)


def _seconds(text: str) -> float:
    """Parse a finite number of seconds in [0, MAX_SECONDS] (argparse type)."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number of seconds") from None
    if not (math.isfinite(v) and 0 <= v <= MAX_SECONDS):
        raise argparse.ArgumentTypeError(f"{text!r}: must be a finite number of seconds in "
                                         f"[0, {MAX_SECONDS:g}]")
    return v


def _int_in(lo: int, hi: int | None) -> Any:
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
        if v < lo or (hi is not None and v > hi):
            raise argparse.ArgumentTypeError(f"{text!r}: must be an integer >= {lo}"
                                             + (f" and <= {hi}" if hi is not None else ""))
        return v
    return parse


def _convert(value: Any, truncate: int | None, no_arr: bool, no_str: bool) -> Any:
    """Convert a message field value to plain Python (dict/list/str/number), like rosidl_runtime_py."""
    if hasattr(value, "get_fields_and_field_types"):
        return message_to_dict(value, truncate, no_arr, no_str)
    if isinstance(value, (bytes, bytearray)):
        text = "".join(chr(c) for c in value)
        if truncate is not None and len(text) > truncate:
            return text[:truncate] + "..."
        return text
    if isinstance(value, str):
        if no_str:
            return "<string length: <" + str(len(value)) + ">>"
        if truncate is not None and len(value) > truncate:
            return value[:truncate] + "..."
        return value
    if isinstance(value, (list, tuple, array.array)) or type(value).__name__ == "ndarray":
        seq = value.tolist() if hasattr(value, "tolist") else list(value)
        if no_arr:
            return f"<sequence type: {_elem_type(seq)}, length: {len(seq)}>"
        if truncate is not None and len(seq) > truncate:
            return [_convert(v, truncate, no_arr, no_str) for v in seq[:truncate]] + ["..."]
        return [_convert(v, truncate, no_arr, no_str) for v in seq]
    if hasattr(value, "item") and callable(value.item):  # numpy scalar
        return value.item()
    return value


def _elem_type(seq: list[Any]) -> str:
    return type(seq[0]).__name__ if seq else "unknown"


def message_to_dict(msg: Any, truncate: int | None = TRUNCATE, no_arr: bool = False,
                    no_str: bool = False) -> dict[str, Any]:
    """Convert a ROS message to an ordered dict of its fields (nested messages -> dicts)."""
    return {name: _convert(getattr(msg, name), truncate, no_arr, no_str)
            for name in msg.get_fields_and_field_types()}


def message_to_yaml(msg: Any, truncate: int | None = TRUNCATE, no_arr: bool = False,
                    no_str: bool = False) -> str:
    """YAML of a message in ``ros2 topic echo``'s layout."""
    import yaml

    is_msg = hasattr(msg, "get_fields_and_field_types")
    data = message_to_dict(msg, truncate, no_arr, no_str) if is_msg else msg
    text = yaml.dump(data, allow_unicode=True, width=sys.maxsize, default_flow_style=False, sort_keys=False)
    if text.endswith("\n...\n"):  # a bare scalar: drop the document end marker
        text = text[:-4]
    return text


def select_field(msg: Any, path: str) -> Any:
    """``msg.a.b`` for ``path`` 'a.b' (list items by index: 'position.0'); TopicError if absent."""
    value = msg
    for part in [p for p in path.split(".") if p]:
        if hasattr(value, "get_fields_and_field_types"):
            if part not in value.get_fields_and_field_types():
                raise TopicError(f"--field {path}: {type(value).__name__} has no field {part!r} (fields: "
                                 f"{', '.join(value.get_fields_and_field_types())})")
            value = getattr(value, part)
        elif isinstance(value, (list, tuple, array.array)) or hasattr(value, "tolist"):
            try:
                value = value[int(part)]
            except (ValueError, IndexError):
                raise TopicError(f"--field {path}: {part!r} is not an index of a sequence of "
                                 f"length {len(value)}") from None
        else:
            raise TopicError(f"--field {path}: {part!r}: value {value!r} has no fields")
    return value


def build_parser() -> argparse.ArgumentParser:
    """Build the argument parser of ``topic``."""
    p = _Parser(prog="ros2 topic", description="List and echo ROS topics.")
    sub = p.add_subparsers(dest="verb", required=True, parser_class=_Parser)
    ls = sub.add_parser("list", help="topics in the graph")
    ls.add_argument("-t", "--show-types", action="store_true", help="also print each topic's type")
    ls.add_argument("--spin-time", type=_seconds, default=1.0,
                    help="seconds to wait for discovery (default 1)")
    ls.add_argument("--include-hidden-topics", action="store_true")
    e = sub.add_parser("echo", help="print messages of a topic as YAML")
    e.add_argument("topic")
    e.add_argument("type", nargs="?", default=None, help="pkg/msg/Name (default: from the graph)")
    e.add_argument("--once", action="store_true", help="print one message and exit")
    e.add_argument("--count", type=_int_in(1, None), default=None, metavar="N",
                   help="print N messages and exit")
    e.add_argument("--field", default=None, help="print only this field (a.b.c)")
    e.add_argument("--timeout", type=_seconds, default=None, metavar="S",
                   help="give up when nothing arrived (or the type is unknown) after S seconds")
    e.add_argument("--qos-reliability", choices=("reliable", "best_effort", "system_default"))
    e.add_argument("--qos-durability", choices=("volatile", "transient_local", "system_default"))
    e.add_argument("--qos-depth", type=_int_in(1, MAX_DEPTH), default=10)
    e.add_argument("--full-length", "-f", action="store_true", help="do not truncate long arrays/strings")
    e.add_argument("--truncate-length", "-l", type=_int_in(0, None), default=TRUNCATE)
    e.add_argument("--no-arr", action="store_true", help="print sequence sizes instead of contents")
    e.add_argument("--no-str", action="store_true", help="print string lengths instead of contents")
    return p


def _init() -> tuple[Any, Any]:
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    rclpy.init(args=["--ros-args"], signal_handler_options=SignalHandlerOptions.NO)

    def on_term(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, on_term)
    signal.signal(signal.SIGINT, on_term)
    node = rclpy.create_node(f"armlab_topic_{int(time.time() * 1000) % 100000}")
    return rclpy, node


def cmd_list(args: argparse.Namespace) -> int:
    """``topic list``."""
    rclpy, node = _init()
    try:
        end = time.monotonic() + max(0.0, args.spin_time)
        names: dict[str, list[str]] = {}
        while True:
            names = {n: t for n, t in node.get_topic_names_and_types()}
            if time.monotonic() >= end:
                break
            time.sleep(0.1)
        for name in sorted(names):
            if not args.include_hidden_topics and any(p.startswith("_") for p in name.split("/")):
                continue
            if args.show_types:
                print(f"{name} [{', '.join(names[name])}]")
            else:
                print(name)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return EXIT_OK


def cmd_echo(args: argparse.Namespace) -> int:
    """``topic echo``."""
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    from .bagio import BagError
    from .recorder_node import message_class

    if args.once:
        args.count = 1
    if args.count is not None and args.count < 1:
        raise TopicError(f"--count {args.count}: must be >= 1")
    if args.qos_depth < 1:
        raise TopicError(f"--qos-depth {args.qos_depth}: must be >= 1")
    topic = args.topic if args.topic.startswith("/") else "/" + args.topic
    rclpy, node = _init()
    try:
        started = time.monotonic()
        msgtype = args.type
        warned = False
        while msgtype is None:
            types = dict(node.get_topic_names_and_types()).get(topic)
            if types:
                if len(types) > 1:
                    raise TopicError(f"topic {topic} has several types ({', '.join(types)}); give one")
                msgtype = types[0]
                break
            if args.timeout is not None and time.monotonic() - started > args.timeout:
                raise TopicError(f"topic {topic} did not appear within {args.timeout} s; "
                                 "give its type to wait for it")
            if not warned:
                print(f"WARNING: topic [{topic}] does not appear to be published yet; waiting",
                      file=sys.stderr)
                warned = True
            time.sleep(0.1)
        try:
            cls = message_class(msgtype)
        except BagError as exc:
            raise TopicError(str(exc)) from None
        infos = node.get_publishers_info_by_topic(topic)
        offered = [i.qos_profile for i in infos]
        rel = {"reliable": ReliabilityPolicy.RELIABLE, "best_effort": ReliabilityPolicy.BEST_EFFORT,
               "system_default": ReliabilityPolicy.SYSTEM_DEFAULT}
        dur = {"volatile": DurabilityPolicy.VOLATILE, "transient_local": DurabilityPolicy.TRANSIENT_LOCAL,
               "system_default": DurabilityPolicy.SYSTEM_DEFAULT}
        if args.qos_reliability:
            reliability = rel[args.qos_reliability]
        elif offered and all(p.reliability == ReliabilityPolicy.RELIABLE for p in offered):
            reliability = ReliabilityPolicy.RELIABLE
        elif offered:
            reliability = ReliabilityPolicy.BEST_EFFORT
        else:
            reliability = ReliabilityPolicy.RELIABLE
        if args.qos_durability:
            durability = dur[args.qos_durability]
        elif offered and all(p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in offered):
            durability = DurabilityPolicy.TRANSIENT_LOCAL
        else:
            durability = DurabilityPolicy.VOLATILE
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=args.qos_depth, reliability=reliability,
                         durability=durability)
        truncate = None if args.full_length else args.truncate_length
        if args.field:
            select_field(cls(), args.field)  # fail early on a bad field name
        printed = [0]

        def on_msg(msg: Any) -> None:
            if args.count is not None and printed[0] >= args.count:
                return
            value = select_field(msg, args.field) if args.field else msg
            if hasattr(value, "get_fields_and_field_types"):
                text = message_to_yaml(value, truncate, args.no_arr, args.no_str)
            else:
                text = message_to_yaml(_convert(value, truncate, args.no_arr, args.no_str), truncate)
            sys.stdout.write(text + "---\n")
            sys.stdout.flush()
            printed[0] += 1

        node.create_subscription(cls, topic, on_msg, qos)
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        last = time.monotonic()
        while args.count is None or printed[0] < args.count:
            before = printed[0]
            executor.spin_once(timeout_sec=0.1)
            if printed[0] != before:
                last = time.monotonic()
            elif args.timeout is not None and time.monotonic() - last > args.timeout:
                raise TopicError(f"no message on {topic} for {args.timeout} s "
                                 f"({printed[0]} printed)")
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return EXIT_OK


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``topic`` executable."""
    args = build_parser().parse_args(sys.argv[1:] if argv is None else argv)
    try:
        return cmd_list(args) if args.verb == "list" else cmd_echo(args)
    except TopicError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except (KeyboardInterrupt, BrokenPipeError):
        return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
