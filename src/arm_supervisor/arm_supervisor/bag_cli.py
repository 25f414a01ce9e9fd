"""``bag``: inspect, replay, record and repair rosbag2 bags (``ros2 bag ...`` through tools/ros2).

Subcommands::

    bag info BAG [-t/--topic-name] [-v/--verbose]
    bag play BAG [--rate F] [--clock [HZ]] [--topics T ...] [--exclude-topics T ...] [-l/--loop]
                 [--delay S] [--start-offset S] [--playback-duration S] [-m/--remap OLD:=NEW ...]
                 [--wait-for-subscribers N] [--wait-timeout S]
    bag record [-o DIR] [--all] [TOPIC ...]
    bag reindex BAG [--no-backup]

``play`` publishes every recorded payload as raw bytes (byte-identical to what was recorded) at
the recorded receive timing divided by ``--rate``, with QoS adapted from the recorded offers;
``--clock`` also publishes ``/clock`` (the bag time) at HZ (default 40, as rosbag2) and then
skips every recorded clock, i.e. every topic of type rosgraph_msgs/msg/Clock (``/clock``, or the
``/arm1/clock`` of a ``graph --namespace arm1`` bag), saying so on stderr (rosbag2 would replay
it beside its own). The published name is rosbag2's absolute ``/clock`` (jazzy's player creates
its clock publisher on "/clock"): a namespaced player (``--remap __ns:=/arm1``) still publishes
``/clock``; ``--remap /clock:=/arm1/clock`` moves it, as it does rosbag2's. As rosbag2 (jazzy):
``--start-offset S`` starts S seconds after the bag's start, ``--playback-duration S`` stops
after S seconds of bag time from there (negative: no limit, 0: nothing), ``--exclude-topics``
drops topics, ``--remap old:=new`` renames topics (ROS remapping rules given to the player node).
``info -t`` prints only the topic names, ``info -v`` adds rosbag2's service section
(request/response counts of recorded ``*/_service_event`` topics). ``--wait-for-subscribers N``
(an armlab extension) holds playback until every played topic has N matched subscriptions (at
most ``--wait-timeout`` s).
At the end ``play`` waits until reliable subscribers acknowledged everything (≤ 2 s).

Numbers are checked: ``--rate`` in [0.001, 1000], ``--clock`` in (0, 1000] Hz, ``--delay`` and
``--wait-timeout`` in [0, 86400] s, ``--wait-for-subscribers`` in [0, 1000] (NaN/inf refused).
A bag is not trusted: paths leading out of it, links in it and malformed metadata are refused
(``bag.files.bag_member``, ``bag.metadata.load_metadata``); ``play`` imports message classes only
of installed ROS interface packages (``bag.msgdefs.check_interface_type``). Indexes that disagree with
intact data are read past with a ``warning:`` line on stderr.

Exit status: 0 success (also when stopped with Ctrl-C); 1 runtime failure; 2 usage error or a
bag that is missing, truncated, damaged, stale or unsafe (the message names the file and the fix).
"""

from __future__ import annotations

import argparse
import logging
import math
import signal
import sys
import time
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

from .bag.errors import BagError
from .bag.info import format_info, summarise
from .bag.metadata import bag_topics
from .bag.msgdefs import check_interface_type
from .bag.reader import RawMessage, load_bag
from .bag.reindex import reindex

EXIT_OK, EXIT_FAIL, EXIT_USAGE = 0, 1, 2


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        self.print_usage(sys.stderr)
        print(f"error: {message}", file=sys.stderr)
        raise SystemExit(EXIT_USAGE)


def _number(text: str, lo: float, hi: float, *, lo_open: bool = False) -> float:
    """Parse a finite float in [lo, hi] (or (lo, hi] with ``lo_open``); argparse error otherwise."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    low_ok = v > lo if lo_open else v >= lo
    if not (math.isfinite(v) and low_ok and v <= hi):
        rng = f"{'(' if lo_open else '['}{lo:g}, {hi:g}]"
        raise argparse.ArgumentTypeError(f"{text!r}: must be a finite number in {rng}")
    return v


MAX_RATE = 1000.0  # --rate range: 1000x plays a 10 min run in 0.6 s
MIN_RATE = 1e-3  # a 10 s bag at the lowest rate plays for 2.8 h
MAX_CLOCK_HZ = 1000.0
MAX_WAIT = 86400.0  # s: --delay and --wait-timeout (time.sleep overflows on huge values)


def _positive(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not v > 0 or not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"{text!r}: must be a finite number > 0")
    return v


def _rate(text: str) -> float:
    """Rate factor: finite, in [MIN_RATE, MAX_RATE] (0, NaN and inf are refused)."""
    _positive(text)
    return _number(text, MIN_RATE, MAX_RATE)


def _clock_hz(text: str) -> float:
    return _number(text, 0.0, MAX_CLOCK_HZ, lo_open=True)


def _nonneg(text: str) -> float:
    return _number(text, 0.0, MAX_WAIT)


def _duration(text: str) -> float:
    """--playback-duration: finite, negative means no limit (rosbag2's convention)."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(v) or v > MAX_WAIT * 365:
        raise argparse.ArgumentTypeError(f"{text!r}: must be a finite number of seconds (negative: no limit)")
    return v


_NAME = r"~?/?[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*"


def _remap_rules(rules: Sequence[str]) -> list[tuple[str, str]]:
    """Parse ``old:=new`` topic remapping rules (BagError naming a malformed one)."""
    import re

    out = []
    for r in rules:
        old, sep, new = r.partition(":=")
        if not sep or not re.fullmatch(_NAME, old) or not re.fullmatch(_NAME, new):
            raise BagError(f"--remap {r!r}: expected old_topic:=new_topic with valid topic names")
        out.append((old, new))
    return out


def _count(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if not 0 <= v <= 1000:
        raise argparse.ArgumentTypeError(f"{text!r}: must be an integer in [0, 1000]")
    return v


def build_parser() -> argparse.ArgumentParser:
    """Build the argument parser of ``bag``."""
    p = _Parser(prog="ros2 bag", description="Inspect, replay, record and repair rosbag2 (MCAP) bags.")
    sub = p.add_subparsers(dest="verb", required=True, parser_class=_Parser)
    i = sub.add_parser("info", help="print a summary of a bag")
    i.add_argument("bag")
    i.add_argument("-t", "--topic-name", action="store_true", help="Only display topic names.")
    i.add_argument("-v", "--verbose", action="store_true",
                   help="Display request/response information for services")
    pl = sub.add_parser("play", help="replay a bag at its recorded timing")
    pl.add_argument("bag")
    pl.add_argument("-r", "--rate", type=_rate, default=1.0, help="playback rate factor (default 1)")
    pl.add_argument("--clock", nargs="?", type=_clock_hz, const=40.0, default=None, metavar="HZ",
                    help="publish /clock from the bag time at HZ (default 40)")
    pl.add_argument("--topics", nargs="+", default=None, metavar="TOPIC", help="play only these topics")
    pl.add_argument("--exclude-topics", nargs="+", default=[], metavar="TOPIC",
                    help="Space-delimited list of topics not to play")
    pl.add_argument("-m", "--remap", nargs="+", default=[], metavar="OLD:=NEW",
                    help="topics to be remapped: old_topic1:=new_topic1 old_topic2:=new_topic2 ...")
    pl.add_argument("--start-offset", type=_nonneg, default=0.0, metavar="S",
                    help="Start the playback this many seconds into the bag")
    pl.add_argument("--playback-duration", type=_duration, default=-1.0, metavar="S",
                    help="Playback duration in seconds of bag time (negative: infinite, the default)")
    pl.add_argument("-l", "--loop", action="store_true", help="replay until interrupted")
    pl.add_argument("-d", "--delay", type=_nonneg, default=0.0, help="wait S seconds before playing")
    pl.add_argument("--wait-for-subscribers", type=_count, default=0, metavar="N",
                    help="wait until every played topic has N matched subscriptions")
    pl.add_argument("--wait-timeout", type=_nonneg, default=10.0, metavar="S",
                    help="give up waiting for subscribers after S seconds (default 10)")
    r = sub.add_parser("record", help="record topics (runs the recorder node)")
    r.add_argument("-o", "--output", default=None, help="bag directory to create (default runs/<time>/bag)")
    r.add_argument("-a", "--all", action="store_true", help="record every topic in the graph")
    r.add_argument("topics", nargs="*", help="topics (default: armlab's topics of docs/DESIGN.md section 2)")
    r.add_argument("--flush-interval", type=_positive, default=0.5, help="seconds between chunk flushes")
    r.add_argument("--use-sim-time", action="store_true",
                   help="log times from /clock (the simulated time of a lockstep run), as rosbag2 does")
    x = sub.add_parser("reindex", help="repair a bag whose recorder died (rewrites MCAP and metadata.yaml)")
    x.add_argument("bag")
    x.add_argument("--no-backup", action="store_true", help="do not keep the damaged original")
    return p


def is_service_event_topic(name: str, msgtype: str) -> bool:
    """rosbag2's test: ``*/_service_event`` of a ``pkg/srv/Name_Event`` type."""
    return "/srv/" in msgtype and msgtype.endswith("_Event") and name.endswith("/_service_event")


def service_counts(msgs: Iterable[RawMessage], topics: Sequence[str]) -> dict[str, tuple[int, int]]:
    """Count requests and responses per service event topic (``msgs``: a bag's messages) as rosbag2 does.

    Each event's ServiceEventInfo (event_type, stamp, client_gid, sequence_number) is read from
    its CDR: requests (REQUEST_SENT/RECEIVED) and responses (RESPONSE_SENT/RECEIVED) are counted
    once per (client_gid, sequence_number), whichever side recorded them.
    """
    import struct

    req: dict[str, set[tuple[bytes, int]]] = {t: set() for t in topics}
    resp: dict[str, set[tuple[bytes, int]]] = {t: set() for t in topics}
    for m in msgs:
        d = m.data
        if len(d) < 4 + 40:
            continue
        little = d[1] == 1
        event_type = d[4]
        gid = bytes(d[4 + 12:4 + 28])
        seq = struct.unpack("<q" if little else ">q", d[4 + 32:4 + 40])[0]
        if event_type in (0, 1):  # REQUEST_SENT, REQUEST_RECEIVED
            req[m.topic].add((gid, seq))
        elif event_type in (2, 3):  # RESPONSE_SENT, RESPONSE_RECEIVED
            resp[m.topic].add((gid, seq))
    return {t: (len(req[t]), len(resp[t])) for t in topics}


def cmd_info(args: argparse.Namespace) -> int:
    """``bag info [-t] [-v]``."""
    if args.topic_name and args.verbose:
        print("Warning! You have set both the '-t' and '-v' parameters. The '-t' parameter will be ignored.")
    loaded = load_bag(args.bag)
    info = summarise(loaded)
    if args.topic_name and not args.verbose:
        for t in info.topics:
            if not is_service_event_topic(t.name, t.msgtype):
                print(t.name)
        return EXIT_OK
    print(format_info(info))
    if args.verbose:
        events = [t for t in info.topics if is_service_event_topic(t.name, t.msgtype)]
        counts = service_counts(loaded.messages([t.name for t in events]), [t.name for t in events])
        head = "Service information: "
        print(f"Service:           {len(events)}")
        lines = [f"Service: {t.name[:-len('/_service_event')]} | Type: {t.msgtype[:-len('_Event')]} | "
                 f"Request Count: {counts[t.name][0]} | Response Count: {counts[t.name][1]} | "
                 f"Serialization Format: {t.serialization_format}" for t in events]
        print(head + ("\n" + " " * len(head)).join(lines))
    return EXIT_OK


def cmd_reindex(args: argparse.Namespace) -> int:
    """``bag reindex``."""
    report = reindex(args.bag, keep_backup=not args.no_backup)
    print(report.summary())
    return EXIT_OK


def cmd_record(args: argparse.Namespace) -> int:
    """``bag record``: run the recorder node in this process.

    The options reach the node through a parameter file
    (:func:`arm_supervisor.paramfile.params_yaml`, in a private directory made with ``mkdtemp`` and
    removed afterwards), not as ``-p key:=value``, which rcl would re-read as YAML (``-o 20261216``
    an integer, ``-o 'a #b'`` cut at the comment).
    """
    import shutil
    import tempfile

    from . import recorder_node
    from .paramfile import params_yaml

    params: dict[str, Any] = {"flush_interval": float(args.flush_interval)}
    if args.output:
        params["output"] = str(args.output)
    if args.topics:
        for t in args.topics:
            problem = _topic_name_problem(t)
            if problem:
                print(f"error: topic {t!r}: {problem}", file=sys.stderr)
                return EXIT_USAGE
        params["topics"] = [str(t) for t in args.topics]
    if args.all:
        params["all"] = True
    if args.use_sim_time:
        params["use_sim_time"] = True
    tmp = tempfile.mkdtemp(prefix="armlab-bag-record-")
    try:
        path = f"{tmp}/recorder.yaml"
        with open(path, "x", encoding="utf-8") as fh:
            fh.write(params_yaml("recorder", params))
        return recorder_node.main(["bag-record", "--ros-args", "--params-file", path])
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _topic_name_problem(name: str) -> str:
    """Why ``name`` is not an absolute ROS topic name ('' if it is)."""
    if not name.startswith("/"):
        return "must be an absolute name (starting with /)"
    try:
        from rclpy.validate_full_topic_name import validate_full_topic_name

        validate_full_topic_name(name)
    except ImportError:
        return ""
    except Exception as exc:  # rclpy's InvalidTopicNameException explains where
        return " ".join(str(exc).split())
    return ""


def _bag_time_msg(ns: int) -> Any:
    from rosgraph_msgs.msg import Clock

    m = Clock()
    m.clock.sec, m.clock.nanosec = ns // 1_000_000_000, ns % 1_000_000_000
    return m


#: the type of a clock topic (``/clock``, or ``/NS/clock`` of a ``graph --namespace`` bag)
CLOCK_TYPE = "rosgraph_msgs/msg/Clock"


def recorded_clocks(topics: Mapping[str, Any], chosen: Sequence[str]) -> list[str]:
    """Return the chosen topics that are clocks: those of type :data:`CLOCK_TYPE`, whatever their name."""
    return [t for t in chosen if topics[t].msgtype == CLOCK_TYPE]


def cmd_play(args: argparse.Namespace) -> int:
    """``bag play``."""
    from .recorder_node import message_class, qos_from_profiles

    remaps = _remap_rules(args.remap)
    topics = {t.name: t for t in bag_topics(args.bag)}
    if args.topics:
        missing = [t for t in args.topics if t not in topics]
        if missing:
            print(f"error: topics not in {args.bag}: {', '.join(missing)} (it has: "
                  f"{', '.join(sorted(topics)) or 'none'})", file=sys.stderr)
            return EXIT_USAGE
        chosen = list(args.topics)
    else:
        chosen = list(topics)
    chosen = [t for t in chosen if t not in set(args.exclude_topics)]
    if args.clock is not None:
        for t in recorded_clocks(topics, chosen):
            print(f"bag play: --clock publishes /clock; the recorded {t} is not replayed "
                  f"({CLOCK_TYPE}: two clocks would disagree)"
                  + ("" if t == "/clock" else f"; to publish the bag time on {t}: --remap /clock:={t}"),
                  file=sys.stderr)
            chosen.remove(t)
    classes = {}
    for t in chosen:
        try:
            check_interface_type(topics[t].msgtype)
            classes[t] = message_class(topics[t].msgtype)
        except BagError as exc:
            print(f"bag play: skipping {t}: {exc}", file=sys.stderr)
    loaded = load_bag(args.bag)
    msgs = loaded.messages(list(classes))
    meta_start = loaded.metadata.get("starting_time", {})
    start = meta_start.get("nanoseconds_since_epoch") if isinstance(meta_start, dict) else None
    first = msgs[0].log_time if msgs else 0
    # The bag's start (rosbag2 times playback from it); one that contradicts the data is not trusted.
    if not isinstance(start, int) or (msgs and not first - 86400 * 10**9 <= start <= first):
        start = first
    start += round(args.start_offset * 1e9)  # rosbag2: starting_time += start_offset
    until = None if args.playback_duration < 0 else start + round(args.playback_duration * 1e9)
    msgs = [m for m in msgs if m.log_time >= start and (until is None or m.log_time <= until)]
    if not msgs and not classes:
        print(f"error: nothing to play in {args.bag}", file=sys.stderr)
        return EXIT_USAGE

    import rclpy
    from rclpy.duration import Duration
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    from rclpy.signals import SignalHandlerOptions

    ros_args = ["--ros-args"]
    for old, new in remaps:
        ros_args += ["--remap", f"{old}:={new}"]
    rclpy.init(args=ros_args, signal_handler_options=SignalHandlerOptions.NO)

    def on_term(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, on_term)
    signal.signal(signal.SIGINT, on_term)
    node = rclpy.create_node("bag_player")
    try:
        pubs = {t: node.create_publisher(classes[t], t, qos_from_profiles(topics[t].offered_qos_profiles))
                for t in classes}
        clock_pub = None
        if args.clock is not None:
            from rosgraph_msgs.msg import Clock

            clock_pub = node.create_publisher(Clock, "/clock", QoSProfile(
                history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
                durability=DurabilityPolicy.VOLATILE))
        if args.wait_for_subscribers > 0:
            deadline = time.monotonic() + args.wait_timeout
            while time.monotonic() < deadline:
                lacking = [t for t, p in pubs.items()
                           if p.get_subscription_count() < args.wait_for_subscribers]
                if not lacking:
                    break
                time.sleep(0.05)
            else:
                print(f"bag play: waited {args.wait_timeout:.1f} s; still fewer than "
                      f"{args.wait_for_subscribers} subscribers on {', '.join(lacking)}", file=sys.stderr)
        if args.delay:
            time.sleep(args.delay)
        sent = 0
        while True:
            sent += _play_once(msgs, pubs, clock_pub, args.rate, args.clock, start)
            if not args.loop or not msgs:
                break
        for p in pubs.values():
            if p.get_subscription_count():
                p.wait_for_all_acked(Duration(seconds=2))
        print(f"bag play: published {sent} messages", file=sys.stderr)
    except KeyboardInterrupt:
        pass
    finally:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        node.destroy_node()
        rclpy.try_shutdown()
    return EXIT_OK


def _play_once(msgs: Sequence[RawMessage], pubs: dict[str, Any], clock_pub: Any, rate: float,
               clock_hz: float | None, start: int | None = None) -> int:
    if not msgs:
        return 0
    start = msgs[0].log_time if start is None else min(start, msgs[0].log_time)
    t0 = time.monotonic()
    clock_period = 1.0 / clock_hz if clock_hz else None
    next_clock = t0
    n = 0

    def bag_now() -> int:
        return start + int((time.monotonic() - t0) * rate * 1e9)

    for m in msgs:
        target = t0 + (m.log_time - start) / 1e9 / rate
        while True:
            now = time.monotonic()
            if clock_pub is not None and now >= next_clock:
                clock_pub.publish(_bag_time_msg(min(bag_now(), m.log_time)))
                next_clock += clock_period  # type: ignore[operator]
                if next_clock < now:
                    next_clock = now + clock_period  # type: ignore[operator]
                continue
            if now >= target:
                break
            wake = target if clock_pub is None else min(target, next_clock)
            time.sleep(max(0.0, wake - now))
        pubs[m.topic].publish(m.data)
        n += 1
    return n


class _StderrHandler(logging.Handler):
    """Print the bag reader's warnings (e.g. damaged indexes read past) as plain lines on stderr."""

    def emit(self, record: logging.LogRecord) -> None:
        print(record.getMessage(), file=sys.stderr)


def _show_bag_warnings() -> None:
    log = logging.getLogger("arm_supervisor.bag")
    if not any(isinstance(h, _StderrHandler) for h in log.handlers):
        log.addHandler(_StderrHandler(logging.WARNING))
        log.propagate = False


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``bag`` executable."""
    args = build_parser().parse_args(sys.argv[1:] if argv is None else argv)
    _show_bag_warnings()
    handlers = {"info": cmd_info, "play": cmd_play, "record": cmd_record, "reindex": cmd_reindex}
    try:
        return handlers[args.verb](args)
    except BagError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except OSError as exc:  # e.g. a bag folder that may not be read or written
        if isinstance(exc, BrokenPipeError):
            return EXIT_OK
        where = exc.filename or getattr(args, "bag", "") or "bag"
        print(f"error: {where}: {exc.strerror or exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        return EXIT_OK
    except BrokenPipeError:
        return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
