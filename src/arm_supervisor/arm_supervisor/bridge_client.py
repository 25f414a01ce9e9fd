"""The supervisor's side of the bridge conversation, shared by ``move`` and ``identify``.

:class:`BridgeClient` is the one place that talks to ``daq_bridge`` (docs/DESIGN.md sections 6
and 7): it follows ``/arm/status`` (state, control mode; an e-stop or watchdog while a run is on is
a failure), calls ``/arm/activate`` and ``/arm/deactivate`` (std_srvs/Trigger) with a timeout,
spins the node's executor, and lists the bridges on the graph (more than one is refused). The
parsing of a status message is ROS-free (:func:`status_values`). Exit statuses and the two error
types of the supervisor's executables live here too, so both speak the same way.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from typing import Any

from arm_description.interfaces import (
    JOINT_STATES,
    SRV_ACTIVATE,
    SRV_DEACTIVATE,
    STATUS,
    activated_from,
    stamp_to_ns,
)

__all__ = ["BAD_BRIDGE_STATES", "EXIT_FAILED", "EXIT_GOAL", "EXIT_INTERRUPTED", "EXIT_OK", "EXIT_USAGE",
           "SRV_ACTIVATE", "SRV_DEACTIVATE", "BridgeClient", "Interrupted", "RunFailure", "UsageError",
           "status_values"]

EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_GOAL, EXIT_INTERRUPTED = 0, 1, 2, 3, 130
#: bridge states that fail a run in progress
BAD_BRIDGE_STATES = ("estop", "watchdog")


def after_activation(newest_ns: int, message: str, period_ns: int) -> int:
    """Return the sample a stream starts after: the newest seen, or the one before the bridge's first.

    A lockstep bridge's activation answer names the first sample a stream may begin with
    (:func:`arm_description.interfaces.activated_from`); a client whose newest ``/joint_states`` is
    older (its backlog not yet taken) would otherwise stamp its first values for samples the bridge
    has stepped already.
    """
    first = activated_from(message)
    return newest_ns if first is None else max(newest_ns, first - period_ns)


class UsageError(ValueError):
    """A parameter or argument is malformed (exit 2)."""


class RunFailure(RuntimeError):
    """The run failed at runtime (exit 1)."""


class Interrupted(KeyboardInterrupt):
    """A stop was requested (SIGINT/SIGTERM via :class:`arm_description.ros_common.StopRequest`).

    Raised by :meth:`BridgeClient.spin` and :meth:`BridgeClient.spin_once` between callbacks, never
    from a signal handler; a KeyboardInterrupt, so that ``run_node`` ends the spin quietly and
    the executable's ``finish`` deactivates the bridge and chooses the exit status (130).
    """


def status_values(msg: Any) -> dict[str, str]:
    """Return the key/values of an /arm/status (diagnostic_msgs/DiagnosticArray) message, lower-cased."""
    out: dict[str, str] = {}
    for status in getattr(msg, "status", []):
        for kv in getattr(status, "values", []):
            out[str(kv.key)] = str(kv.value).strip().lower()
    return out


def matched_counts(msg: Any) -> dict[str, int]:
    """Return the recorder's report (``recorder/status``): topic -> publishers it matched (ints only)."""
    return {str(kv.key): int(kv.value) for status in getattr(msg, "status", [])
            for kv in getattr(status, "values", []) if str(kv.value).isdigit()}


class BridgeClient:
    """Status, services and spinning for one supervisor node (see the module docstring)."""

    def __init__(self, node: Any, service_timeout: float = 5.0,
                 on_state: Callable[[str], None] | None = None, stop: Any = None) -> None:
        """Subscribe to /arm/status, create the service clients and the executor.

        ``stop`` (a StopRequest, or anything whose truth says a stop was requested) makes
        :meth:`spin` and :meth:`spin_once` raise :class:`Interrupted`; the service calls still run.
        """
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.executors import SingleThreadedExecutor
        from std_srvs.srv import Trigger

        from arm_description.ros_common import control_qos

        self.node = node
        self.service_timeout = float(service_timeout)
        self.on_state = on_state
        self.stop = stop
        self.executor = SingleThreadedExecutor(context=node.context)
        self.executor.add_node(node)
        self._trigger = Trigger
        self.status_sub = node.create_subscription(DiagnosticArray, STATUS, self._on_status, control_qos())
        self.clients = {SRV_ACTIVATE: node.create_client(Trigger, SRV_ACTIVATE),
                        SRV_DEACTIVATE: node.create_client(Trigger, SRV_DEACTIVATE)}
        self.values: dict[str, str] = {}
        self.state: str | None = None
        self.control: str | None = None
        self.watching = False  # a run is on: an e-stop or watchdog fails it
        self.failure = ""
        #: stamp of the run's last sample (ns), set once the run is streamed: a watchdog the bridge
        #: reports at a later sample is its stream running out after the run, not a failure of it
        self.run_end_ns: int | None = None
        self.after_run = ""  # what the bridge did after the run's last sample, said once

    # ------------------------------------------------------------------ status
    def _on_status(self, msg: Any) -> None:
        self.update(status_values(msg), stamp_to_ns(msg.header.stamp.sec, msg.header.stamp.nanosec))

    def update(self, values: Mapping[str, str], stamp_ns: int | None = None) -> None:
        """Take one status message's values (the ROS-free part of the status callback).

        ``stamp_ns``: the status's header stamp, the bridge sample it was published at. A
        ``watchdog`` at a sample after :attr:`run_end_ns` does not fail the run: every sample of
        the run had its values; the bridge only ran out of stream before ``move`` (behind it,
        e.g. on a loaded machine in lockstep) deactivated it, and its outputs are neutral either way.
        An e-stop always fails it.
        """
        if not values:
            return
        self.values = dict(values)
        self.control = values.get("control", self.control)
        state = values.get("state")
        if state is None:
            return
        if state != self.state:
            self.state = state
            if self.on_state is not None:
                self.on_state(state)
        if state in BAD_BRIDGE_STATES and self.watching and not self.failure:
            end = self.run_end_ns
            if state != "watchdog" or end is None or stamp_ns is None or stamp_ns <= end:
                self.failure = f"the bridge reports {state!r} on {self.node.resolve_topic_name(STATUS)}"
            elif not self.after_run:
                reason = values.get("reason", "")
                self.after_run = (
                    f"the bridge went to 'watchdog' at {stamp_ns / 1e9:.3f} s, after the run's last sample "
                    f"({end / 1e9:.3f} s){': ' + reason if reason else ''}; its outputs are neutral from "
                    "then, every run sample had its reference")

    # ------------------------------------------------------------------ graph
    def services_missing(self) -> list[str]:
        """Return the bridge's services that do not answer yet."""
        return [f"the service {cli.service_name} (daq_bridge)" for cli in self.clients.values()
                if not cli.service_is_ready()]

    def extra_bridges(self) -> list[str]:
        """Describe the bridge topics with more than one publisher (empty with exactly one bridge)."""
        out = []
        for topic in (JOINT_STATES, STATUS):
            infos = self.node.get_publishers_info_by_topic(topic)
            if len(infos) > 1:
                names = sorted(f"{i.node_namespace.rstrip('/')}/{i.node_name}" for i in infos)
                out.append(f"{self.node.resolve_topic_name(topic)} has {len(infos)} publishers: "
                           f"{', '.join(names)}")
        return out

    def wait_ready(self, missing: Callable[[], list[str]], timeout: float, settle: float) -> float:
        """Spin until ``missing()`` stays empty for ``settle`` s; return the wait (s) or raise RunFailure.

        More than one bridge on the graph is refused (each would apply the run).
        """
        start = time.monotonic()
        while True:
            self.spin(0.1)
            left = missing()
            if not left:
                self.spin(settle)  # discovery between the other nodes runs in parallel: let it settle
                if not missing():
                    extra = self.extra_bridges()
                    if extra:
                        raise RunFailure(f"more than one bridge on the graph ({'; '.join(extra)}): refusing "
                                         "to run (each would apply it); stop all but one")
                    return time.monotonic() - start
            if time.monotonic() - start > timeout:
                raise RunFailure(f"the graph was not ready after {timeout:g} s; missing: " + "; ".join(left))

    # ------------------------------------------------------------------ spinning, services
    def check_stop(self) -> None:
        """Raise :class:`Interrupted` if a stop was requested."""
        if self.stop:
            raise Interrupted(getattr(self.stop, "reason", None) or "stop requested")

    def spin(self, seconds: float) -> None:
        """Process callbacks for about ``seconds`` (:class:`Interrupted` on a stop request)."""
        end = time.monotonic() + seconds
        while True:
            self.check_stop()
            left = end - time.monotonic()
            if left <= 0:
                break
            self.executor.spin_once(timeout_sec=min(left, 0.02))

    def catch_up(self, newest: Any, period: float, limit: float = 1.0) -> None:
        """Process the joint states already queued: until ``newest()`` is unchanged for half a period.

        Call it right after the activation, before the first stamps are chosen from the newest
        sample seen: on a loaded machine the client may be many samples behind the bridge (its
        /joint_states queued, not yet taken), and a stream that begins after a stale sample begins
        in the past (its first values arrive late and never apply). In lockstep the active bridge
        waits for the stream's first values, so the queue empties and the newest sample is the
        bridge's last; in real time new samples keep coming every period, and half a period without
        one means the queue is empty. At most ``limit`` s.
        """
        end = time.monotonic() + limit
        # lockstep: the active bridge waits for our first values, so a longer quiet costs only that
        # time (a client still taking a backlog under load can pause longer than half a period)
        quiet = 0.15 if self.values.get("timing") == "lockstep" else max(0.002, period / 2)
        last = newest()
        still = time.monotonic()
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=quiet / 4)
            now = newest()
            if now != last:
                last, still = now, time.monotonic()
            elif time.monotonic() - still >= quiet:
                break

    def spin_once(self, timeout: float = 0.02) -> None:
        """Process at most one callback (waiting at most ``timeout`` s; :class:`Interrupted` on a stop)."""
        self.check_stop()
        self.executor.spin_once(timeout_sec=timeout)

    def call(self, name: str, timeout: float | None = None) -> tuple[bool, str]:
        """Call the bridge's Trigger service ``name``; return (success, message)."""
        client = self.clients[name]
        if not client.service_is_ready():
            return False, f"{client.service_name} is not available"
        wait = self.service_timeout if timeout is None else timeout
        future = client.call_async(self._trigger.Request())
        end = time.monotonic() + wait
        while not future.done() and time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.02)
        if not future.done():
            return False, f"{client.service_name} did not answer within {wait:g} s"
        res = future.result()
        return bool(res.success), str(res.message)

    def activate(self) -> tuple[bool, str]:
        """Call /arm/activate."""
        return self.call(SRV_ACTIVATE)

    def deactivate(self, timeout: float | None = None) -> tuple[bool, str]:
        """Call /arm/deactivate."""
        return self.call(SRV_DEACTIVATE, timeout)
