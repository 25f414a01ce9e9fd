"""``ros2 run arm_supervisor move``: plan a move, stream it sample by sample, hold, summarise.

The paper's move of section 6 by default. In order:

1. plan (:func:`arm_supervisor.supervisor.plan_move`): an unreachable pose, a joint-limit, speed
   limit or motor-speed violation is refused before anything moves (``error: ...``, exit 2);
2. wait until the graph is up and matched (timeout ``wait_timeout``, then a clear error listing what
   is missing, exit 1; more than one publisher of ``/joint_states`` or ``/arm/status``, i.e. more
   than one bridge, is refused, exit 1): the bridge publishes ``/joint_states``, its services
   ``/arm/activate`` and ``/arm/deactivate`` answer, its ``/arm/status`` says it applies its servo
   (``control`` servo or open_loop; direct input is refused, exit 1), the model nodes publish their
   feedforward, and ``/arm/reference`` has the expected number of matched subscribers (bridge +
   model nodes + recorder);
3. check that the arm is at the planned start (``start_tolerance_deg``; exit 2 otherwise);
4. publish ``/arm/planned_trajectory`` (latched); probe the model nodes: publish the start
   reference for one sample and wait until every model node answers it (the DBM node inverts the
   plan first), so that no reference of the run goes unanswered;
5. call ``/arm/activate``; the run's first sample is two samples after the newest ``/joint_states``;
6. stream the run ahead of the bridge (docs/DESIGN.md section 7): every ``/arm/reference`` point is
   stamped with the bridge sample at which it applies (hold the start ``hold_start`` s, the N
   planned samples, hold the goal ``hold_goal`` s), each published once ``lookahead`` s before its
   stamp (at most :data:`arm_description.ros_common.CONTROL_DEPTH` / 2 samples ahead: the topics'
   depth); each ``/joint_states`` tops the stream up and is recorded; progress is printed. The
   bridge's servo applies them at their samples without waiting for anybody;
7. call ``/arm/deactivate``, print the summary (tracking RMS and max per joint, end-effector position
   and pitch error at the goal by FK of the last measured angles), write it as JSON
   (``summary_file``).

A watchdog fails the run (exit 1) when ``/joint_states`` stop for ``joint_state_timeout`` s or the
bridge reports an e-stop or watchdog state on ``/arm/status``. Exit status: 0 done and within
``goal_tolerance_mm`` / ``goal_tolerance_deg``; 1 runtime failure (graph not ready, activation
refused, bridge died or stopped, e-stop); 2 bad parameters, refused plan, arm not at the start;
3 completed but outside the goal tolerance; 130 interrupted (SIGINT/SIGTERM).

Arguments (override the ROS parameters of the same meaning): ``--start X Y Z``, ``--start-pitch DEG``,
``--goal X Y Z``, ``--goal-pitch DEG``, ``--duration S``, ``--law cubic|quintic|septic``,
``--elbow up|down``, ``--space joint|task``, ``--trajectory FILE``, ``--from-current``,
``--hold-start S``, ``--hold-goal S``, ``--wait-timeout S``, ``--lookahead S``, ``--summary FILE``.
"""

from __future__ import annotations

import math
import signal
import sys
import time
from dataclasses import replace
from typing import Any

import numpy as np
import rclpy
from builtin_interfaces.msg import Duration
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from arm_description import kinematics as kin
from arm_description.cli_help import print_help, wants_help
from arm_description.interfaces import JOINT_NAMES, JOINT_STATES, PLANNED_TRAJECTORY, REFERENCE, STATUS
from arm_description.messages import MessageError, joint_vector
from arm_description.params import ArmParams, ParameterError, load_arm
from arm_description.ros_common import (
    CONTROL_DEPTH,
    ParameterFailure,
    control_qos,
    flush_publishers,
    init_ros,
    latched_qos,
    ns_to_time,
    parameter_errors,
    time_to_ns,
)
from arm_description.trajectory import PlanError, Trajectory, plan_joint

from .bridge_client import (
    EXIT_FAILED,
    EXIT_GOAL,
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_USAGE,
    SRV_ACTIVATE,
    BridgeClient,
    RunFailure,
    UsageError,
)
from .move_config import BOUNDS, MODEL_TOPICS, PARAMETERS, MoveConfig, argument_parser, build_config
from .supervisor import (
    MoveSequencer,
    ReferencePoint,
    Summary,
    check_motor_speeds,
    plan_move,
    start_error,
    summarise,
    write_summary,
)

#: real time: references streamed per /joint_states beyond the one that keeps the window full
RAMP = 3
#: lockstep: at most this many per /joint_states (the window fills 24 samples per simulated sample:
#: far ahead of the bridge; a burst of the whole run over a network link once lost a reference to
#: UDP and the bridge waited for its retransmission past the lockstep timeout)
RAMP_LOCKSTEP = 25


def reference_message(point: ReferencePoint, stamp_ns: int) -> JointTrajectory:
    """Build the /arm/reference message of one sample: exactly one point, stamped t_k."""
    msg = JointTrajectory()
    msg.header.stamp = ns_to_time(stamp_ns)
    msg.joint_names = list(JOINT_NAMES)
    msg.points = [_point(point.positions, point.velocities, point.accelerations, point.time_from_start)]
    return msg


def planned_message(traj: Trajectory, stamp_ns: int) -> JointTrajectory:
    """/arm/planned_trajectory: every planned sample with positions, velocities, accelerations, time."""
    msg = JointTrajectory()
    msg.header.stamp = ns_to_time(stamp_ns)
    msg.joint_names = list(traj.joint_names)
    t0 = float(traj.t[0])
    msg.points = [_point(traj.q[k], traj.qd[k], traj.qdd[k], float(traj.t[k]) - t0)
                  for k in range(traj.n_samples)]
    return msg


def _point(q: Any, qd: Any, qdd: Any, t: float) -> JointTrajectoryPoint:
    pt = JointTrajectoryPoint()
    pt.positions = [float(v) for v in q]
    pt.velocities = [float(v) for v in qd]
    pt.accelerations = [float(v) for v in qdd]
    ns = max(0, round(t * 1e9))
    pt.time_from_start = Duration(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
    return pt


# ---------------------------------------------------------------------------- the run


class MoveRun:
    """One run through the graph (see the module docstring); :meth:`run` returns the exit status."""

    def __init__(self, node: Node, cfg: MoveConfig, arm: ArmParams, traj: Trajectory | None) -> None:
        """Create publishers, subscriptions and clients (nothing is published yet)."""
        self.node = node
        self.cfg = cfg
        self.arm = arm
        self.traj = traj
        self.log = node.get_logger()
        self.client = BridgeClient(node, cfg.service_timeout, on_state=self._on_state)
        qos = control_qos()
        self.ref_pub = node.create_publisher(JointTrajectory, REFERENCE, qos)
        self.plan_pub = node.create_publisher(JointTrajectory, PLANNED_TRAJECTORY, latched_qos())
        self.js_sub = node.create_subscription(JointState, JOINT_STATES, self.on_joint_states, qos)
        self.phase = "wait"  # wait -> probe -> pre -> run -> done
        self.model_last: dict[str, int] = {}
        for m in cfg.models:
            node.create_subscription(JointState, MODEL_TOPICS[m], self._on_model(m), qos)
        self.probe_stamp: int | None = None
        self.probe_wall = 0.0
        self.last_ref_stamp: int | None = None
        self.last_ref_wall = 0.0
        self.streamed = 0  # references published for the run
        self.last_js: tuple[int, np.ndarray] | None = None
        self.last_js_wall = 0.0
        self.bad_js = 0
        self._failure = ""
        self.seq: MoveSequencer | None = None
        self.next_progress = 0.0
        self.activated = False
        self.code: int | None = None  # the exit status once the summary is out

    # -------------------------------------------------------------- callbacks
    @property
    def failure(self) -> str:
        """Return why the run failed ('' while it has not): ours, or the bridge's state."""
        return self._failure or self.client.failure

    @failure.setter
    def failure(self, why: str) -> None:
        self._failure = why

    @property
    def bridge_control(self) -> str | None:
        """Return the bridge's ``control`` as its /arm/status says."""
        return self.client.control

    def _on_state(self, state: str) -> None:
        if self.phase in ("pre", "run"):
            self.say(f"bridge state: {state}")

    def on_joint_states(self, msg: JointState) -> None:
        """Record one sample and top the reference stream up (the runtime protocol, step 6)."""
        stamp = time_to_ns(msg.header.stamp)
        try:
            theta = np.array(joint_vector(list(msg.name), list(msg.position), JOINT_STATES))
        except MessageError as exc:
            self.bad_js += 1
            self.log.warning(f"ignoring a malformed joint state: {exc}", throttle_duration_sec=2.0)
            return
        if self.last_js is not None and stamp <= self.last_js[0]:
            return
        self.last_js = (stamp, theta)
        self.last_js_wall = time.monotonic()
        if self.phase == "probe":
            if self.probe_stamp is None or time.monotonic() - self.probe_wall > self.cfg.probe_interval:
                assert self.seq is not None
                self._publish(self.seq.point(0), stamp)
                self.probe_stamp, self.probe_wall = stamp, time.monotonic()
            return
        if self.phase == "run":
            assert self.seq is not None
            self.stream(stamp)
            point = self.seq.on_sample(stamp, theta)
            if point is not None:
                self._progress(point, theta)
            if self.seq.done:
                self.phase = "done"

    def _on_model(self, model: str) -> Any:
        def cb(msg: JointState) -> None:
            stamp = time_to_ns(msg.header.stamp)
            if stamp > self.model_last.get(model, -1):
                self.model_last[model] = stamp

        return cb

    def _publish(self, point: ReferencePoint, stamp: int) -> None:
        self.ref_pub.publish(reference_message(point, stamp))
        self.last_ref_stamp, self.last_ref_wall = stamp, time.monotonic()

    def lookahead_ns(self) -> int:
        """Return how far ahead of the newest sample references are streamed (ns).

        ``lookahead`` s, at most half the topics' depth in samples (a deeper burst could overrun the
        readers' queues), at least one sample.
        """
        assert self.seq is not None
        samples = min(max(1, round(self.cfg.lookahead / self.seq.dt)), CONTROL_DEPTH // 2)
        return samples * self.seq.period_ns

    def stream(self, newest_ns: int) -> None:
        """Publish every run reference stamped up to ``newest_ns`` + the lookahead.

        In real time at most :data:`RAMP` + 1 per call (per ``/joint_states``): the window fills
        over the first samples instead of in one burst, which at 250 Hz (125 references, and the
        model nodes' answers) held the bridge's process up for 3 samples. In lockstep at most
        :data:`RAMP_LOCKSTEP` per call.
        """
        assert self.seq is not None
        limit = RAMP_LOCKSTEP if self.client.values.get("timing") == "lockstep" else RAMP + 1
        for stamp, point in self.seq.due(newest_ns + self.lookahead_ns(), limit):
            self._publish(point, stamp)
            self.streamed += 1

    def _progress(self, point: ReferencePoint, theta: np.ndarray) -> None:
        assert self.seq is not None
        frac = self.seq.progress
        if frac + 1e-9 < self.next_progress and not self.seq.done:
            return
        self.next_progress = frac + self.cfg.progress_every
        err = np.degrees(np.abs(point.positions - theta))
        self.say(f"{point.phase:<10} sample {point.index + 1}/{self.seq.total} ({100 * frac:3.0f} %), "
                 f"t = {point.time_from_start:.2f} s of {self.seq.trajectory.duration:g} s, "
                 f"|error| max {err.max():.2f} deg ({JOINT_NAMES[int(err.argmax())]})")

    def say(self, text: str) -> None:
        """One progress line on stdout."""
        print(f"move: {text}", flush=True)

    # -------------------------------------------------------------- steps
    def spin(self, seconds: float) -> None:
        """Process callbacks for about ``seconds``."""
        self.client.spin(seconds)

    def missing(self) -> list[str]:
        """List what the graph still lacks before the move may start (empty when ready)."""
        n = self.node
        out = []
        if self.js_sub.get_publisher_count() < 1:
            out.append(f"a publisher of {self.js_sub.topic_name} (daq_bridge)")
        elif self.last_js is None:
            out.append(f"a message on {self.js_sub.topic_name}")
        if self.bridge_control is None:
            out.append(f"an {n.resolve_topic_name(STATUS)} message of the bridge (its control mode)")
        out += self.client.services_missing()
        for m in self.cfg.models:
            if n.count_publishers(MODEL_TOPICS[m]) < 1:
                out.append(f"a publisher of {n.resolve_topic_name(MODEL_TOPICS[m])} ({m}_feedforward)")
        want = 1 + len(self.cfg.models) + (1 if self.cfg.wait_for_recorder else 0)
        have = self.ref_pub.get_subscription_count()
        if have < want:
            out.append(f"{want} matched subscribers of {self.ref_pub.topic_name} "
                       f"(daq_bridge, {len(self.cfg.models)} model "
                       f"node(s){', recorder' if self.cfg.wait_for_recorder else ''}), have {have}")
        if self.cfg.wait_for_recorder:
            # the recorder's subscriptions to every control topic must be in the graph, so that it
            # has had the same chance as we did to match the model nodes' publishers
            for topic in (JOINT_STATES, *(MODEL_TOPICS[m] for m in self.cfg.models)):
                subs = {i.node_name for i in n.get_subscriptions_info_by_topic(topic)}
                if "recorder" not in subs:
                    out.append(f"the recorder's subscription of {topic}")
        if self.cfg.wait_for_nodes:
            present = set(n.get_node_names())
            out += [f"the node {name!r}" for name in self.cfg.wait_for_nodes if name not in present]
        return out

    def wait_ready(self) -> None:
        """Block until :meth:`missing` is empty; raise :class:`RunFailure` on timeout or a wrong bridge."""
        self.say(f"waiting up to {self.cfg.wait_timeout:g} s for the graph (bridge"
                 + "".join(f", {m}_feedforward" for m in self.cfg.models)
                 + (", recorder" if self.cfg.wait_for_recorder else "") + ")")
        waited = self.client.wait_ready(self.missing, self.cfg.wait_timeout, self.cfg.settle)
        if self.bridge_control == "direct":
            raise RunFailure("the bridge applies /arm/command (control direct), not its servo: set "
                             "`ros2 param set /daq_bridge control servo` (or open_loop) while it is inactive")
        self.say(f"graph ready after {waited:.1f} s")

    def probe_models(self) -> None:
        """Publish the start reference for one sample and wait until every model node answers it.

        The model nodes must have taken the plan (the DBM node inverts it first) and be answering
        before the arm moves, or their first outputs would be missing. A probe that gets no answer
        within ``probe_interval`` is repeated with a later sample; after ``wait_timeout``: failure.
        """
        self.phase = "probe"
        start = time.monotonic()
        while True:
            self.client.spin_once()
            if self.probe_stamp is not None and all(self.model_last.get(m, -1) >= self.probe_stamp
                                                    for m in self.cfg.models):
                self.last_ref_stamp = self.probe_stamp
                self.say(f"model nodes answering ({', '.join(self.cfg.models)}) after "
                         f"{time.monotonic() - start:.1f} s")
                return
            if time.monotonic() - start > self.cfg.wait_timeout:
                silent = [m for m in self.cfg.models if self.model_last.get(m, -1) < (self.probe_stamp or 0)]
                raise RunFailure(f"no answer on {', '.join(MODEL_TOPICS[m] for m in silent)} to "
                                 f"{self.ref_pub.topic_name} within {self.cfg.wait_timeout:g} s "
                                 "(are the model nodes "
                                 "rejecting the reference? see their log)")

    def plan_from_current(self, theta: np.ndarray) -> Trajectory:
        """Plan from the measured angles to the goal pose (``from_current``)."""
        req = self.cfg.request
        goal = kin.ik(req.goal_xyz, req.goal_pitch, self.arm, req.elbow, slew_hint=float(theta[0]))
        traj = plan_joint(theta, goal, req.duration, self.arm.sample_time, arm=self.arm, law=req.law,
                          meta={"space": "joint", "from": "current"})
        check_motor_speeds(traj, self.arm, req.speed_margin)
        return traj

    def run(self) -> int:
        """Do the whole run and return its exit status."""
        cfg = self.cfg
        try:
            self.wait_ready()
        except RunFailure as exc:
            print(f"error: move: {exc}", file=sys.stderr, flush=True)
            return EXIT_FAILED
        assert self.last_js is not None
        stamp0, theta0 = self.last_js
        if cfg.from_current:
            try:
                self.traj = self.plan_from_current(theta0)
            except (PlanError, kin.KinematicsError) as exc:
                print(f"error: move refused before anything moved: {exc}", file=sys.stderr, flush=True)
                return EXIT_USAGE
        assert self.traj is not None
        j, err = start_error(theta0, self.traj.q[0])
        if math.degrees(err) > cfg.start_tolerance_deg:
            print(f"error: move refused before anything moved: the arm is not at the planned start: joint "
                  f"{JOINT_NAMES[j]!r} is at {math.degrees(theta0[j]):.2f} deg, the plan starts at "
                  f"{math.degrees(self.traj.q[0][j]):.2f} deg (tolerance {cfg.start_tolerance_deg:g} deg; "
                  "use --from-current or move the arm)", file=sys.stderr, flush=True)
            return EXIT_USAGE
        dt = self.arm.sample_time
        self.seq = MoveSequencer(self.traj, dt, hold_start=round(cfg.hold_start / dt),
                                 hold_goal=round(cfg.hold_goal / dt))
        self.plan_pub.publish(planned_message(self.traj, stamp0))
        # The DBM node inverts the plan before it can answer references: give the latched message
        # time to arrive (the bridge is still inactive; unanswered samples cost nothing).
        self.spin(cfg.plan_settle)
        self.say(f"published {self.plan_pub.topic_name} ({self.traj.n_samples} samples); "
                 f"run of {self.seq.total} "
                 f"samples: hold start {self.seq.hold_start}, move {self.seq.n_move}, hold goal "
                 f"{self.seq.hold_goal}")
        if cfg.models:
            try:
                self.probe_models()
            except RunFailure as exc:
                self.phase = "done"
                print(f"error: move: {exc}", file=sys.stderr, flush=True)
                return EXIT_FAILED
        self.phase = "pre"
        self.last_js_wall = time.monotonic()
        ok, message = self.client.activate()
        if not ok:
            self.phase = "done"
            print(f"error: move: the bridge refused {self.node.resolve_service_name(SRV_ACTIVATE)}: "
                  f"{message}", file=sys.stderr, flush=True)
            return EXIT_FAILED
        self.activated = True
        self.client.watching = True
        self.say(f"bridge activated ({message})" if message else "bridge activated")
        # The run begins `lead` (0.05 s, >= 2 samples) after the newest sample seen: its first
        # references are in the bridge's buffer before their sample (in lockstep it waits for them).
        self.client.catch_up(lambda: self.last_js[0] if self.last_js is not None else None, dt)
        newest = self.last_js[0] if self.last_js is not None else stamp0
        self.seq.origin_ns = newest + max(2, math.ceil(cfg.lead / self.seq.dt)) * self.seq.period_ns
        self.phase = "run"
        self.stream(newest)
        self.say(f"streaming {self.seq.total} references from stamp {self.seq.origin_ns / 1e9:.3f} s, "
                 f"{self.lookahead_ns() / 1e9:g} s ahead of the bridge ({self.bridge_control or '?'})")
        self.last_js_wall = time.monotonic()
        while self.phase == "run" and not self.failure:
            self.client.spin_once()
            silent = time.monotonic() - self.last_js_wall
            if silent > cfg.joint_state_timeout and self.phase == "run":
                done = self.seq.last_index + 1
                self.failure = (f"the bridge stopped publishing {self.js_sub.topic_name} for {silent:.1f} s "
                                f"(timeout "
                                f"{cfg.joint_state_timeout:g} s) at run sample {done}/{self.seq.total}")
        completed = not self.failure and self.seq.done
        self.phase = "done"
        if self.failure:
            # say it now: the deactivation below may have to time out on a dead bridge
            print(f"move: FAILED: {self.failure}", flush=True)
        self.client.watching = False
        ok, message = self.client.deactivate(
            timeout=cfg.service_timeout if completed else min(1.0, cfg.service_timeout))
        if ok:
            self.say("bridge deactivated")
        else:
            self.say(f"could not deactivate the bridge: {message}")
        summary = summarise(self.seq, self.arm, completed, self.failure)
        self.code = self.finish(summary)
        if completed:
            # Stay on the graph a moment: the last references may still be in flight to slow
            # subscribers (a reliable writer that disappears takes its unacknowledged samples along).
            self.spin(cfg.linger)
        return self.code

    def finish(self, summary: Summary) -> int:
        """Print and write the summary; the exit status."""
        cfg = self.cfg
        print("move: summary\n" + summary.text(), flush=True)
        within = summary.within(cfg.goal_tolerance_mm, cfg.goal_tolerance_deg)
        if cfg.summary_file:
            try:
                path = write_summary(summary, cfg.summary_file, {
                    "request": cfg.request.describe(), "goal_tolerance_mm": cfg.goal_tolerance_mm,
                    "goal_tolerance_deg": cfg.goal_tolerance_deg, "within_tolerance": within,
                    "malformed_joint_states": self.bad_js, "references_streamed": self.streamed,
                    "lookahead_s": self.lookahead_ns() / 1e9, "bridge_control": self.bridge_control,
                })
            except OSError as exc:
                print(f"error: move: cannot write the summary to {cfg.summary_file}: {exc}", file=sys.stderr,
                      flush=True)
                return EXIT_FAILED
            self.say(f"summary written to {path}")
        if not summary.completed:
            print(f"error: move failed: {summary.failure}", file=sys.stderr, flush=True)
            return EXIT_FAILED
        if not within:
            print(f"error: move completed but the end effector is outside the goal tolerance "
                  f"({summary.goal_position_error_mm:.2f} mm > {cfg.goal_tolerance_mm:g} mm or "
                  f"{abs(summary.goal_pitch_error_deg):.3f} deg > {cfg.goal_tolerance_deg:g} deg)",
                  file=sys.stderr, flush=True)
            return EXIT_GOAL
        self.say(f"done: goal reached within {cfg.goal_tolerance_mm:g} mm / {cfg.goal_tolerance_deg:g} deg")
        return EXIT_OK

    def abort(self) -> None:
        """Best-effort deactivation after an interrupt."""
        if self.activated and self.phase != "done":
            try:
                ok, message = self.client.deactivate(timeout=1.0)
                self.say("interrupted: bridge deactivated" if ok else f"interrupted: {message}")
            except Exception as exc:  # the context may already be shut down
                self.say(f"interrupted: could not deactivate the bridge ({exc})")


def declare(node: Node) -> dict[str, Any]:
    """Declare the move's parameters; return their values."""
    out = {}
    for name, default in PARAMETERS.items():
        node.declare_parameter(name, default)
        out[name] = node.get_parameter(name).value
    return out


def _interrupt(signum: int, _frame: Any) -> None:
    raise KeyboardInterrupt(signal.Signals(signum).name)


def main(args: list[str] | None = None) -> None:
    """Entry point of ``move``."""
    if wants_help(args):  # before rclpy.init: the options and the ROS parameters, exit 0
        sys.exit(print_help("move", __doc__, parser=argument_parser(), parameters=PARAMETERS, bounds=BOUNDS))
    # Own SIGINT/SIGTERM handling (not rclpy's): the context must stay alive after an interrupt
    # so that the bridge can still be deactivated.
    try:
        init_ros(args, "move", signal_handler_options=SignalHandlerOptions.NO)
    except ParameterFailure as exc:
        sys.exit(exc.report())
    signal.signal(signal.SIGINT, _interrupt)
    signal.signal(signal.SIGTERM, _interrupt)
    argv = rclpy.utilities.remove_ros_args(sys.argv if args is None else args)[1:]
    node: Node | None = None
    runner: MoveRun | None = None
    code = EXIT_OK
    try:
        node = rclpy.create_node("move")
        try:
            with parameter_errors("move"):
                values = declare(node)
            cfg = build_config(values, argv)
            arm = load_arm(cfg.arm_file or None)
            traj = None if cfg.from_current else plan_move(cfg.request, arm)
        except ParameterFailure as exc:
            code = exc.report()
        except (UsageError, ParameterError) as exc:
            print(f"error: move: {exc}", file=sys.stderr, flush=True)
            code = EXIT_USAGE
        except (PlanError, kin.KinematicsError) as exc:
            print(f"error: move refused before anything moved: {exc}", file=sys.stderr, flush=True)
            code = EXIT_USAGE
        else:
            print(f"move: {cfg.request.describe()}" if not cfg.from_current else
                  f"move: from the current pose to the goal of {cfg.request.describe()}", flush=True)
            runner = MoveRun(node, replace(cfg), arm, traj)
            code = runner.run()
    except (KeyboardInterrupt, ExternalShutdownException):
        if runner is not None and runner.code is not None:
            code = runner.code  # interrupted after the summary (lingering): keep the run's verdict
        else:
            if runner is not None:
                runner.abort()
            print("move: interrupted", file=sys.stderr, flush=True)
            code = EXIT_INTERRUPTED
    finally:
        if node is not None:
            # a completed run: the recorder may be behind a lockstep run (a failed one: the bridge may
            # be dead, and a dead subscriber would hold the wait to its end)
            if code in (EXIT_OK, EXIT_GOAL) and not flush_publishers(node, 5.0):
                print("move: warning: a subscriber had not received every reference within 5 s",
                      file=sys.stderr, flush=True)
            node.destroy_node()
        rclpy.try_shutdown()
    sys.exit(code)


if __name__ == "__main__":
    main()
