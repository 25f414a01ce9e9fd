"""The ``recorder`` node: record armlab's topics raw into a rosbag2 directory.

Subscribes with ``raw=True`` (the CDR bytes as they came off the wire; docs/DESIGN.md section 3) to
every topic of docs/DESIGN.md section 2, or to the topics given, and writes them with
:class:`arm_supervisor.bag.writer.BagWriter`. The receive time reported by the middleware is the
message's log time (what ``ros2 bag record`` stores), the source time its publish time. Each
topic's channel carries the QoS profiles its publishers offered (from the ROS graph) and the
type hash.

Parameters (``--ros-args -p name:=value``):

* ``output`` (string): the bag directory to create; default ``runs/<UTC timestamp>/bag``. It
  must not exist.
* ``topics`` (string array): topics to record; default: all of docs/DESIGN.md section 2. Topics not
  in that table are subscribed once a publisher appears (type and QoS from the graph). Names are
  resolved in the node's namespace and remapped, and recorded under the full name, as rosbag2
  does: under ``__ns:=/arm1`` (``graph --namespace arm1``) the bag holds ``/arm1/joint_states`` and
  the remapped ``/arm1/clock``.
* ``all`` (bool, default false): also record every other topic that appears in the graph
  (except ``/rosout`` and ``/parameter_events``).
* ``flush_interval`` (double, default 0.5 s): at most this much wall time of messages is lost
  when the recorder is killed with SIGKILL (``ros2 bag reindex`` recovers the rest).
* ``queue_depth`` (int, default 1000): subscription history depth, so bursts are not dropped.
* ``tf`` (bool, default true): write ``/tf`` (one message per ``/joint_states`` message) and
  ``/tf_static`` computed from the joint angles (:mod:`arm_supervisor.tfbag`). ``/robot_description``
  is recorded by default too.

The bag is finalised (summary, footer, metadata.yaml) on SIGINT and SIGTERM, after taking what
the middleware still queued for the recorder (:func:`drain`, at most 3 s). The signal handler only
sets a flag (``ros_common.StopRequest``); the executor stops between two callbacks, never inside the writer.
After closing, the bag is read back: the messages stored in the MCAP file and the counts of
metadata.yaml must equal what was written, per topic. The recorder's timers (discovery, periodic
flush) run on the steady clock, so a wall-clock step does not stall them.

The node prints ``recording to DIR`` when it starts and ``bag written: DIR`` with the counts when it
ends. Exit status: 0 after a clean finalisation with every written message stored; 1 when
recording or finalising failed (e.g. a full disk) or the bag does not hold every message written
(``error: finalising the bag: DIR: the bag holds N messages but M were written ...``); 2 for bad
parameters (e.g. an existing output).
"""

from __future__ import annotations

import contextlib
import importlib
import math
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from rclpy.clock import Clock, ClockType
from rclpy.exceptions import ParameterUninitializedException
from rclpy.node import Node
from rclpy.parameter import Parameter

from arm_description.bounds import Bound
from arm_description.cli_help import Computed, print_help
from arm_description.interfaces import RECORDER_STATUS, ROBOT_DESCRIPTION, TOPIC_TYPES
from arm_description.ros_common import latched_qos, qos_for

from .bag.errors import BagError
from .bag.msgdefs import message_definition
from .bag.qos import DURABILITY, HISTORY, LIVELINESS, RELIABILITY, QosProfile, policy_name
from .bag.writer import BagWriter
from .bagcheck import stored_problem
from .tfbag import TfSynthesizer

#: allowed flush_interval (s): what a SIGKILL can lose at most; queue_depth's upper bound
FLUSH_INTERVAL = (0.01, 5.0)
MAX_QUEUE_DEPTH = 1_000_000
IGNORED_BY_ALL = ("/rosout", "/parameter_events")
#: the node's parameters, their defaults and bounds (``recorder --help``; test/test_help.py checks them)
PARAMETERS: dict[str, Any] = {"output": "", "topics": Computed("(unset)"), "all": False,
                              "flush_interval": 0.5, "queue_depth": 1000, "tf": True}
BOUNDS = {"flush_interval": Bound(*FLUSH_INTERVAL, "s"),
          "queue_depth": Bound(1, MAX_QUEUE_DEPTH, integer=True)}
NOTES = {"output": "'': runs/<UTC timestamp>/bag", "topics": "armlab's topics and /robot_description"}
BATCH_TAKE = 100  # messages taken from one subscription per callback when it has a backlog
DRAIN_LIMIT = 3.0  # s spent at most taking queued messages after SIGINT/SIGTERM
SPIN_SLICE = 0.1  # s the executor waits at most before the stop flag is looked at again


def message_class(msgtype: str) -> Any:
    """Return the Python class of ``pkg/msg/Name`` (raises ``BagError`` with the reason if absent)."""
    parts = msgtype.split("/")
    if len(parts) == 2:
        parts = [parts[0], "msg", parts[1]]
    if len(parts) != 3 or not all(parts):
        raise BagError(f"message type {msgtype!r} is not of the form pkg/msg/Name")
    try:
        module = importlib.import_module(f"{parts[0]}.{parts[1]}")
        return getattr(module, parts[2])
    except (ImportError, AttributeError) as exc:
        raise BagError(f"message type {msgtype!r} is not installed here ({exc})") from None


def _duration_tuple(d: Any) -> tuple[int, int]:
    ns = int(getattr(d, "nanoseconds", 0))
    return ns // 1_000_000_000, ns % 1_000_000_000


def profile_from_qos(qos: Any) -> QosProfile:
    """Convert an rclpy ``QoSProfile`` to the bag's :class:`QosProfile` (names as rosbag2 writes them)."""
    return QosProfile(
        history=policy_name(HISTORY, int(qos.history)), depth=int(qos.depth),
        reliability=policy_name(RELIABILITY, int(qos.reliability)),
        durability=policy_name(DURABILITY, int(qos.durability)),
        deadline=_duration_tuple(qos.deadline), lifespan=_duration_tuple(qos.lifespan),
        liveliness=policy_name(LIVELINESS, int(qos.liveliness)),
        liveliness_lease_duration=_duration_tuple(qos.liveliness_lease_duration),
        avoid_ros_namespace_conventions=bool(qos.avoid_ros_namespace_conventions))


def qos_from_profiles(profiles: Sequence[QosProfile], default_depth: int = 10) -> Any:
    """Return the QoS to offer when replaying a topic recorded with ``profiles``.

    Like rosbag2's ``adapt_offer_to_recorded_offers``: reliability and durability of the recorded
    offers when they all agree (else reliable/volatile), keep-last history with the recorded depth
    when known (the graph reports depth 0 / history unknown), else ``default_depth``.
    """
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    rel = {p.reliability for p in profiles}
    dur = {p.durability for p in profiles}
    reliability = (ReliabilityPolicy.BEST_EFFORT if rel == {"best_effort"} else ReliabilityPolicy.RELIABLE)
    durability = (DurabilityPolicy.TRANSIENT_LOCAL if dur == {"transient_local"}
                  else DurabilityPolicy.VOLATILE)
    depths = [p.depth for p in profiles if p.history == "keep_last" and p.depth > 0]
    depth = max(depths) if depths else default_depth
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=reliability,
                      durability=durability)


def qos_for_offers(infos: Sequence[Any], depth: int) -> Any:
    """Subscription QoS compatible with every publisher offer (rosbag2's adapt_request_to_offers)."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    profiles = [i.qos_profile for i in infos]
    reliable = bool(profiles) and all(p.reliability == ReliabilityPolicy.RELIABLE for p in profiles)
    latched = bool(profiles) and all(p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in profiles)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


def default_output(root: str | Path = "runs") -> Path:
    """``runs/<UTC timestamp>/bag``."""
    return Path(root) / time.strftime("%Y%m%dT%H%M%SZ", time.gmtime()) / "bag"


def resolved_topic(node: Any, topic: str) -> str:
    """``topic`` expanded in ``node``'s namespace and remapped (BagError naming an invalid name)."""
    try:
        return str(node.resolve_topic_name(topic))
    except Exception as exc:  # rclpy's InvalidTopicNameException and rcl's errors
        raise BagError(f"parameter topics: {topic!r} is not a valid topic name ({exc})") from None


#: s between two looks at the subscriptions' matched publishers (RECORDER_STATUS, on change only)
MATCH_REPORT_PERIOD = 0.05


class Recorder(Node):  # type: ignore[misc]
    """Raw subscriptions -> BagWriter."""

    def __init__(self, output: str | None = None, topics: Sequence[str] | None = None,
                 record_all: bool | None = None, **kw: Any) -> None:
        kw.setdefault("start_parameter_services", False)  # fewer entities per executor wait
        super().__init__("recorder", **kw)
        self.declare_parameter("output", "")
        self.declare_parameter("topics", Parameter.Type.STRING_ARRAY)
        self.declare_parameter("all", False)
        self.declare_parameter("flush_interval", 0.5)
        self.declare_parameter("queue_depth", 1000)
        self.declare_parameter("tf", True)
        out = output or str(self.get_parameter("output").value or "") or str(default_output())
        try:
            wanted = topics if topics is not None else self.get_parameter("topics").value
        except ParameterUninitializedException:
            wanted = None
        self.record_all = bool(self.get_parameter("all").value if record_all is None else record_all)
        flush = float(self.get_parameter("flush_interval").value)
        if not (math.isfinite(flush) and FLUSH_INTERVAL[0] <= flush <= FLUSH_INTERVAL[1]):
            # it bounds what a SIGKILL loses: 1e9 would lose the whole recording
            raise BagError(f"parameter flush_interval={flush}: must be a finite number in "
                           f"[{FLUSH_INTERVAL[0]:g}, {FLUSH_INTERVAL[1]:g}] s")
        #: log times from /clock (``use_sim_time``, as ``ros2 bag record --use-sim-time``): a lockstep
        #: run's bag then replays coherently with ``bag play --clock`` (its header stamps are sim time)
        self.sim_time = bool(self.get_parameter("use_sim_time").value)
        self.depth = int(self.get_parameter("queue_depth").value)
        if not 1 <= self.depth <= MAX_QUEUE_DEPTH:
            raise BagError(f"parameter queue_depth={self.depth}: must be in [1, {MAX_QUEUE_DEPTH}]")
        # names resolved in the node's namespace and remapped, as rosbag2 records them: /joint_states,
        # or /arm1/joint_states and /arm1/clock under `graph --namespace arm1` (which remaps /clock)
        self.wanted: list[str] = [resolved_topic(self, t) for t in (list(wanted) if wanted else
                                                                    [*TOPIC_TYPES, ROBOT_DESCRIPTION])]
        self.types = {resolved_topic(self, t): v for t, v in TOPIC_TYPES.items()}
        self.writer = BagWriter(out, flush_interval=flush)
        self.output = self.writer.path
        self.tf = (TfSynthesizer(self.writer, namespace=self.get_namespace())
                   if bool(self.get_parameter("tf").value) else None)
        self._qos_for = qos_for
        self.subscribed: dict[str, str] = {}
        self.subscriptions_by_topic: dict[str, Any] = {}
        self.matched: dict[str, int] | None = None  # as last reported on RECORDER_STATUS
        from diagnostic_msgs.msg import DiagnosticArray

        self.pub_status = self.create_publisher(DiagnosticArray, RECORDER_STATUS, latched_qos())
        self.last_receive_ns = 0
        self.batch_take = True
        self.dropped_types: set[str] = set()
        for topic in self.wanted:
            if topic in self.types:
                self._subscribe(topic, self.types[topic][0])
        self._discover()
        # The recorder's own timers run on the steady clock: a wall-clock step (or a simulated
        # /clock) must not stall discovery or the periodic flush.
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(0.5, self._discover, clock=steady)
        self.create_timer(MATCH_REPORT_PERIOD, self._report_matches, clock=steady)
        self.create_timer(max(0.05, flush / 2.0), self.writer.maybe_flush, clock=steady)
        print(f"recording to {self.output}", flush=True)
        self.get_logger().info(f"recording {len(self.wanted)} topics"
                               f"{' (and all others)' if self.record_all else ''} to {self.output}")

    def _subscribe(self, topic: str, msgtype: str, qos: Any = None) -> None:
        try:
            cls = message_class(msgtype)
        except BagError as exc:
            if topic not in self.dropped_types:
                self.get_logger().warning(f"not recording {topic}: {exc}")
                self.dropped_types.add(topic)
            return
        if qos is None:
            qos = self._qos_for(topic)
            qos.depth = max(qos.depth, self.depth)
        holder: list[Any] = []
        callback: Any = self._callback(topic, msgtype, holder)  # (bytes, MessageInfo) callback
        holder.append(self.create_subscription(cls, topic, callback, qos, raw=True))
        self.subscribed[topic] = msgtype
        self.subscriptions_by_topic[topic] = holder[0]

    def _report_matches(self) -> None:
        """Publish on RECORDER_STATUS how many publishers each subscription has matched (on change)."""
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

        matched = {t: int(sub.get_publisher_count()) for t, sub in self.subscriptions_by_topic.items()}
        if matched == self.matched:
            return
        self.matched = matched
        st = DiagnosticStatus(name=f"{self.get_namespace().rstrip('/')}/recorder", message="recording",
                              values=[KeyValue(key=t, value=str(n)) for t, n in sorted(matched.items())])
        msg = DiagnosticArray(status=[st])
        msg.header.stamp = self.get_clock().now().to_msg()
        self.pub_status.publish(msg)

    def _discover(self) -> None:
        """Subscribe to wanted (or, with all:=true, any) topics that have appeared."""
        for name, types in self.get_topic_names_and_types():
            if name in self.subscribed or name in self.dropped_types:
                continue
            if not (name in self.wanted or (self.record_all and name not in IGNORED_BY_ALL)):
                continue
            if len(types) != 1:
                self.get_logger().warning(f"not recording {name}: several types {types}")
                self.dropped_types.add(name)
                continue
            infos = self.get_publishers_info_by_topic(name)
            if not infos:
                continue
            self._subscribe(name, types[0], qos_for_offers(infos, self.depth))

    def _callback(self, topic: str, msgtype: str, holder: list[Any]) -> Callable[[bytes, Any], None]:
        def record(data: bytes, info: Any) -> None:
            wall = int(info.get("received_timestamp") or 0) or time.time_ns()
            pub = int(info.get("source_timestamp") or 0) or wall
            self.last_receive_ns = wall
            # sim time: the /clock time at receipt (0 before the first /clock, as rosbag2)
            log = self.get_clock().now().nanoseconds if self.sim_time else wall
            if not self.writer.has_topic(topic):
                self._add_topic(topic, msgtype)
            self.writer.write(topic, log, data, pub)
            if self.tf is not None:
                self.tf.on_message(topic, log, data, pub)

        def cb(data: bytes, info: Any) -> None:
            record(data, info)
            # Take what else is queued on this subscription now: one executor wait per batch
            # instead of per message, so a recorder that fell behind catches up.
            if not (holder and self.batch_take):
                return
            sub = holder[0]
            for _ in range(BATCH_TAKE):
                try:
                    with sub.handle:
                        taken = sub.handle.take_message(sub.msg_type, True)
                except Exception:  # an rclpy without this API: one message per wait
                    self.batch_take = False
                    break
                if taken is None:
                    break
                record(taken[0], taken[1])

        return cb

    def _add_topic(self, topic: str, msgtype: str) -> None:
        infos = [i for i in self.get_publishers_info_by_topic(topic) if i.topic_type == msgtype]
        profiles = [profile_from_qos(i.qos_profile) for i in infos]
        thash = ""
        for i in infos:
            h = str(i.topic_type_hash)
            if h.startswith("RIHS01_"):
                thash = h
                break
        try:
            msgdef = message_definition(msgtype)
        except BagError as exc:  # like rosbag2: record anyway, with an empty definition
            self.get_logger().error(f"{topic}: {exc}; its schema is left empty")
            msgdef = ("", "")
        self.writer.add_topic(topic, msgtype, offered_qos_profiles=profiles,
                              type_description_hash=thash or None, msgdef=msgdef)

    def finish(self) -> Path:
        """Close the bag, check that it stores every message written, and report it.

        Raises ``BagError`` when the file does not hold what was written (a lost chunk): the
        messages found in the file and in metadata.yaml are compared with the writer's per-topic
        counts (:func:`arm_supervisor.bagcheck.stored_problem`).
        """
        path = self.writer.close()
        written = {t.name: t.message_count for t in self.writer.topics()}
        problem = stored_problem(path, path / self.writer.file_name, written)
        if problem:
            raise BagError(f"{path}: {problem}")
        counts = ", ".join(f"{t.name} {t.message_count}" for t in self.writer.topics())
        print(f"bag written: {path} ({self.writer.message_count} messages: {counts or 'none'})",
              flush=True)
        return path


def drain(executor: Any, node: Any, limit: float = DRAIN_LIMIT) -> tuple[int, float]:
    """Take what the middleware still queues for us before closing (the recorder may lag under load).

    Spins until caught up -- two waits in a row (10 ms each) brought no message, or the last
    message taken was received less than 20 ms ago -- or ``limit`` seconds passed (publishers
    may keep publishing while the graph is torn down).
    """
    t0 = time.monotonic()
    n0 = node.writer.message_count
    empty = 0
    while time.monotonic() < t0 + limit and empty < 2:
        before, t_spin = node.writer.message_count, time.monotonic()
        try:
            executor.spin_once(timeout_sec=0.01)
        except Exception:  # context gone: nothing more to take
            break
        if node.writer.message_count == before:
            # empty only if it really waited (an overdue timer returns at once)
            empty += 1 if time.monotonic() - t_spin >= 0.008 else 0
            continue
        empty = 0
        if 0 <= time.time_ns() - node.last_receive_ns < 20_000_000:
            break
    return node.writer.message_count - n0, time.monotonic() - t0


def finalise(node: Recorder, executor: Any | None) -> int:
    """Drain, close and verify the bag; 0, or 1 when finalising failed or the bag lost messages."""
    if executor is not None:
        n, dt = drain(executor, node)
        node.get_logger().info(f"stop requested: took {n} queued messages in {dt:.2f} s")
    try:
        node.finish()
    except (BagError, OSError) as exc:
        print(f"error: finalising the bag: {exc}", file=sys.stderr, flush=True)
        return 1
    return 0


def _bad_output(exc: BaseException) -> int:
    """Report a bag that cannot be created (e.g. the output exists): ``error: <message>``; exit 2."""
    print(f"error: {exc}", file=sys.stderr)
    return 2


def _failed(exc: BaseException) -> int:
    """Report that recording failed (e.g. a full disk): ``error: recording failed: ...``; exit 1."""
    print(f"error: recording failed: {type(exc).__name__}: {exc}", file=sys.stderr)
    return 1


def _spin(_node: Recorder, executor: Any, stop: Any) -> int:
    """Record until SIGINT/SIGTERM; 1 when recording failed (e.g. a full disk: the bag is still closed)."""
    from rclpy.executors import ExternalShutdownException

    try:
        with contextlib.suppress(ExternalShutdownException):
            while not stop:
                executor.spin_once(timeout_sec=SPIN_SLICE)
    except Exception as exc:
        return _failed(exc)
    return 0


def _finish(node: Recorder, executor: Any, _stop: Any, status: int) -> int:
    """Drain, finalise and verify the bag (the context still valid); the worse of both statuses."""
    return max(status, finalise(node, executor))


def main(args: list[str] | None = None) -> int:
    """Run the recorder until SIGINT/SIGTERM, then finalise and verify the bag (``run_node``).

    The signal handler of :func:`arm_description.ros_common.run_node` only sets a
    :class:`~arm_description.ros_common.StopRequest`: the executor stops between two callbacks,
    never inside the writer (an exception raised from a signal handler lands wherever the main
    thread happens to be, e.g. inside the MCAP writer while it finishes a chunk).
    """
    from arm_description.ros_common import run_node

    return run_node("recorder", args, lambda _stop: Recorder(), spin=_spin, finish=_finish,
                    errors={BagError: _bad_output, Exception: _failed},
                    help=lambda: print_help("recorder", __doc__, parameters=PARAMETERS, bounds=BOUNDS,
                                            notes=NOTES))


if __name__ == "__main__":
    sys.exit(main())
