"""``daq_bridge``: the node that owns the arm (thin shell around :mod:`arm_daq_bridge.bridge`).

Publishes /joint_states, /arm/status (diagnostic_msgs/DiagnosticArray; the same on /diagnostics,
where ROS tools look) and, in lockstep, /clock;
subscribes the streams /arm/reference, /arm/fem/feedforward, /arm/dbm/feedforward and /arm/command
(samples stamped with the time at which they apply, sent ahead: docs/DESIGN.md section 7); services
/arm/activate, /arm/deactivate, /arm/estop, /arm/reset (std_srvs/Trigger). Parameters: see
:class:`arm_daq_bridge.factory.Settings` and docs/DAQ.md; ``control`` (servo | open_loop | direct),
``feedforward`` (none | fem | dbm), ``kp``, ``ki`` may be set (``ros2 param set``) while inactive.

Each sample k: read, then the controller (:mod:`arm_daq_bridge.control`: the joint servo runs
here, in the sample loop) takes sample k's values from the stream buffers, then the write; then
/joint_states(t_k) is published. Nobody is waited for:
timing ``realtime``: a sample every 1/rate s of wall clock (absolute deadlines); a sample whose
values are not in by t_k holds the last ones (watchdog counting);
timing ``lockstep`` (simulated backend only): /clock = t_k; while active, a sample is stepped as
soon as its values are buffered (the plan is streamed ahead, so the simulation runs as fast as the
plant allows); values missing for the wall-clock ``lockstep_timeout`` -> watchdog (neutral);
inactive, it free-runs at wall pace.

Parameters with a safety meaning are finite and bounded (:data:`arm_daq_bridge.factory.BOUNDS`:
e.g. ``limit_margin_deg`` in [0, 20], ``rate`` in [2, 2000] Hz, ``watchdog_samples`` x period
<= 0.5 s, ``command_max_age`` in [0, 0.5] s, default half a period, ``kp``/``ki`` in [0, 1e5]).

One bridge per graph: before it opens the backend or publishes anything, the node listens for
``discovery_wait`` s (default 3.5) on /joint_states and /arm/status; another bridge there makes it
refuse to start (exit 3); activation is refused while another publisher of those topics exists.

Exit status: 0 normal shutdown; 1 the sample loop failed (logged, e-stop latched, outputs neutral);
2 bad parameters (message on stderr); 3 the backend could not be opened (missing driver, library
or device: the node ran inactive, reporting the error), or another bridge is on the graph.

Shutdown (SIGINT, SIGTERM, ``max_samples``): the node owns the signals (rclpy's own handlers,
which would invalidate the context under the running sample loop, are not installed). A signal
only requests the stop; then, in this order: the state is noted, the sample loop ends (no further
write), the outputs go neutral and the backend closes, the node is destroyed, rclpy shuts down.
"""

from __future__ import annotations

import contextlib
import gc
import sys
import threading
import time
from collections import deque
from typing import Any

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import SetParametersResult
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from arm_description import interfaces as ifc
from arm_description import ros_common as rc
from arm_description.bounds import BoundError
from arm_description.cli_help import print_help, wants_help
from arm_description.messages import MessageError, joint_vector, reference_sample
from arm_description.ros_common import clock_qos, control_qos, joint_state, ns_to_time, time_to_ns

from .backend import BackendConfigError, BackendError, BackendUnavailable
from .bridge import Bridge
from .factory import BOUNDS, make_bridge
from .lockstep import LockstepWaits
from .one_bridge import BRIDGE_TOPICS, OtherBridge, StartInterrupted, describe_publishers, wait_alone
from .parameters import PARAMETERS, RUN_PARAMETERS, read_settings, run_settings
from .realtime import sched_fifo
from .safety import State
from .status import status_report

#: the stream topics the bridge takes samples from, and the stream each feeds
STREAM_TOPICS = {ifc.REFERENCE: "reference", ifc.FEM_FEEDFORWARD: "fem", ifc.DBM_FEEDFORWARD: "dbm",
                 ifc.COMMAND: "command"}

EXIT_LOOP_FAILED = 1
EXIT_BAD_PARAMS = 2
EXIT_BACKEND_UNAVAILABLE = 3  # also: another bridge owns the arm
LOCKSTEP_T0_NS = 1_000_000_000  # lockstep time starts at 1 s (0 means "unset" to sim-time clocks)
#: real time: the cyclic garbage collector runs every this many samples, right after a sample (it
#: is disabled otherwise: a collection inside a sample stalled it by up to 20 ms at 250 Hz)
GC_EVERY = 50


class DaqBridgeNode(Node):
    """ROS shell: parameters, topics, services, the sample loop thread."""

    def __init__(self, stop: Any = None, **kw: Any) -> None:
        """Declare parameters, build the bridge, check it is alone, open the backend.

        Bad parameters raise ParameterFailure or BackendConfigError (exit 2); another bridge on the
        graph raises :class:`OtherBridge` (exit 3); ``stop`` (a StopRequest or threading.Event, set
        by a signal) ends the check early.
        A backend that cannot be opened leaves the node running inactive, reporting the error.
        """
        super().__init__("daq_bridge", **kw)

        def p(name: str, default: Any) -> Any:  # every knob with a bound is checked where it is declared
            return rc.declare(self, name, default, bound=BOUNDS.get(name))

        self.settings, knobs = read_settings(p)  # every default is in parameters.py
        self.discovery_wait: float = knobs["discovery_wait"]
        self.max_samples: int = knobs["max_samples"]
        self.status_every: int = knobs["status_every"]
        self.start_active: bool = knobs["start_active"]
        self.realtime_priority: int = knobs["realtime_priority"]  # SCHED_FIFO of the sample loop (0: no)
        self.bridge: Bridge = make_bridge(self.settings)  # raises BackendConfigError on bad params
        rig = getattr(self.bridge.backend, "rig", None)  # recorded in /arm/status (rig.yaml's digest)
        self.rig_status = {} if rig is None else {
            "rig": rig.name, "rig_seed": str(rig.seed), "rig_sha256": rig.sha256()}
        self.lockstep = self.settings.timing == "lockstep"
        self.period_ns = round(1e9 / self.settings.rate)
        self._check_alone(stop)  # before the backend is opened or anything is published
        self.open_error = ""
        try:
            self.bridge.open()
        except BackendError as exc:
            self.open_error = str(exc)
            self.get_logger().error(f"backend {self.settings.backend!r} unavailable, staying inactive: {exc}")
        self.lock = threading.RLock()
        self.stopping = threading.Event()
        self.waits = LockstepWaits(self.lock, self.bridge, self.stopping)
        self.periods: deque[float] = deque(maxlen=1000)
        self.io_times: deque[float] = deque(maxlen=1000)
        self.overruns = 0
        self.k = 0
        qos = control_qos()
        self.pub_js = self.create_publisher(JointState, ifc.JOINT_STATES, qos)
        self.pub_status = self.create_publisher(DiagnosticArray, ifc.STATUS, qos)
        self.pub_diag = self.create_publisher(DiagnosticArray, ifc.DIAGNOSTICS, qos)  # the ROS convention
        self.pub_clock = self.create_publisher(Clock, ifc.CLOCK, clock_qos()) if self.lockstep else None
        self._stream_subs: dict[str, Any] = {}
        self._sync_subscriptions()
        self.add_on_set_parameters_callback(self._on_set_parameters)
        for name, fn, locked in ((ifc.SRV_ACTIVATE, self._activate, False),
                                 (ifc.SRV_DEACTIVATE, self.bridge.deactivate, True),
                                 (ifc.SRV_ESTOP, self.bridge.estop, True),
                                 (ifc.SRV_RESET, self.bridge.reset, True)):
            self.create_service(Trigger, name, self._service(fn, locked))
        self.running = True
        self.stop_state: State | None = None  # the state when the stop was requested
        self.loop_error = ""
        self.thread = threading.Thread(target=self._loop, name="daq_bridge_loop", daemon=True)
        self.get_logger().info(
            f"daq_bridge: backend {self.bridge.backend.describe()}, timing {self.settings.timing}, "
            f"rate {self.settings.rate} Hz, K_m {self.bridge.arm.torque_constant}, "
            f"V_s {self.bridge.arm.supply_voltage} V")
        if rig is not None:
            self.get_logger().info(f"daq_bridge: rig {rig.name} (seed {rig.seed}, {rig.source}), "
                                   f"rig.yaml sha256 {self.rig_status['rig_sha256'][:12]}")
        self.thread.start()

    # ------------------------------------------------------------------ one bridge per graph
    def _bridge_publishers(self, own: int = 0) -> list[str]:
        """Return the nodes publishing the bridge's topics (one line each), ``own`` of ours left out."""
        # keyed by the resolved name (``/arm1/joint_states``) so that the messages name the topic
        return describe_publishers(
            {self.resolve_topic_name(t): self.get_publishers_info_by_topic(t) for t in BRIDGE_TOPICS}, own)

    def _check_alone(self, stop: Any) -> None:
        """Refuse to start while another bridge is on the graph (:func:`one_bridge.wait_alone`)."""
        heard: list[str] = []
        qos = control_qos()
        states, status = self.resolve_topic_name(ifc.JOINT_STATES), self.resolve_topic_name(ifc.STATUS)
        subs = [self.create_subscription(JointState, ifc.JOINT_STATES, lambda _m: heard.append(states), qos),
                self.create_subscription(DiagnosticArray, ifc.STATUS, lambda _m: heard.append(status), qos)]
        executor = SingleThreadedExecutor(context=self.context)
        executor.add_node(self)
        try:
            wait_alone(lambda: executor.spin_once(timeout_sec=0.02), self._bridge_publishers, heard,
                       self.discovery_wait, stop, self.get_logger().warning)
        finally:
            executor.remove_node(self)
            executor.shutdown(timeout_sec=0)
            for sub in subs:
                self.destroy_subscription(sub)

    def _activate(self) -> tuple[bool, str]:
        """Activation, refused while another bridge publishes the bridge's topics."""
        if self.open_error:
            return False, f"backend unavailable: {self.open_error}"
        # the graph query (milliseconds) runs without the sample loop's lock: at 250 Hz holding it
        # over the query made the loop overrun three samples in a row (an e-stop)
        others = self._bridge_publishers(own=1)
        if others:
            return False, f"another bridge is on the graph ({'; '.join(others)}): not activating"
        with self.lock:
            ok, msg = self.bridge.activate()
            if ok and self.lockstep and msg == "active":
                # The loop may be inside sample k (self.k) or just past it: k + 1 is the first sample
                # that can still wait for a stream's values (docs/DESIGN.md section 7).
                msg += ifc.ACTIVATED_FROM.format(stamp=self._stamp(self.k + 1, 0))
            return ok, msg

    # ------------------------------------------------------------------ callbacks
    def _service(self, fn: Any, locked: bool = True) -> Any:
        def handle(req: Trigger.Request, resp: Trigger.Response) -> Trigger.Response:
            if locked:
                with self.lock:
                    ok, msg = fn()
            else:  # fn takes the lock itself, for as short as it can
                ok, msg = fn()
            resp.success, resp.message = bool(ok), str(msg)
            self._publish_status()
            self.waits.wake(force=True)  # a waiting lockstep loop: the state change takes effect
            return resp
        return handle

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """``control``, ``feedforward``, ``kp``, ``ki`` while inactive; every other parameter is fixed."""
        try:
            trial, cfg = run_settings(self.settings, {p.name: p.value for p in params})
        except (BackendConfigError, BoundError, ValueError, TypeError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        with self.lock:
            ok, msg = self.bridge.configure(cfg)
            if ok:
                for key in RUN_PARAMETERS:
                    setattr(self.settings, key, getattr(trial, key))
        if ok:
            self._sync_subscriptions()
            self.get_logger().info(f"now {msg}")
        return SetParametersResult(successful=ok, reason="" if ok else msg)

    def _sync_subscriptions(self) -> None:
        """Subscribe to the streams the controller uses, and only those (no work for the others)."""
        qos = control_qos()
        for topic, stream in STREAM_TOPICS.items():
            used = self.bridge.controller.uses(stream)
            if used and stream not in self._stream_subs:
                if stream == "reference":
                    sub = self.create_subscription(JointTrajectory, topic, self._on_reference, qos)
                elif stream == "command":
                    sub = self.create_subscription(JointState, topic, self._on_command, qos)
                else:
                    sub = self.create_subscription(JointState, topic, self._on_feedforward(stream), qos)
                self._stream_subs[stream] = sub
            elif not used and stream in self._stream_subs:
                self.destroy_subscription(self._stream_subs.pop(stream))

    def _wake(self) -> None:
        """Wake a lockstep loop waiting for the current sample's values once they are in."""
        self.waits.wake()

    def _on_command(self, msg: JointState) -> None:
        if not self.bridge.controller.uses("command"):
            return
        stamp = time_to_ns(msg.header.stamp)
        with self.lock:
            self.bridge.submit(list(msg.name), list(msg.effort), stamp)
            self._wake()

    def _on_reference(self, msg: JointTrajectory) -> None:
        if not self.bridge.controller.uses("reference"):
            return
        stamp = time_to_ns(msg.header.stamp)
        with self.lock:
            try:
                values = reference_sample(msg.joint_names, msg.points, ifc.REFERENCE, ("positions",))
            except MessageError as exc:
                self.bridge._bad("reference", exc)
            else:
                self.bridge.submit_stream("reference", values.positions, stamp)
            self._wake()

    def _on_feedforward(self, stream: str) -> Any:
        topic = ifc.FEM_FEEDFORWARD if stream == "fem" else ifc.DBM_FEEDFORWARD

        def cb(msg: JointState) -> None:
            if not self.bridge.controller.uses(stream):
                return
            stamp = time_to_ns(msg.header.stamp)
            with self.lock:
                try:
                    values = joint_vector(list(msg.name), list(msg.effort), topic)
                except MessageError as exc:
                    self.bridge._bad(stream, exc)
                else:
                    self.bridge.submit_stream(stream, values, stamp)
                self._wake()
        return cb

    # ------------------------------------------------------------------ loop
    def _stamp(self, k: int, t0_ns: int) -> int:
        return (LOCKSTEP_T0_NS if self.lockstep else t0_ns) + k * self.period_ns

    def _wait_for_graph(self, timeout: float = 30.0) -> None:
        """start_active: wait for a /joint_states subscriber and a publisher of each stream used, activate."""
        end = time.monotonic() + timeout
        topics = [t for t, stream in STREAM_TOPICS.items() if self.bridge.controller.uses(stream)]
        while self.running and time.monotonic() < end:
            if self.count_subscribers(ifc.JOINT_STATES) > 0 and all(self.count_publishers(t) for t in topics):
                break
            time.sleep(0.02)
        if self.stopping.wait(0.2):  # let the matched endpoints finish their handshake
            return
        _ok, msg = self._activate()
        self.get_logger().info(f"start_active: {msg}")

    def realtime_thread(self, what: str = "sample loop", below: int = 0) -> None:
        """SCHED_FIFO for this thread at ``realtime_priority`` - ``below``, if permitted (realtime.py)."""
        ok, text = sched_fifo(self.realtime_priority, below, what)
        if text:
            (self.get_logger().info if ok else self.get_logger().warning)(text)

    def _loop(self) -> None:
        self.realtime_thread()
        gc.freeze()  # what start-up allocated is never scanned again: shorter collector pauses
        if not self.lockstep:  # the collector runs between samples (below), never inside one
            gc.disable()
        if self.start_active and not self.open_error:
            self._wait_for_graph()
        t0 = time.monotonic_ns()
        t0_wall = time.time_ns()
        last_start = None
        try:
            while self.running and rclpy.ok(context=self.context):
                deadline = t0 + self.k * self.period_ns
                # lockstep runs at simulation speed once a stream has begun (or its samples are in);
                # right after activation, before any, it waits for them (a sample stepped at wall pace
                # meanwhile could be the stream's first one, arriving late on a loaded machine)
                stalled = self.waits.first_values(self.settings.start_timeout) if self.lockstep else False
                now = time.monotonic_ns()
                waiting_active = (self.lockstep and self.bridge.state == State.ACTIVE
                                  and (self.bridge.controller.started or self.bridge.ready() or stalled))
                if not waiting_active and now < deadline:
                    if self.stopping.wait((deadline - now) / 1e9):
                        break  # shutdown requested: no further sample
                elif waiting_active:
                    t0 = time.monotonic_ns() - self.k * self.period_ns  # lockstep: wall pace restarts
                start = time.monotonic_ns()
                overrun = (not self.lockstep) and start - deadline > self.period_ns // 2
                if overrun:
                    self.overruns += 1
                if last_start is not None:
                    self.periods.append((start - last_start) / 1e6)
                last_start = start
                self._one_sample(self._stamp(self.k, t0_wall), overrun, stalled)
                self.k += 1
                if not self.lockstep and self.k % GC_EVERY == 0:
                    gc.collect(1)  # right after a sample: the young generations, ~0.1 ms
                if self.max_samples and self.k >= self.max_samples:
                    break
        except Exception as exc:
            if self.stopping.is_set() or not self.context.ok():
                # the process is shutting down (e.g. the context went away under a publish): not a fault
                self.get_logger().info(f"sample loop stopped by shutdown ({type(exc).__name__})")
            else:
                self.loop_error = repr(exc)
                self.get_logger().error(f"sample loop failed: {exc!r}")
                with self.lock:
                    self.bridge.estop(f"sample loop failed: {exc!r}")
        finally:
            with self.lock:
                if self.stop_state is None:
                    self.stop_state = self.bridge.state
                self.bridge.deactivate()

    def _one_sample(self, stamp: int, overrun: bool, stalled: bool = False) -> None:
        """Read, control, write, then publish the sample (docs/DESIGN.md section 7).

        ``stalled`` (lockstep): no stream began within ``start_timeout`` after the activation: the
        sample is written with the watchdog (neutral).
        """
        before = self.bridge.state
        t_io = time.perf_counter()
        with self.lock:
            self.waits.event.clear()
            sample = self.bridge.sense(stamp) if not self.open_error else None
            streaming = (self.lockstep and self.bridge.state == State.ACTIVE
                         and self.bridge.controller.started)
            ready = self.bridge.ready()
        io = time.perf_counter() - t_io
        timeout = False
        if not self.open_error:
            if streaming and not ready:
                # lockstep: step as soon as this sample's values are in (they are streamed ahead)
                timeout = self.waits.sample_values(self.settings.lockstep_timeout)
            timeout = timeout or stalled
            t_io = time.perf_counter()
            with self.lock:
                if self.stopping.is_set():
                    return  # shutdown requested: no further write (shutdown() sets the outputs neutral)
                self.bridge.actuate(timeout=timeout and self.bridge.state == State.ACTIVE, overrun=overrun)
            io += time.perf_counter() - t_io
        if self.pub_clock is not None:
            self.pub_clock.publish(Clock(clock=ns_to_time(stamp)))
        if sample is not None:
            self.pub_js.publish(joint_state(ifc.JOINT_NAMES, stamp, sample.position.tolist(),
                                            sample.velocity.tolist(), sample.effort.tolist()))
        self.io_times.append(io * 1e3)
        changed = self.bridge.state != before
        if changed:
            self.get_logger().warning(
                f"state {before.value} -> {self.bridge.state.value}: {self.bridge.safety.reason}")
        if changed or (self.status_every > 0 and self.k % self.status_every == 0):
            self._publish_status()

    def _publish_status(self) -> None:
        with self.lock:
            b = self.bridge
            state = b.state
            c = b.counters
            reason = b.safety.reason
        level, message, values = status_report(b, state, c, reason, self.settings, self.periods,
                                               self.io_times, self.overruns, self.open_error,
                                               self.rig_status)
        st = DiagnosticStatus()
        st.name = ifc.status_name(self.get_namespace())
        st.hardware_id = b.backend.describe()
        levels = {"OK": DiagnosticStatus.OK, "WARN": DiagnosticStatus.WARN}
        st.level = levels.get(level, DiagnosticStatus.ERROR)
        st.message = message
        st.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        msg = DiagnosticArray()
        msg.header.stamp = ns_to_time(b.stamp_ns)
        msg.status = [st]
        with contextlib.suppress(Exception):
            self.pub_status.publish(msg)
            self.pub_diag.publish(msg)

    def request_stop(self) -> None:
        """Note the current state and ask the sample loop to stop (it writes nothing more)."""
        with self.lock:
            if self.stop_state is None:
                self.stop_state = self.bridge.state
            self.running = False
            self.stopping.set()
            self.waits.wake(force=True)

    def shutdown(self, reason: str = "shutdown") -> None:
        """Stop the sample loop first, then set the outputs neutral and close the backend; log it."""
        self.request_stop()
        if self.thread.is_alive():
            self.thread.join(timeout=5.0)
        if self.thread.is_alive():
            self.get_logger().error("the sample loop did not stop within 5 s; outputs neutral anyway")
        with self.lock:
            state = self.stop_state.value if self.stop_state is not None else self.bridge.state.value
            try:
                self.bridge.deactivate()
            finally:
                self.bridge.close()
            last = np.asarray(getattr(self.bridge.backend, "last_u", self.bridge.applied), dtype=float)
        print(f"daq_bridge: {reason}: sample loop stopped, outputs neutral (last output u = "
              f"{[round(float(v), 6) for v in last]}), backend closed (state was {state})", flush=True)


def _bad_settings(exc: BaseException) -> int:
    """Report a bad setting found while building the bridge (``error: <message>``); exit 2."""
    if isinstance(exc, BackendUnavailable):  # not a setting: as before, not caught here
        raise exc
    print(f"error: {exc}", file=sys.stderr, flush=True)
    return EXIT_BAD_PARAMS


def _spin(node: DaqBridgeNode, executor: Any, stop: rc.StopRequest) -> None:
    """Callbacks until a signal, rclpy's shutdown or the end of the sample loop (``max_samples``)."""
    node.realtime_thread("executor", below=1)
    while not stop and rclpy.ok() and node.thread.is_alive():
        executor.spin_once(timeout_sec=0.1)
    if not stop and node.max_samples:
        executor.spin_once(timeout_sec=0.2)  # flush the last messages


def _finish(node: DaqBridgeNode, _executor: Any, stop: rc.StopRequest, _status: int) -> int | None:
    """Loop stopped, outputs neutral, backend closed; every sample acknowledged; the exit status."""
    node.shutdown(stop.reason or "shutdown")
    status = None
    if node.open_error:
        status = EXIT_BACKEND_UNAVAILABLE
    elif node.loop_error:
        status = EXIT_LOOP_FAILED
    rc.flush_publishers(node, 2.0)  # a recorder behind a lockstep run still gets every sample
    return status


def main(args: list[str] | None = None) -> int:
    """Entry point of ``daq_bridge`` (:func:`arm_description.ros_common.run_node`)."""
    if not wants_help(args):
        sys.setswitchinterval(0.0005)  # the sample loop thread waits at most this long for the GIL
    # run_node handles SIGINT/SIGTERM itself: rclpy's handlers would shut the context down under
    # the running sample loop (publish -> RCLError "context is invalid" -> a spurious e-stop).
    return rc.run_node(
        "daq_bridge", args, lambda stop: DaqBridgeNode(stop=stop),
        help=lambda: print_help("daq_bridge", __doc__, parameters=PARAMETERS, bounds=BOUNDS),
        spin=_spin, finish=_finish,
        errors={OtherBridge: EXIT_BACKEND_UNAVAILABLE, StartInterrupted: lambda _exc: 0,
                BackendError: _bad_settings, ValueError: _bad_settings, TypeError: _bad_settings})


if __name__ == "__main__":
    sys.exit(main())
