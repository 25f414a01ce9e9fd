"""Small rclpy helpers shared by armlab's nodes: QoS profiles, message conversion, parameter errors.

This is the only module of arm_description that imports rclpy; the maths modules do not.
"""

from __future__ import annotations

import contextlib
import re
import sys
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import yaml
from builtin_interfaces.msg import Time
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from .bounds import Bound, BoundError, check_value
from .interfaces import ns_to_stamp, stamp_to_ns, topic_kind
from .yamlload import safe_yaml

#: History depth of the control topics, in samples. A reliable keep-last writer keeps this many
#: samples for a reader that has not acknowledged them (a stalled recorder, a model node that fell
#: behind); older ones are gone. References, feedforward and commands are streamed ahead of the
#: bridge (up to the whole plan in lockstep), and the lockstep bridge then runs tens of times faster
#: than real time, so the depth is sized in samples, not seconds: 1000 samples are 40 s at the
#: paper's 25 Hz and 1 s at 1 kHz; a stall longer than the run's share of that loses samples, and
#: the graph's bag check (arm_supervisor.bagcheck) says so. (It was 10, then 100.)
CONTROL_DEPTH = 1000


def control_qos() -> QoSProfile:
    """Control topics: reliable, keep_last :data:`CONTROL_DEPTH`, volatile (docs/DESIGN.md section 2)."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=CONTROL_DEPTH,
                      reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)


def latched_qos() -> QoSProfile:
    """/arm/planned_trajectory: reliable, transient-local, depth 1."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def clock_qos() -> QoSProfile:
    """/clock in lockstep: reliable, keep_last :data:`CONTROL_DEPTH`, volatile.

    Best effort would drop lockstep ticks; a depth of 10 lost 8 samples (a 320 ms gap) to a
    recorder delayed on a loaded machine, so /clock keeps as many samples as the control topics.
    The nodes' own clocks subscribe depth 1, best effort (rclpy's TimeSource), which matches it.
    """
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=CONTROL_DEPTH,
                      reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)


def qos_for(topic: str) -> QoSProfile:
    """Return the QoS profile of one of armlab's topics (relative, or resolved in any namespace)."""
    kind = topic_kind(topic)
    return {"control": control_qos, "latched": latched_qos, "clock": clock_qos}[kind]()


def time_to_ns(t: Time) -> int:
    """Nanoseconds of a builtin_interfaces/Time."""
    return stamp_to_ns(t.sec, t.nanosec)


def ns_to_time(ns: int) -> Time:
    """builtin_interfaces/Time of nanoseconds."""
    sec, nsec = ns_to_stamp(ns)
    return Time(sec=sec, nanosec=nsec)


def joint_state(names: Sequence[str], stamp_ns: int, position: Sequence[float] = (),
                velocity: Sequence[float] = (), effort: Sequence[float] = ()):  # type: ignore[no-untyped-def]
    """Build a sensor_msgs/JointState."""
    from sensor_msgs.msg import JointState

    msg = JointState()
    msg.header.stamp = ns_to_time(stamp_ns)
    msg.name = list(names)
    msg.position = [float(x) for x in position]
    msg.velocity = [float(x) for x in velocity]
    msg.effort = [float(x) for x in effort]
    return msg


# --- parameter errors: one mechanism for every node's main ------------------------------------------

EXIT_BAD_PARAMS = 2
"""Exit status of a node started with bad parameters (the project's usage/data-error status)."""

_TYPE_MESSAGE = re.compile(
    r"Trying to set parameter '(?P<name>.*)' to '(?P<value>.*)' of type '(?P<got>\w+)', "
    r"expecting type '(?:Type\.)?(?P<want>\w+)'"
)


class ParameterFailure(Exception):
    """A node's parameters are unusable: ``str()`` is ``"<node>: <what was wrong>"``."""

    def __init__(self, node_name: str, what: str) -> None:
        """Record the node's name and a one-line description of the problem."""
        super().__init__(f"{node_name}: {what}")
        self.node_name = node_name
        self.what = what

    def report(self) -> int:
        """Print ``error: <node>: <what>`` on stderr; return the exit status (2) for main."""
        print(f"error: {self}", file=sys.stderr, flush=True)
        return EXIT_BAD_PARAMS


def params_files(args: Sequence[str]) -> list[str]:
    """Return the ``--params-file`` paths given in the ``--ros-args`` sections of ``args``."""
    files: list[str] = []
    in_ros = False
    it = iter(args)
    for token in it:
        if token == "--ros-args":
            in_ros = True
        elif token == "--":
            in_ros = False
        elif in_ros and token == "--params-file":
            path = next(it, None)
            if path is not None:
                files.append(path)
    return files


def _one_line(text: str) -> str:
    return " ".join(text.split())


def _yaml_problem(exc: yaml.YAMLError) -> str:
    if isinstance(exc, yaml.MarkedYAMLError) and exc.problem_mark is not None:
        mark = exc.problem_mark
        what = exc.problem or exc.context or "syntax error"
        return f"{_one_line(what)} at line {mark.line + 1}, column {mark.column + 1}"
    return _one_line(str(exc))


def _ros_structure_problem(data: Mapping[Any, Any], where: str = "") -> str | None:
    """Mirror rcl's rule: node-name keys nest mappings down to ``ros__parameters: {...}``."""
    for key, value in data.items():
        name = f"{where}{key}"
        if key == "ros__parameters":
            if value is not None and not isinstance(value, Mapping):
                return f"'{name}' must map parameter names to values, not {type(value).__name__}"
        elif isinstance(value, Mapping):
            problem = _ros_structure_problem(value, f"{name}.")
            if problem is not None:
                return problem
        else:
            return (f"'{name}' is a value outside any 'ros__parameters' section (expected "
                    f"'<node name>: {{ros__parameters: {{name: value}}}}')")
    return None


def check_params_file(path: str) -> str | None:
    """Return why rcl could not use ``path`` as a ``--params-file`` (one line), or None if it can."""
    p = Path(path)
    if not p.exists():
        return "no such file"
    if p.is_dir():
        return "is a directory, not a YAML file"
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        return f"cannot read it: {exc.strerror or exc}"
    except UnicodeDecodeError as exc:
        return f"not a text (UTF-8) file: {exc.reason} at byte {exc.start}"
    try:
        data = safe_yaml(text)
    except yaml.YAMLError as exc:
        return f"not valid YAML: {_yaml_problem(exc)}"
    if data is None:
        return None  # an empty file: rcl accepts it (no parameters)
    if not isinstance(data, Mapping):
        return (f"the YAML document is a {type(data).__name__}, expected a mapping "
                f"'<node name>: {{ros__parameters: {{name: value}}}}'")
    return _ros_structure_problem(data)


def _rcl_problem(message: str) -> str:
    """Shorten rcl's init error: drop the ``at /project/src/...`` source locations."""
    text = _one_line(message).removeprefix("failed to initialize rcl: ")
    return re.sub(r",? at /\S+:\d+", "", text).strip()


def init_ros(args: Sequence[str] | None, node_name: str, **init_kwargs: Any) -> None:
    """Check the ``--params-file`` files of ``args`` (default ``sys.argv``), then ``rclpy.init``.

    Raises ParameterFailure (naming the file and why, or rcl's reason) instead of the RCLError that
    rclpy.init raises on a params file or ``-p`` override that rcl cannot parse. ``init_kwargs`` go
    to rclpy.init (e.g. ``signal_handler_options``).
    """
    import rclpy
    from rclpy.impl.implementation_singleton import rclpy_implementation
    from rclpy.utilities import try_shutdown

    argv = list(sys.argv if args is None else args)
    for path in params_files(argv):
        problem = check_params_file(path)
        if problem is not None:
            raise ParameterFailure(node_name, f"--params-file {path}: {problem}")
    try:
        rclpy.init(args=argv, **init_kwargs)
    except rclpy_implementation.RCLError as exc:
        try_shutdown()
        raise ParameterFailure(node_name, f"bad ROS arguments: {_rcl_problem(str(exc))}") from None


def describe_parameter_error(exc: Exception) -> str:
    """One line for an rclpy parameter exception, naming the parameter (value and types if known)."""
    text = _one_line(str(exc))
    match = _TYPE_MESSAGE.search(text)
    if match is not None:
        got = match["got"].lower().replace("_", " ")
        want = match["want"].lower().replace("_", " ")
        return (f"parameter '{match['name']}' = '{match['value']}' is of type {got}, "
                f"expected type {want}")
    return f"bad parameter: {text}"


@contextlib.contextmanager
def parameter_errors(node_name: str) -> Iterator[None]:
    """Turn rclpy's parameter exceptions raised in the block into ParameterFailure.

    Use it around a node's construction (its declare_parameter calls)::

        with parameter_errors("servo"):
            node = ServoNode()
    """
    from rclpy.exceptions import ParameterException

    try:
        yield
    except ParameterException as exc:
        raise ParameterFailure(node_name, describe_parameter_error(exc)) from None


def declare(node: Any, name: str, default: Any, descriptor: Any = None, bound: Bound | None = None) -> Any:
    """``node.declare_parameter(name, default, descriptor).value``; ParameterFailure on a bad value.

    With ``bound`` (:class:`arm_description.bounds.Bound`) the value, or each element of a list,
    must be finite and inside it: else ParameterFailure naming the key and the allowed range
    (the node exits 2 before it publishes anything).
    """
    with parameter_errors(node.get_name()):
        if descriptor is None:
            value = node.declare_parameter(name, default).value
        else:
            value = node.declare_parameter(name, default, descriptor).value
    if bound is not None:
        try:
            check_value(name, value, {name: bound})
        except BoundError as exc:
            raise ParameterFailure(node.get_name(), str(exc)) from None
    return value


def flush_publishers(node: Any, timeout: float = 2.0) -> bool:
    """Wait until every reliable subscriber acknowledged what ``node`` published (at most ``timeout`` s).

    A reliable writer that is destroyed takes its unacknowledged samples along: a recorder a few
    hundred samples behind a lockstep run would lose the run's tail. Call before destroying the
    node; returns False if some subscriber had not caught up in time (or the context is gone).
    """
    from rclpy.duration import Duration

    end = time.monotonic() + max(0.0, timeout)
    ok = True
    for pub in list(node.publishers):
        left = max(0.0, end - time.monotonic())
        try:
            ok = bool(pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9)))) and ok
        except (Exception, KeyboardInterrupt):  # the context is gone, or a signal: stop waiting
            return False
    return ok


class StopRequest:
    """Set by the SIGINT/SIGTERM handler :func:`run_node` installs; spin loops look at it.

    The handler only records the signal (an exception raised from a signal handler lands wherever
    the main thread happens to be: inside a bag writer finishing a chunk, inside a service call),
    so a node's loop ends between callbacks and its shutdown runs with the ROS context still
    valid. ``reason`` is the signal's name ("SIGINT", "SIGTERM") or None; ``bool(stop)`` is
    whether a stop was requested. :meth:`set` also lets a node end its own spin (e.g. a bridge
    whose sample loop ended).
    """

    def __init__(self) -> None:
        """No stop requested yet."""
        import threading

        self._event = threading.Event()
        self.reason: str | None = None

    def __call__(self, signum: int, _frame: Any) -> None:
        """Handle SIGINT/SIGTERM: remember the first signal, request the stop."""
        import signal

        if self.reason is None:
            self.reason = signal.Signals(signum).name
        self._event.set()

    def set(self, reason: str | None = None) -> None:
        """Request the stop from code (``reason`` recorded unless a signal came first)."""
        if self.reason is None:
            self.reason = reason
        self._event.set()

    def is_set(self) -> bool:
        """Whether a stop was requested."""
        return self._event.is_set()

    def wait(self, timeout: float | None = None) -> bool:
        """Block until the stop is requested or ``timeout`` s passed; whether it was requested."""
        return self._event.wait(timeout)

    def __bool__(self) -> bool:
        """Return :meth:`is_set`."""
        return self._event.is_set()


#: How long one executor wait lasts in :func:`spin_until_stopped`: the longest a stop request
#: waits before the loop sees it.
SPIN_SLICE = 0.1


def spin_until_stopped(node: Any, executor: Any, stop: StopRequest) -> int:
    """Spin (the default of :func:`run_node`): callbacks until a stop request or rclpy shuts down."""
    import rclpy

    while not stop and rclpy.ok():
        executor.spin_once(timeout_sec=SPIN_SLICE)
    return 0


def run_node(node_name: str, args: Sequence[str] | None, make_node: Any, *,
             help: Any = None, spin: Any = None, finish: Any = None,
             errors: Mapping[type[BaseException], int | Callable[[BaseException], int]] | None = None,
             executor_factory: Any = None) -> int:
    """Every armlab node's ``main()``: help, init, build, spin, clean shutdown; returns the exit status.

    The shape of ros2/demos' executables, once for every node:

    1. ``--help``/``-h`` among ``args`` (default ``sys.argv``): ``help()`` and its status, before
       ``rclpy.init`` (nothing starts, nothing is written).
    2. SIGINT and SIGTERM are handled here, one way for every node: the handler sets a
       :class:`StopRequest` (rclpy's own handlers are off: they would shut the context down under
       the node's shutdown and lose what it still has to publish or write).
    3. ``init_ros`` (params files checked first), then ``make_node(stop)`` inside
       :func:`parameter_errors`: a bad ROS argument or parameter exits with its report (status 2,
       :class:`ParameterFailure`); an exception whose type is a key of ``errors`` (the first key
       it is an instance of) prints ``error: <node_name>: <message>`` and exits with that key's
       status, or, when the value is a callable, exits with what ``value(exception)`` returns (it
       reports the error itself, or says nothing).
    4. ``spin(node, executor, stop)`` (default :func:`spin_until_stopped`) in a
       ``SingleThreadedExecutor`` (or ``executor_factory()``); its return value is the status
       (None counts as 0). ``KeyboardInterrupt`` and ``ExternalShutdownException`` end it quietly.
    5. Always, with the context still valid: ``finish(node, executor, stop, status)`` (its return
       value, if not None, replaces the status), the executor shut down, the node destroyed,
       ``rclpy.try_shutdown()``, the previous signal handlers restored.

    A stop by signal exits 0 unless ``spin`` or ``finish`` say otherwise (the nodes' exit codes
    are documented in docs/RUNNING.md).
    """
    import signal
    import threading

    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions
    from rclpy.utilities import try_shutdown

    from .cli_help import wants_help

    if help is not None and wants_help(args):
        return int(help())
    stop = StopRequest()
    previous: dict[int, Any] = {}
    if threading.current_thread() is threading.main_thread():
        previous = {sig: signal.signal(sig, stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    node = None
    executor = None
    status = 0
    try:
        try:
            init_ros(args, node_name, signal_handler_options=SignalHandlerOptions.NO)
        except ParameterFailure as exc:
            return exc.report()
        try:
            with parameter_errors(node_name):
                node = make_node(stop)
        except ParameterFailure as exc:
            return exc.report()
        except tuple(errors or ()) as exc:
            code = next(c for t, c in (errors or {}).items() if isinstance(exc, t))
            if callable(code):
                return int(code(exc))
            print(f"error: {node_name}: {exc}", file=sys.stderr, flush=True)
            return code
        executor = executor_factory() if executor_factory is not None else SingleThreadedExecutor()
        executor.add_node(node)
        try:
            result = (spin or spin_until_stopped)(node, executor, stop)
            status = 0 if result is None else int(result)
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
    finally:
        try:
            if node is not None and finish is not None:
                result = finish(node, executor, stop, status)
                if result is not None:
                    status = int(result)
        finally:
            if executor is not None:  # before the context goes: its __del__ would raise at exit
                executor.shutdown(timeout_sec=0)
            if node is not None:
                node.destroy_node()
            try_shutdown()
            for sig, handler in previous.items():
                signal.signal(sig, handler)
    return status
