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
import os
import signal
import sys
import threading
import time
from collections import deque
from dataclasses import fields
from typing import Any

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import SetParametersResult
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from arm_description import interfaces as ifc
from arm_description import ros_common as rc
from arm_description.bounds import BoundError, check
from arm_description.cli_help import Computed, print_help, wants_help
from arm_description.messages import MessageError, joint_vector
from arm_description.ros_common import clock_qos, control_qos, joint_state, ns_to_time, time_to_ns

from .backend import BackendConfigError, BackendError, BackendUnavailable
from .bridge import Bridge
from .factory import BOUNDS, Settings, control_config, make_bridge
from .safety import State

#: the stream topics the bridge takes samples from, and the stream each feeds
STREAM_TOPICS = {ifc.REFERENCE: "reference", ifc.FEM_FEEDFORWARD: "fem", ifc.DBM_FEEDFORWARD: "dbm",
                 ifc.COMMAND: "command"}
#: parameters that may change between runs (while inactive); every other one is fixed at start
RUN_PARAMETERS = ("control", "feedforward", "kp", "ki")

EXIT_LOOP_FAILED = 1
EXIT_BAD_PARAMS = 2
EXIT_BACKEND_UNAVAILABLE = 3  # also: another bridge owns the arm
LOCKSTEP_T0_NS = 1_000_000_000  # lockstep time starts at 1 s (0 means "unset" to sim-time clocks)
#: how long a silent publisher of the bridge's topics may stay on the graph before the bridge refuses
#: to start (s): a bridge killed a moment ago stays there until its DDS lease (20 s) runs out
SILENT_PEER_WAIT = 25.0
#: how long to listen for another bridge before starting (s). With armlab's Fast DDS profile (every
#: armlab process runs with it: announcements every 0.5 s) an existing bridge was found 0.06 to 0.72 s
#: after start (20 trials, idle and at load 7); a participant on Fast DDS's default profile (every
#: 3 s) 0.01 to 2.74 s: use discovery_wait 3.5 beside such neighbours. Activation is refused while
#: another bridge is seen, whenever it is found.
DISCOVERY_WAIT = 1.5
#: real time: the cyclic garbage collector runs every this many samples, right after a sample (it
#: is disabled otherwise: a collection inside a sample stalled it by up to 20 ms at 250 Hz)
GC_EVERY = 50
#: the default watchdog: this long without a sample's values (2 samples at 25 Hz), then neutral
WATCHDOG_S = 0.08
BRIDGE_TOPICS = (ifc.JOINT_STATES, ifc.STATUS)
#: the node's parameters and their defaults, for ``daq_bridge --help`` (test/test_help.py checks them
#: against what :class:`DaqBridgeNode` declares)
PARAMETERS: dict[str, Any] = {
    **{f.name: list(v) if isinstance(v := getattr(Settings(), f.name), tuple) else v
       for f in fields(Settings) if f.name not in ("extra", "command_max_age")},
    "command_max_age": Computed("0.5/rate"), "watchdog_samples": Computed("max(2, 0.08*rate)"),
    "discovery_wait": DISCOVERY_WAIT,
    "max_samples": 0, "status_every": 25, "start_active": False, "realtime_priority": 50,
}


def _node_name(info: Any) -> str:
    """``/namespace/name`` of an endpoint's node ("a node not yet named" before discovery has it)."""
    if "_UNKNOWN_" in info.node_name:
        return "a node not yet named"
    return f"{info.node_namespace.rstrip('/')}/{info.node_name}"


class OtherBridge(RuntimeError):
    """Another bridge (a publisher of /joint_states or /arm/status) is on the graph."""


class StartInterrupted(RuntimeError):
    """A signal arrived while the node was still starting."""


class DaqBridgeNode(Node):
    """ROS shell: parameters, topics, services, the sample loop thread."""

    def __init__(self, stop: threading.Event | None = None, **kw: Any) -> None:
        """Declare parameters, build the bridge, check it is alone, open the backend.

        Bad parameters raise ParameterFailure or BackendConfigError (exit 2); another bridge on the
        graph raises :class:`OtherBridge` (exit 3); ``stop`` (set by a signal) ends the check early.
        A backend that cannot be opened leaves the node running inactive, reporting the error.
        """
        super().__init__("daq_bridge", **kw)
        d = Settings()

        def p(name: str, default: Any) -> Any:  # every knob with a bound is checked where it is declared
            return rc.declare(self, name, default, bound=BOUNDS.get(name))

        rate = float(p("rate", d.rate))
        self.settings = Settings(
            backend=p("backend", d.backend), plant=p("plant", d.plant),
            table2_model=p("table2_model", d.table2_model), timing=p("timing", d.timing),
            rate=rate, seed=int(p("seed", d.seed)),
            arm_file=p("arm_file", d.arm_file), channel_map_file=p("channel_map_file", ""),
            calibration_file=p("calibration_file", ""),
            initial_positions=tuple(p("initial_positions", list(d.initial_positions))),
            torque_constant=p("torque_constant", ""),
            supply_voltage=float(p("supply_voltage", 0.0)),
            pot_noise_volts=float(p("pot_noise_volts", d.pot_noise_volts)),
            coulomb=tuple(p("coulomb", list(d.coulomb))),
            dead_zone=tuple(p("dead_zone", list(d.dead_zone))),
            driver_tau=tuple(p("driver_tau", list(d.driver_tau))),
            input_delay=tuple(p("input_delay", list(d.input_delay))),
            physics_dt=float(p("physics_dt", d.physics_dt)),
            # default: 80 ms of samples (2 at the paper's 25 Hz, 20 at 250 Hz)
            watchdog_samples=int(p("watchdog_samples", max(d.watchdog_samples, round(WATCHDOG_S * rate)))),
            overrun_limit=int(p("overrun_limit", d.overrun_limit)),
            limit_margin_deg=float(p("limit_margin_deg", d.limit_margin_deg)),
            stop_time=tuple(p("stop_time", list(d.stop_time))),
            lockstep_timeout=float(p("lockstep_timeout", d.lockstep_timeout)),
            command_max_age=float(p("command_max_age", 0.5 / rate)),  # default: half a sample period
            control=str(p("control", d.control)), feedforward=str(p("feedforward", d.feedforward)),
            kp=tuple(float(v) for v in p("kp", list(d.kp))), ki=tuple(float(v) for v in p("ki", list(d.ki))),
            start_timeout=float(p("start_timeout", d.start_timeout)),
            labjack_ip=p("labjack_ip", ""), nidaqmx_device=p("nidaqmx_device", d.nidaqmx_device),
        )
        self.settings.rig = str(p("rig", d.rig))  # the simulated rig (arm_daq_bridge.rig)
        self.settings.rig_seed = int(p("rig_seed", d.rig_seed))
        self.discovery_wait = float(p("discovery_wait", DISCOVERY_WAIT))
        self.max_samples = int(p("max_samples", 0))
        self.status_every = int(p("status_every", 25))
        self.start_active = bool(p("start_active", False))
        #: real time: the sample loop thread asks for SCHED_FIFO at this priority (0: no; like
        #: ros2_control's update thread), refused without the privilege (a warning, then normal)
        self.realtime_priority = int(p("realtime_priority", 50))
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
        self.cmd_event = threading.Event()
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
        self.waiting_lockstep = False
        self.add_on_set_parameters_callback(self._on_set_parameters)
        for name, fn, locked in ((ifc.SRV_ACTIVATE, self._activate, False),
                                 (ifc.SRV_DEACTIVATE, self.bridge.deactivate, True),
                                 (ifc.SRV_ESTOP, self.bridge.estop, True),
                                 (ifc.SRV_RESET, self.bridge.reset, True)):
            self.create_service(Trigger, name, self._service(fn, locked))
        self.running = True
        self.stopping = threading.Event()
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
        out = []
        for topic in BRIDGE_TOPICS:
            infos = self.get_publishers_info_by_topic(topic)
            if len(infos) > own:
                names = sorted(_node_name(i) for i in infos)
                out.append(f"{topic} has {len(infos)} publisher(s) ({', '.join(names)})")
        return out

    def _check_alone(self, stop: threading.Event | None) -> None:
        """Refuse to start while another bridge is on the graph (two would both apply commands).

        Listen to /joint_states and /arm/status for ``discovery_wait`` s before publishing anything:
        a message from anyone is another live bridge (or a replay of one): OtherBridge. Publishers
        that stay silent are waited for, at most :data:`SILENT_PEER_WAIT` s, to leave the graph (a
        killed bridge stays in DDS discovery until its lease ends), then OtherBridge too.
        """
        heard: list[str] = []
        qos = control_qos()
        subs = [self.create_subscription(JointState, ifc.JOINT_STATES,
                                         lambda _m: heard.append(ifc.JOINT_STATES), qos),
                self.create_subscription(DiagnosticArray, ifc.STATUS,
                                         lambda _m: heard.append(ifc.STATUS), qos)]
        executor = SingleThreadedExecutor(context=self.context)
        executor.add_node(self)
        start = time.monotonic()
        said = False
        try:
            while True:
                executor.spin_once(timeout_sec=0.02)
                if stop is not None and stop.is_set():
                    raise StartInterrupted("interrupted while checking for another bridge")
                others = self._bridge_publishers()
                waited = time.monotonic() - start
                if heard and waited >= self.discovery_wait:  # (by then the graph knows its node's name)
                    raise OtherBridge(
                        f"another bridge is running: a message arrived on {heard[0]} ({'; '.join(others)}); "
                        "refusing to start (two bridges would both apply commands): stop it first")
                if waited < self.discovery_wait:
                    continue
                if not others:
                    return
                if waited > self.discovery_wait + SILENT_PEER_WAIT:
                    raise OtherBridge(
                        f"another bridge is on the graph: {'; '.join(others)}, silent for {waited:.0f} s; "
                        "refusing to start (two bridges would both apply commands): stop it first")
                if not said:
                    said = True
                    self.get_logger().warning(
                        f"{'; '.join(others)} but nothing is published: waiting up to {SILENT_PEER_WAIT:g} s "
                        "for it to leave the graph (a bridge killed moments ago stays until its DDS "
                        "lease ends)")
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
            return self.bridge.activate()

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
            self.cmd_event.set()  # wake a waiting lockstep loop so the state change takes effect
            return resp
        return handle

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """``control``, ``feedforward``, ``kp``, ``ki`` while inactive; every other parameter is fixed."""
        fixed = [p.name for p in params if p.name not in RUN_PARAMETERS]
        if fixed:
            return SetParametersResult(successful=False, reason=(
                f"{', '.join(fixed)}: fixed at start (restart the bridge); between runs only "
                f"{', '.join(RUN_PARAMETERS)} may change"))
        new = {p.name: p.value for p in params}
        s = self.settings
        try:
            trial = Settings(control=str(new.get("control", s.control)),
                             feedforward=str(new.get("feedforward", s.feedforward)),
                             kp=tuple(float(v) for v in new.get("kp", s.kp)),
                             ki=tuple(float(v) for v in new.get("ki", s.ki)))
            for key in ("kp", "ki"):
                for v in getattr(trial, key):
                    check(key, v, BOUNDS[key])
            cfg = control_config(trial)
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
        if self.waiting_lockstep and (self.bridge.ready() or self.bridge.state != State.ACTIVE):
            self.cmd_event.set()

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
                if len(msg.points) != 1:
                    raise MessageError(f"{ifc.REFERENCE}: one point per sample, got {len(msg.points)}")
                values = joint_vector(list(msg.joint_names), list(msg.points[0].positions), ifc.REFERENCE)
            except MessageError as exc:
                self.bridge._bad("reference", exc)
            else:
                self.bridge.submit_stream("reference", values, stamp)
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
        """Real time: SCHED_FIFO for the calling thread (``realtime_priority`` - ``below``), if permitted.

        The sample loop thread gets it, and the thread that runs the executor one step below: the
        loop needs the GIL that thread may hold, and a holder preempted by another process held the
        loop up (20 ms stalls at 250 Hz before).
        """
        prio = self.realtime_priority - below
        if self.realtime_priority <= 0 or prio <= 0 or not hasattr(os, "sched_setscheduler"):
            return
        try:
            os.sched_setscheduler(threading.get_native_id(), os.SCHED_FIFO, os.sched_param(prio))
            self.get_logger().info(f"{what}: SCHED_FIFO priority {prio}")
        except (PermissionError, OSError) as exc:
            self.get_logger().warning(f"{what}: SCHED_FIFO {prio} not permitted ({exc}); running at normal "
                                      "priority")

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
                stalled = self._await_first_values() if self.lockstep else False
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

    def _await_first_values(self) -> bool:
        """Lockstep, active, no stream value yet: wait for the first (wall clock, ``start_timeout``).

        Clients stream from the newest sample they saw as soon as the activation is answered
        (``move``, ``identify``), so the first values are on their way: the sample the stream
        begins with is stepped with them, whatever the machine's load. Returns True if none came
        within ``start_timeout`` s (the sample is then stepped with the watchdog, neutral), False at
        once when not waiting applies (inactive, stream begun, values in, shutting down).
        """
        end = time.monotonic() + self.settings.start_timeout
        while True:
            with self.lock:
                if (self.bridge.state != State.ACTIVE or self.bridge.controller.started
                        or self.bridge.ready() or self.stopping.is_set()):
                    self.waiting_lockstep = False
                    return False
                left = end - time.monotonic()
                if left <= 0:
                    self.waiting_lockstep = False
                    return True
                self.waiting_lockstep = True  # the stream callbacks (_wake) set cmd_event
                self.cmd_event.clear()
            self.cmd_event.wait(min(left, 0.1))

    def _one_sample(self, stamp: int, overrun: bool, stalled: bool = False) -> None:
        """Read, control, write, then publish the sample (docs/DESIGN.md section 7).

        ``stalled`` (lockstep): no stream began within ``start_timeout`` after the activation: the
        sample is written with the watchdog (neutral).
        """
        before = self.bridge.state
        t_io = time.perf_counter()
        with self.lock:
            self.cmd_event.clear()
            sample = self.bridge.sense(stamp) if not self.open_error else None
            self.waiting_lockstep = (self.lockstep and self.bridge.state == State.ACTIVE
                                     and self.bridge.controller.started)
            ready = self.bridge.ready()
        io = time.perf_counter() - t_io
        timeout = False
        if not self.open_error:
            if self.waiting_lockstep and not ready:
                # lockstep: step as soon as this sample's values are in (they are streamed ahead)
                end = time.monotonic() + self.settings.lockstep_timeout
                while True:
                    left = end - time.monotonic()
                    with self.lock:
                        ready = self.bridge.ready() or self.bridge.state != State.ACTIVE
                        if ready or left <= 0 or self.stopping.is_set():
                            break
                        self.cmd_event.clear()
                    self.cmd_event.wait(left)
                timeout = not ready
            timeout = timeout or stalled
            self.waiting_lockstep = False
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
        per = np.asarray(self.periods) if self.periods else np.zeros(1)
        io = np.asarray(self.io_times) if self.io_times else np.zeros(1)
        st = DiagnosticStatus()
        st.name = ifc.status_name(self.get_namespace())
        st.hardware_id = b.backend.describe()
        if self.open_error:
            st.level, st.message = DiagnosticStatus.ERROR, f"inactive: {self.open_error}"
        elif state == State.ESTOP:
            st.level, st.message = DiagnosticStatus.ERROR, f"estop: {reason}"
        elif state == State.WATCHDOG:
            st.level, st.message = DiagnosticStatus.WARN, f"watchdog: {reason}"
        else:
            st.level, st.message = DiagnosticStatus.OK, state.value
        values = {
            "state": state.value, "reason": reason, "backend": b.backend.describe(),
            "timing": self.settings.timing, "rate_hz": f"{self.settings.rate:g}",
            "torque_constant": b.arm.torque_constant, "supply_voltage": f"{b.arm.supply_voltage:g}",
            "period_p99_ms": f"{np.percentile(per, 99):.3f}", "period_max_ms": f"{per.max():.3f}",
            "io_mean_ms": f"{io.mean():.3f}", "io_max_ms": f"{io.max():.3f}",
            "overruns": str(self.overruns), "samples": str(c.samples), "commands": str(c.commands),
            "bad_commands": str(c.bad_commands), "ignored_commands": str(c.ignored_commands),
            "stale_commands": str(c.stale_commands),
            "watchdog_misses": str(c.watchdog_misses), "late_samples": str(c.late_samples),
            "waiting_samples": str(c.waiting_samples),
            "control": b.controller.config.control, "feedforward": b.controller.config.feedforward,
            "buffered": ",".join(f"{n}:{len(buf)}" for n, buf in b.controller.streams.items()
                                 if b.controller.uses(n)),
            "limit_clamps": str(c.limit_clamps),
            "io_errors": str(c.io_errors), "limits": ",".join(c.last_limits), "error": self.open_error,
        }
        values.update(self.rig_status)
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
        self.cmd_event.set()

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


def main(args: list[str] | None = None) -> int:
    """Entry point of ``daq_bridge``."""
    if wants_help(args):  # before rclpy.init: print the usage and the parameters, start nothing
        return print_help("daq_bridge", __doc__, parameters=PARAMETERS, bounds=BOUNDS)
    sys.setswitchinterval(0.0005)  # the sample loop thread waits at most this long for the GIL
    # The node handles SIGINT/SIGTERM itself: rclpy's handlers would shut the context down under
    # the running sample loop (publish -> RCLError "context is invalid" -> a spurious e-stop).
    try:
        rc.init_ros(args, "daq_bridge", signal_handler_options=SignalHandlerOptions.NO)
    except rc.ParameterFailure as exc:
        return exc.report()
    stop = threading.Event()
    received: list[str] = []

    def on_signal(signum: int, _frame: Any) -> None:
        received.append(signal.Signals(signum).name)
        stop.set()

    previous: dict[int, Any] = {}
    if threading.current_thread() is threading.main_thread():
        previous = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    node = None
    status = 0
    executors: list[SingleThreadedExecutor] = []
    try:
        try:
            with rc.parameter_errors("daq_bridge"):
                node = DaqBridgeNode(stop=stop)
        except rc.ParameterFailure as exc:
            status = exc.report()
            return status
        except OtherBridge as exc:
            print(f"error: daq_bridge: {exc}", file=sys.stderr, flush=True)
            status = EXIT_BACKEND_UNAVAILABLE
            return status
        except StartInterrupted:
            return status
        except (BackendError, ValueError, TypeError) as exc:
            if isinstance(exc, BackendUnavailable):
                raise
            print(f"error: {exc}", file=sys.stderr)
            status = EXIT_BAD_PARAMS
            return status
        executor = SingleThreadedExecutor()
        executors.append(executor)
        executor.add_node(node)
        node.realtime_thread("executor", below=1)
        while not stop.is_set() and rclpy.ok() and node.thread.is_alive():
            executor.spin_once(timeout_sec=0.1)
        if not stop.is_set() and node.max_samples:
            executor.spin_once(timeout_sec=0.2)  # flush the last messages
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        for ex in executors:  # before the context goes: its __del__ would then raise at exit
            ex.shutdown(timeout_sec=0)
        if node is not None:
            node.shutdown(received[0] if received else "shutdown")
            if node.open_error:
                status = EXIT_BACKEND_UNAVAILABLE
            elif node.loop_error:
                status = EXIT_LOOP_FAILED
            rc.flush_publishers(node, 2.0)  # a recorder behind a lockstep run still gets every sample
            node.destroy_node()
        rclpy.try_shutdown()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return status


if __name__ == "__main__":
    sys.exit(main())
