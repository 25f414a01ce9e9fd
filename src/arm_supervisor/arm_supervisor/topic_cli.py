"""``topic``: ``ros2 topic list|echo|hz|info|type|pub`` like ros2cli (``ros2 topic ...`` via tools/ros2).

Subcommands and options are ros2cli's (jazzy)::

    topic list [-t] [-c] [--include-hidden-topics] [--spin-time S]
    topic echo TOPIC [TYPE] [--once] [--count N] [--field a.b] [--timeout S] [--csv] [--raw]
               [--filter EXPR] [--flow-style] [--full-length] [-l N] [--no-arr] [--no-str]
               [-i/--include-message-info] [--no-lost-messages]
               [--qos-profile P] [--qos-depth N] [--qos-history H] [--qos-reliability R]
               [--qos-durability D]
    topic hz TOPIC [-w WINDOW] [--filter EXPR] [--wall-time]
    topic info TOPIC [-v]
    topic type TOPIC
    topic pub TOPIC TYPE [VALUES] [--stdin] [-r HZ] [-p N] [-1/--once | -t TIMES] [-w N]
              [--max-wait-time-secs S] [--keep-alive S] [-n NAME] [--qos-* ...]

``echo`` prints each message as YAML followed by ``---`` (rosidl_runtime_py's layout, here from
arm_supervisor.msgtext): arrays and strings beyond 128 items/characters are cut with ``...``
unless ``--full-length``; ``--no-arr`` prints ``<array type: double[9]>`` /
``<sequence type: double, length: 4>``. Without TYPE the type comes from the graph (the command
waits for a publisher; ``--timeout`` gives up). QoS as ros2cli: the ``sensor_data`` profile with
reliability and durability adapted to the publishers' offers, unless a ``--qos-*`` option is
given. ``--filter`` is a Python expression of ``m`` checked against a whitelist
(``arm_supervisor.msgtext.filter.compile_filter``), never a plain ``eval``. ``pub`` parses VALUES with
``yaml.safe_load`` and refuses unknown fields, wrong types and NaN/infinity, naming the field.

``list`` waits until this process is 2.5 s old, the graph has not changed for 1 s and every node
seen has its endpoints (at most ``--spin-time``, default 5 s; :mod:`arm_supervisor.rosgraph_cli`
says why): the whole running graph, not what one second of discovery caught. ``info`` waits the
same way for the topic's endpoint list.

The parser and the QoS the options ask for are in :mod:`arm_supervisor.topic_options_cli`.

Exit status: 0 success (also Ctrl-C); 2 usage errors (bad field, unknown type or topic, timeout).
"""

from __future__ import annotations

import argparse
import sys
import time
from typing import Any

from .msgtext import fill as msgfill
from .msgtext import filter as msgfilter
from .msgtext import hz as msghz
from .msgtext import layout as msglayout
from .rosgraph_cli import (
    EXIT_OK,
    CliError,
    absolute,
    init_node,
    interface_class,
    is_hidden,
    settled,
    shutdown,
    wait_for,
)
from .topic_options_cli import TRUNCATE, build_parser, choose_qos, qos_from_args


class TopicError(CliError):
    """A usage or data problem the tool reports as ``error: ...``."""


def message_to_dict(
    msg: Any, truncate: int | None = TRUNCATE, no_arr: bool = False, no_str: bool = False
) -> dict[str, Any]:
    """Convert a ROS message to an ordered dict of its fields (nested messages -> dicts)."""
    return dict(msglayout.message_to_ordereddict(msg, truncate, no_arr, no_str))


def message_to_yaml(
    msg: Any,
    truncate: int | None = TRUNCATE,
    no_arr: bool = False,
    no_str: bool = False,
    flow_style: bool = False,
) -> str:
    """YAML of a message in ``ros2 topic echo``'s layout."""
    return msglayout.message_to_yaml(msg, truncate, no_arr, no_str, flow_style)


def select_field(msg: Any, path: str) -> Any:
    """``msg.a.b`` for ``path`` 'a.b' (list items by index: 'position.0'); TopicError if absent."""
    value = msg
    parts = [p for p in path.split(".") if p]
    if not parts:
        raise TopicError(f"Invalid field value '{path}'")
    for part in parts:
        if hasattr(value, "get_fields_and_field_types"):
            if part not in value.get_fields_and_field_types():
                raise TopicError(
                    f"--field {path}: {type(value).__name__} has no field {part!r} (fields: "
                    f"{', '.join(value.get_fields_and_field_types())})"
                )
            value = getattr(value, part)
        elif msglayout.is_sequence(value):
            try:
                value = value[int(part)]
            except (ValueError, IndexError):
                raise TopicError(
                    f"--field {path}: {part!r} is not an index of a sequence of length {len(value)}"
                ) from None
        else:
            raise TopicError(f"--field {path}: {part!r}: value {value!r} has no fields")
    return value


def check_field_path(msg: Any, path: str) -> None:
    """Check the field names of ``path`` on a default message (indexes into sequences are not checked)."""
    value = msg
    for part in [p for p in path.split(".") if p]:
        if msglayout.is_message(value):
            select_field(value, part)
            value = getattr(value, part)
        elif msglayout.is_sequence(value):
            if not part.lstrip("-").isdigit():
                raise TopicError(f"--field {path}: {part!r} is not an index of a sequence")
            return  # the items' fields are checked on the first message
        else:
            raise TopicError(f"--field {path}: {part!r}: value {value!r} has no fields")
    if not [p for p in path.split(".") if p]:
        raise TopicError(f"Invalid field value '{path}'")


def cmd_list(args: argparse.Namespace) -> int:
    """``topic list``: the settled graph's topics."""
    rclpy, node = init_node("topic")
    try:
        names = settled(
            node,
            lambda: tuple(sorted((n, tuple(t)) for n, t in node.get_topic_names_and_types())),
            args.spin_time,
        )
    finally:
        shutdown(rclpy, node)
    shown = [(n, t) for n, t in names if args.include_hidden_topics or not is_hidden(n)]
    if args.count_topics:
        print(len(shown))
        return EXIT_OK
    for name, types in shown:
        print(f"{name} [{', '.join(types)}]" if args.show_types else name)
    return EXIT_OK


def _resolve_type(node: Any, topic: str, timeout: float | None) -> str:
    """Return the single type of ``topic`` from the graph, waiting for a publisher (TopicError on timeout)."""
    started = time.monotonic()
    warned = False
    while True:
        types = dict(node.get_topic_names_and_types()).get(topic)
        if types:
            if len(types) > 1:
                raise TopicError(
                    f"Cannot echo topic '{topic}', as it contains more than one type: [{', '.join(types)}]"
                )
            return str(types[0])
        if timeout is not None and time.monotonic() - started > timeout:
            raise TopicError(f"topic {topic} did not appear within {timeout} s; give its type to wait for it")
        if not warned and time.monotonic() - started > 1.0:  # discovery of a running graph takes a moment
            print(f"WARNING: topic [{topic}] does not appear to be published yet", file=sys.stderr)
            warned = True
        time.sleep(0.1)


def cmd_echo(args: argparse.Namespace) -> int:
    """``topic echo``."""
    from rclpy.executors import SingleThreadedExecutor

    if args.once:
        args.count = 1
    if args.raw and (args.field or args.filter_expr or args.csv):
        raise TopicError(
            "--raw prints the serialized bytes: it cannot be combined with --field, --filter or --csv"
        )
    if args.csv and args.flow_style:
        raise TopicError("--flow-style is not available with --csv")
    filter_fn = None
    if args.filter_expr:
        try:
            filter_fn = msgfilter.compile_filter(args.filter_expr)
        except msgfilter.FilterError as exc:
            raise TopicError(str(exc)) from None
    cls = interface_class(args.type) if args.type else None
    topic = absolute(args.topic)
    rclpy, node = init_node("topic")
    try:
        if cls is None:
            cls = interface_class(_resolve_type(node, topic, args.timeout))
        qos = choose_qos(node, topic, args)
        truncate = None if args.full_length else args.truncate_length
        if args.field:
            check_field_path(cls(), args.field)  # fail early on a bad field name
        printed = [0]
        failure: list[str] = []

        def on_msg(msg: Any, info: Any = None) -> None:
            if (args.count is not None and printed[0] >= args.count) or failure:
                return
            if args.raw:
                sys.stdout.write(f"{msg!r}\n---\n")
            else:
                value = select_field(msg, args.field) if args.field else msg
                try:
                    if filter_fn is not None and not filter_fn(value):
                        return
                except msgfilter.FilterError as exc:
                    failure.append(str(exc))
                    return
                if args.include_message_info and info is not None:
                    sys.stdout.write(msglayout.to_yaml(dict(info)) + "---\n")
                if args.csv:
                    text = msglayout.value_to_csv(value, None, truncate, args.no_arr, args.no_str)
                    sys.stdout.write(text + "\n")
                else:
                    sys.stdout.write(
                        message_to_yaml(value, truncate, args.no_arr, args.no_str, args.flow_style) + "---\n"
                    )
            sys.stdout.flush()
            printed[0] += 1

        callbacks = None
        if not args.no_lost_messages:
            from rclpy.event_handler import SubscriptionEventCallbacks

            def lost(status: Any) -> None:
                print(
                    f"A message was lost!!!\n\ttotal count change:{status.total_count_change}"
                    f"\n\ttotal count: {status.total_count}",
                    end="---\n",
                )

            callbacks = SubscriptionEventCallbacks(message_lost=lost)
        try:
            node.create_subscription(cls, topic, on_msg, qos, event_callbacks=callbacks, raw=args.raw)
        except Exception as exc:  # UnsupportedEventTypeError on middlewares without the event
            if callbacks is None or type(exc).__name__ != "UnsupportedEventTypeError":
                raise
            node.create_subscription(cls, topic, on_msg, qos, raw=args.raw)
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        last = time.monotonic()
        while args.count is None or printed[0] < args.count:
            before = printed[0]
            executor.spin_once(timeout_sec=0.1)
            if failure:
                raise TopicError(failure[0])
            if printed[0] != before:
                last = time.monotonic()
            elif args.timeout is not None and time.monotonic() - last > args.timeout:
                raise TopicError(f"no message on {topic} for {args.timeout} s ({printed[0]} printed)")
    finally:
        shutdown(rclpy, node)
    return EXIT_OK


def cmd_hz(args: argparse.Namespace) -> int:
    """``topic hz``: ros2cli's statistics, printed once per second of message arrivals."""
    from rclpy.clock import Clock, ClockType
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import qos_profile_sensor_data

    filter_fn = None
    if args.filter_expr:
        try:
            filter_fn = msgfilter.compile_filter(args.filter_expr)
        except msgfilter.FilterError as exc:
            raise TopicError(str(exc)) from None
    topic = absolute(args.topic)
    rclpy, node = init_node("topic")
    try:
        cls = interface_class(_resolve_type(node, topic, None))
        clock = Clock(clock_type=ClockType.SYSTEM_TIME) if args.use_wtime else node.get_clock()
        stats = msghz.HzStats(args.window_size)
        failure: list[str] = []

        def on_msg(msg: Any) -> None:
            try:
                if filter_fn is not None and not filter_fn(msg):
                    return
            except msgfilter.FilterError as exc:
                failure.append(str(exc))
                return
            now = clock.now().nanoseconds
            if now == 0:
                if stats.times:
                    print("time has reset, resetting counters")
                stats.times = []
                return
            stats.add(now)

        node.create_subscription(cls, topic, on_msg, qos_profile_sensor_data)
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        last_printed = 0
        while True:
            executor.spin_once(timeout_sec=0.1)
            if failure:
                raise TopicError(failure[0])
            if not stats.times or stats.last is None:
                continue
            if last_printed == 0:
                last_printed = stats.last
                continue
            if stats.last < last_printed + 1_000_000_000:
                continue
            text = stats.text()
            last_printed = stats.last
            if text:
                print(text, flush=True)
    finally:
        shutdown(rclpy, node)


def _wait_topic(node: Any, topic: str, spin_time: float) -> list[str] | None:
    found: dict[str, list[str]] = {}

    def present() -> bool:
        found.update({n: t for n, t in node.get_topic_names_and_types() if n == topic})
        return topic in found

    wait_for(present, spin_time)
    return found.get(topic)


def cmd_info(args: argparse.Namespace) -> int:
    """``topic info [-v]``: ros2cli's layout (rclpy's TopicEndpointInfo text with ``-v``)."""
    topic = absolute(args.topic)
    rclpy, node = init_node("topic")
    try:
        types = _wait_topic(node, topic, args.spin_time)
        if not types:
            raise TopicError(f"Unknown topic '{args.topic}'")
        settled(
            node,
            lambda: (
                tuple(sorted(str(i.endpoint_gid) for i in node.get_publishers_info_by_topic(topic))),
                tuple(sorted(str(i.endpoint_gid) for i in node.get_subscriptions_info_by_topic(topic))),
            ),
            args.spin_time,
            need_others=False,
        )
        end = "\n\n" if args.verbose else "\n"
        type_str = types[0] if len(types) == 1 else types
        print(f"Type: {type_str}", end=end)
        pubs = node.get_publishers_info_by_topic(topic)
        print(f"Publisher count: {len(pubs)}", end=end)
        if args.verbose:
            for i in pubs:
                print(i, end=end)
        subs = node.get_subscriptions_info_by_topic(topic)
        print(f"Subscription count: {len(subs)}", end=end)
        if args.verbose:
            for i in subs:
                print(i, end=end)
    finally:
        shutdown(rclpy, node)
    return EXIT_OK


def cmd_type(args: argparse.Namespace) -> int:
    """``topic type``: each type of the topic on a line."""
    topic = absolute(args.topic)
    rclpy, node = init_node("topic")
    try:
        types = _wait_topic(node, topic, args.spin_time)
    finally:
        shutdown(rclpy, node)
    if not types:
        raise TopicError(f"Unknown topic '{args.topic}'")
    for t in types:
        print(t)
    return EXIT_OK


def cmd_pub(args: argparse.Namespace) -> int:
    """``topic pub``: ros2cli's loop and output (``publisher: beginning loop``, ``publishing #N: ...``)."""
    cls = interface_class(args.type)
    text = sys.stdin.read() if args.stdin else args.values
    try:
        values = msgfill.parse_yaml_values(text)
        if not isinstance(values, dict):
            raise TopicError("The passed value needs to be a dictionary in YAML format")
        msg = cls()
        stamps = msgfill.set_message_fields(msg, values)
    except msgfill.MessageValueError as exc:
        raise TopicError(f"Failed to populate field: {exc}") from None
    times = 1 if args.once else args.times
    wait_n = (
        args.wait_matching_subscriptions if args.wait_matching_subscriptions is not None else int(times != 0)
    )
    if wait_n == 0 and args.max_wait_time_secs is not None:
        raise TopicError(
            "--max-wait-time-secs option is only effective with --wait-matching-subscriptions, "
            "--once or --times"
        )
    qos = qos_from_args(args)
    if args.node_name:
        from rclpy.validate_node_name import validate_node_name

        try:
            validate_node_name(args.node_name)
        except Exception as exc:
            raise TopicError(f"--node-name {args.node_name!r}: {exc}") from None
    rclpy, node = init_node("topic_pub", args.node_name)
    try:
        pub = node.create_publisher(cls, absolute(args.topic), qos)
        waited = 0.0
        k = 0
        while pub.get_subscription_count() < wait_n:
            if k % 10 == 0:
                print(f"Waiting for at least {wait_n} matching subscription(s)...", flush=True)
            if args.max_wait_time_secs is not None and waited >= args.max_wait_time_secs:
                raise TopicError(
                    f"Timed out waiting for subscribers: Expected {wait_n} subcribers but only "
                    f"got {pub.get_subscription_count()} subscribers"
                )
            k += 1
            time.sleep(0.1)
            waited += 0.1
        print("publisher: beginning loop", flush=True)
        count = 0
        period = 1.0 / args.rate
        next_t = time.monotonic()
        while True:
            now_msg = node.get_clock().now().to_msg()
            for setter in stamps:
                setter(now_msg)
            count += 1
            if args.print and count % args.print == 0:
                print(f"publishing #{count}: {msg!r}\n", flush=True)
            pub.publish(msg)
            if times and count >= times:
                break
            next_t += period
            time.sleep(max(0.0, next_t - time.monotonic()))
        time.sleep(args.keep_alive)
    finally:
        shutdown(rclpy, node)
    return EXIT_OK


HANDLERS = {
    "list": cmd_list,
    "echo": cmd_echo,
    "hz": cmd_hz,
    "info": cmd_info,
    "type": cmd_type,
    "pub": cmd_pub,
}


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``topic`` executable."""
    args = build_parser().parse_args(sys.argv[1:] if argv is None else argv)
    from .rosgraph_cli import run

    return run(HANDLERS[args.verb], args)


if __name__ == "__main__":
    sys.exit(main())
