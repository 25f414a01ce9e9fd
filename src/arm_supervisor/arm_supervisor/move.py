"""``ros2 run arm_supervisor move``: plan a move, stream it sample by sample, hold, summarise.

The paper's move of section 6 by default. In order:

1. plan (:func:`arm_supervisor.supervisor.plan_move`): an unreachable pose, a joint-limit, speed
   limit or motor-speed violation is refused before anything moves (``error: ...``, exit 2);
2. wait until the graph is up and matched (timeout ``wait_timeout``, then a clear error listing what
   is missing, exit 1; more than one publisher of ``/joint_states`` or ``/arm/status``, i.e. more
   than one bridge, is refused, exit 1): the bridge publishes ``/joint_states`` and subscribes
   ``/arm/command``,
   its services ``/arm/activate`` and ``/arm/deactivate`` answer, the servo publishes
   ``/arm/command``, the model nodes publish their feedforward, and ``/arm/reference`` has the
   expected number of matched subscribers (servo + model nodes + recorder);
3. check that the arm is at the planned start (``start_tolerance_deg``; exit 2 otherwise);
4. publish ``/arm/planned_trajectory`` (latched); probe the model nodes: publish the start
   reference for one sample and wait until every model node answers it (the DBM node inverts the
   plan first), so that no reference of the run goes unanswered;
5. answer every ``/joint_states`` with the start reference and call ``/arm/activate``;
6. from then on, for each ``/joint_states`` sample t_k publish exactly one ``/arm/reference`` point
   stamped t_k (hold the start ``hold_start`` s, the N planned samples, hold the goal ``hold_goal`` s)
   and print progress. With ``pace_models`` (lockstep) the reference of a sample is held back
   until the model nodes have answered the previous one (at most ``pace_timeout`` s), so a slow
   model node never falls behind its queue and loses samples;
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
``--hold-start S``, ``--hold-goal S``, ``--wait-timeout S``, ``--summary FILE``.
"""

from __future__ import annotations

import argparse
import math
import signal
import sys
import time
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import rclpy
from builtin_interfaces.msg import Duration
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from arm_description import kinematics as kin
from arm_description.bounds import Bound
from arm_description.cli_help import print_help, wants_help
from arm_description.interfaces import (
    COMMAND,
    DBM_FEEDFORWARD,
    FEM_FEEDFORWARD,
    JOINT_NAMES,
    JOINT_STATES,
    PLANNED_TRAJECTORY,
    REFERENCE,
    SRV_ACTIVATE,
    SRV_DEACTIVATE,
    STATUS,
)
from arm_description.params import ArmParams, ParameterError, load_arm
from arm_description.ros_common import (
    ParameterFailure,
    control_qos,
    init_ros,
    latched_qos,
    ns_to_time,
    parameter_errors,
    time_to_ns,
)
from arm_description.trajectory import PlanError, Trajectory, plan_joint

from .servo import ServoError, reorder
from .supervisor import (
    MoveRequest,
    MoveSequencer,
    ReferencePoint,
    Summary,
    check_motor_speeds,
    plan_move,
    start_error,
    summarise,
    write_summary,
)

EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_GOAL, EXIT_INTERRUPTED = 0, 1, 2, 3, 130
MODEL_TOPICS = {"fem": FEM_FEEDFORWARD, "dbm": DBM_FEEDFORWARD}
BAD_BRIDGE_STATES = ("estop", "watchdog")


class UsageError(ValueError):
    """A parameter or argument is malformed (exit 2)."""


class RunFailure(RuntimeError):
    """The run failed at runtime (exit 1)."""


@dataclass(frozen=True)
class MoveConfig:
    """Everything the run needs besides the plan."""

    request: MoveRequest
    from_current: bool = False
    hold_start: float = 0.4
    hold_goal: float = 2.0
    wait_timeout: float = 30.0
    joint_state_timeout: float = 1.0
    service_timeout: float = 5.0
    start_tolerance_deg: float = 2.0
    goal_tolerance_mm: float = 5.0
    goal_tolerance_deg: float = 0.5
    models: tuple[str, ...] = ("fem", "dbm")
    wait_for_recorder: bool = False
    wait_for_nodes: tuple[str, ...] = ()
    summary_file: str = ""
    arm_file: str = ""
    progress_every: float = 0.1  # fraction of the run between progress lines
    plan_settle: float = 0.5  # s between publishing the plan and the first reference
    settle: float = 1.0  # s to wait once the graph looks ready (discovery between the other nodes)
    linger: float = 1.0  # s to stay alive after the run so reliable deliveries complete
    pace_models: bool = True  # hold a sample back until the model nodes answered the previous one
    pace_timeout: float = 0.5  # s; then go on without them (counted, warned)
    probe_interval: float = 2.0  # s between start-reference probes of the model nodes


# ---------------------------------------------------------------------------- parameters + arguments

PARAMETERS: dict[str, Any] = {
    "start_xyz": [0.3, 0.02, 0.0], "start_pitch_deg": -87.5,
    "goal_xyz": [0.0, 0.73, 0.35], "goal_pitch_deg": -4.0,
    "duration": 3.2, "time_law": "quintic", "elbow": "up", "space": "joint",
    "trajectory_file": "", "from_current": False, "speed_margin": 0.9,
    "hold_start": 0.4, "hold_goal": 2.0, "wait_timeout": 30.0, "joint_state_timeout": 1.0,
    "service_timeout": 5.0, "start_tolerance_deg": 2.0, "goal_tolerance_mm": 5.0,
    "goal_tolerance_deg": 0.5, "models": ["fem", "dbm"], "wait_for_recorder": False,
    "wait_for_nodes": [""], "summary_file": "", "arm_file": "", "pace_models": True, "pace_timeout": 0.5,
}


def argument_parser() -> argparse.ArgumentParser:
    """Build the command-line options parser (each option overrides its ROS parameter)."""
    ap = argparse.ArgumentParser(prog="move", description="Plan and run a pose-to-pose move (default: the "
                                 "paper's move of section 6) through the running graph.")
    ap.add_argument("--start", nargs=3, type=float, metavar=("X", "Y", "Z"), help="start position (m)")
    ap.add_argument("--start-pitch", type=float, metavar="DEG", help="start pitch (deg)")
    ap.add_argument("--goal", nargs=3, type=float, metavar=("X", "Y", "Z"), help="goal position (m)")
    ap.add_argument("--goal-pitch", type=float, metavar="DEG", help="goal pitch (deg)")
    ap.add_argument("--duration", type=float, metavar="S", help="move duration (s)")
    ap.add_argument("--law", choices=("cubic", "quintic", "septic"), help="time law")
    ap.add_argument("--elbow", choices=("up", "down"), help="elbow branch")
    ap.add_argument("--space", choices=("joint", "task"), help="interpolate in joint or task space")
    ap.add_argument("--trajectory", metavar="FILE", help="planned-trajectory CSV file instead of poses")
    ap.add_argument("--from-current", action="store_true", default=None,
                    help="start from the measured pose instead of --start")
    ap.add_argument("--hold-start", type=float, metavar="S", help="hold the start this long (s)")
    ap.add_argument("--hold-goal", type=float, metavar="S", help="hold the goal this long (s)")
    ap.add_argument("--wait-timeout", type=float, metavar="S", help="how long to wait for the graph (s)")
    ap.add_argument("--summary", metavar="FILE", help="write the summary as JSON here")
    return ap


#: upper bounds of the move's numbers (parameters and the arguments that override them): a duration
#: of 1e9 s would plan 2.5e10 samples (186 GiB); timeouts of hours leave a dead graph unnoticed
BOUNDS: dict[str, Bound] = {
    "duration": Bound(0.0, 600.0, "s", lo_open=True),
    "hold_start": Bound(0.0, 600.0, "s"), "hold_goal": Bound(0.0, 600.0, "s"),
    "wait_timeout": Bound(0.0, 3600.0, "s", lo_open=True),
    "joint_state_timeout": Bound(0.0, 10.0, "s", lo_open=True),
    "service_timeout": Bound(0.0, 60.0, "s", lo_open=True),
    "start_tolerance_deg": Bound(0.0, 20.0, "deg", lo_open=True),
    "goal_tolerance_mm": Bound(0.0, 1000.0, "mm", lo_open=True),
    "goal_tolerance_deg": Bound(0.0, 180.0, "deg", lo_open=True),
    "speed_margin": Bound(0.0, 1.0, "of the motors' no-load speed", lo_open=True),
    "pace_timeout": Bound(0.0, 10.0, "s", lo_open=True),
}


def _finite(name: str, value: Any, positive: bool = False, nonneg: bool = False) -> float:
    """Return ``value`` as a float: finite, > 0 / >= 0 if asked, inside ``BOUNDS[name]`` if listed."""
    bound = BOUNDS.get(name)
    within = f", in {bound.describe()}" if bound is not None else ""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise UsageError(f"{name}: expected a number{within}, got {value!r}") from None
    bad = not math.isfinite(v) or (positive and v <= 0.0) or (nonneg and v < 0.0)
    if bad or (bound is not None and not bound.contains(v)):
        need = "> 0" if positive else ">= 0" if nonneg else "finite"
        raise UsageError(f"{name}: must be {need}{within}, got {value!r}")
    return v


def _xyz(name: str, value: Any) -> tuple[float, float, float]:
    vals = list(value)
    if len(vals) != 3:
        raise UsageError(f"{name}: expected 3 coordinates (m), got {vals!r}")
    x, y, z = (_finite(f"{name}[{i}]", v) for i, v in enumerate(vals))
    return (x, y, z)


def build_config(params: dict[str, Any], argv: list[str]) -> MoveConfig:
    """Merge ROS parameters and command-line arguments into a validated :class:`MoveConfig`."""
    ap = argument_parser()
    try:
        ns = ap.parse_args(argv)
    except SystemExit as exc:
        raise UsageError("bad command-line arguments (see --help above)") from exc
    p = dict(params)
    overrides = {"start": "start_xyz", "start_pitch": "start_pitch_deg", "goal": "goal_xyz",
                 "goal_pitch": "goal_pitch_deg", "duration": "duration", "law": "time_law", "elbow": "elbow",
                 "space": "space", "trajectory": "trajectory_file", "from_current": "from_current",
                 "hold_start": "hold_start", "hold_goal": "hold_goal", "wait_timeout": "wait_timeout",
                 "summary": "summary_file"}
    for attr, key in overrides.items():
        v = getattr(ns, attr)
        if v is not None:
            p[key] = v
    models = tuple(m for m in (str(x) for x in p["models"]) if m)
    for m in models:
        if m not in MODEL_TOPICS:
            raise UsageError(f"models: each entry must be one of {sorted(MODEL_TOPICS)}, got {m!r}")
    request = MoveRequest(
        start_xyz=_xyz("start_xyz", p["start_xyz"]),
        start_pitch=math.radians(_finite("start_pitch_deg", p["start_pitch_deg"])),
        goal_xyz=_xyz("goal_xyz", p["goal_xyz"]),
        goal_pitch=math.radians(_finite("goal_pitch_deg", p["goal_pitch_deg"])),
        duration=_finite("duration", p["duration"], positive=True),
        law=str(p["time_law"]), elbow=str(p["elbow"]), space=str(p["space"]),
        trajectory_file=str(p["trajectory_file"]),
        speed_margin=_finite("speed_margin", p["speed_margin"], positive=True),
    )
    return MoveConfig(
        request=request, from_current=bool(p["from_current"]),
        hold_start=_finite("hold_start", p["hold_start"], nonneg=True),
        hold_goal=_finite("hold_goal", p["hold_goal"], nonneg=True),
        wait_timeout=_finite("wait_timeout", p["wait_timeout"], positive=True),
        joint_state_timeout=_finite("joint_state_timeout", p["joint_state_timeout"], positive=True),
        service_timeout=_finite("service_timeout", p["service_timeout"], positive=True),
        start_tolerance_deg=_finite("start_tolerance_deg", p["start_tolerance_deg"], positive=True),
        goal_tolerance_mm=_finite("goal_tolerance_mm", p["goal_tolerance_mm"], positive=True),
        goal_tolerance_deg=_finite("goal_tolerance_deg", p["goal_tolerance_deg"], positive=True),
        models=models, wait_for_recorder=bool(p["wait_for_recorder"]),
        wait_for_nodes=tuple(n for n in (str(x) for x in p["wait_for_nodes"]) if n),
        summary_file=str(p["summary_file"]), arm_file=str(p["arm_file"]),
        pace_models=bool(p["pace_models"]),
        pace_timeout=_finite("pace_timeout", p["pace_timeout"], positive=True),
    )


def bridge_state(msg: DiagnosticArray) -> str | None:
    """Return the bridge's state (inactive/active/watchdog/estop) from an /arm/status message, if any."""
    for status in msg.status:
        for kv in status.values:
            if kv.key == "state":
                return str(kv.value).strip().lower()
    return None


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
        self.executor = SingleThreadedExecutor(context=node.context)
        self.executor.add_node(node)
        qos = control_qos()
        self.ref_pub = node.create_publisher(JointTrajectory, REFERENCE, qos)
        self.plan_pub = node.create_publisher(JointTrajectory, PLANNED_TRAJECTORY, latched_qos())
        self.js_sub = node.create_subscription(JointState, JOINT_STATES, self.on_joint_states, qos)
        self.status_sub = node.create_subscription(DiagnosticArray, STATUS, self.on_status, qos)
        self.activate = node.create_client(Trigger, SRV_ACTIVATE)
        self.deactivate = node.create_client(Trigger, SRV_DEACTIVATE)
        self.phase = "wait"  # wait -> probe -> pre -> run -> done
        self.model_last: dict[str, int] = {}
        for m in cfg.models:
            node.create_subscription(JointState, MODEL_TOPICS[m], self._on_model(m), qos)
        self.probe_stamp: int | None = None
        self.probe_wall = 0.0
        self.last_ref_stamp: int | None = None
        self.last_ref_wall = 0.0
        self.pending: tuple[int, np.ndarray] | None = None
        self.paced_waits = 0
        self.pace_timeouts = 0
        self.last_js: tuple[int, np.ndarray] | None = None
        self.last_js_wall = 0.0
        self.bad_js = 0
        self.state: str | None = None
        self.failure = ""
        self.seq: MoveSequencer | None = None
        self.next_progress = 0.0
        self.activated = False
        self.code: int | None = None  # the exit status once the summary is out

    # -------------------------------------------------------------- callbacks
    def on_status(self, msg: DiagnosticArray) -> None:
        """Track the bridge's state; an e-stop or watchdog during the run fails it."""
        state = bridge_state(msg)
        if state is None:
            return
        if state != self.state:
            self.state = state
            if self.phase in ("pre", "run"):
                self.say(f"bridge state: {state}")
        running = self.phase in ("pre", "run") and self.activated
        if state in BAD_BRIDGE_STATES and running and not self.failure:
            self.failure = f"the bridge reports {state!r} on {STATUS}"

    def on_joint_states(self, msg: JointState) -> None:
        """Answer one sample with its reference (the runtime protocol's step 2)."""
        stamp = time_to_ns(msg.header.stamp)
        try:
            theta = np.array(reorder(list(msg.name), list(msg.position), JOINT_NAMES, "/joint_states"))
        except ServoError as exc:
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
        if self.phase in ("pre", "run"):
            if self.cfg.pace_models and not self._models_caught_up():
                self.pending = (stamp, theta)
                self.paced_waits += 1
                return
            self._answer(stamp, theta)

    def _on_model(self, model: str) -> Any:
        def cb(msg: JointState) -> None:
            stamp = time_to_ns(msg.header.stamp)
            if stamp > self.model_last.get(model, -1):
                self.model_last[model] = stamp
            self._release()

        return cb

    def _models_caught_up(self) -> bool:
        """Tell whether every model node has answered the last reference (or the pace timeout passed)."""
        if self.last_ref_stamp is None:
            return True
        return all(self.model_last.get(m, -1) >= self.last_ref_stamp for m in self.cfg.models)

    def _release(self, force: bool = False) -> None:
        """Answer a held-back sample once the model nodes have caught up."""
        if self.pending is None or self.phase not in ("pre", "run"):
            return
        if force or self._models_caught_up():
            stamp, theta = self.pending
            self.pending = None
            self._answer(stamp, theta)

    def _publish(self, point: ReferencePoint, stamp: int) -> None:
        self.ref_pub.publish(reference_message(point, stamp))
        self.last_ref_stamp, self.last_ref_wall = stamp, time.monotonic()

    def _answer(self, stamp: int, theta: np.ndarray) -> None:
        """Publish the reference of the sample stamped ``stamp`` (the protocol's step 2)."""
        assert self.seq is not None
        if self.phase == "pre":
            self._publish(self.seq.point(0), stamp)
        elif self.phase == "run":
            point = self.seq.on_sample(stamp, theta)
            if point is None:
                return
            self._publish(point, stamp)
            self._progress(point, theta)
            if self.seq.done:
                self.phase = "done"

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
        end = time.monotonic() + seconds
        while True:
            left = end - time.monotonic()
            if left <= 0:
                break
            self.executor.spin_once(timeout_sec=min(left, 0.02))

    def missing(self) -> list[str]:
        """List what the graph still lacks before the move may start (empty when ready)."""
        n = self.node
        out = []
        if self.js_sub.get_publisher_count() < 1:
            out.append(f"a publisher of {JOINT_STATES} (daq_bridge)")
        elif self.last_js is None:
            out.append(f"a message on {JOINT_STATES}")
        if n.count_subscribers(COMMAND) < 1:
            out.append(f"a subscriber of {COMMAND} (daq_bridge)")
        if n.count_publishers(COMMAND) < 1:
            out.append(f"a publisher of {COMMAND} (servo)")
        for name, client in ((SRV_ACTIVATE, self.activate), (SRV_DEACTIVATE, self.deactivate)):
            if not client.service_is_ready():
                out.append(f"the service {name} (daq_bridge)")
        for m in self.cfg.models:
            if n.count_publishers(MODEL_TOPICS[m]) < 1:
                out.append(f"a publisher of {MODEL_TOPICS[m]} ({m}_feedforward)")
        want = 1 + len(self.cfg.models) + (1 if self.cfg.wait_for_recorder else 0)
        have = self.ref_pub.get_subscription_count()
        if have < want:
            out.append(f"{want} matched subscribers of {REFERENCE} (servo, {len(self.cfg.models)} model "
                       f"node(s){', recorder' if self.cfg.wait_for_recorder else ''}), have {have}")
        if self.cfg.wait_for_recorder:
            # the recorder's subscriptions to every control topic must be in the graph, so that it
            # has had the same chance as we did to match the model nodes' publishers
            for topic in (JOINT_STATES, COMMAND, *(MODEL_TOPICS[m] for m in self.cfg.models)):
                subs = {i.node_name for i in n.get_subscriptions_info_by_topic(topic)}
                if "recorder" not in subs:
                    out.append(f"the recorder's subscription of {topic}")
        if self.cfg.wait_for_nodes:
            present = set(n.get_node_names())
            out += [f"the node {name!r}" for name in self.cfg.wait_for_nodes if name not in present]
        return out

    def extra_bridges(self) -> list[str]:
        """Describe the bridge topics with more than one publisher (empty with exactly one bridge)."""
        out = []
        for topic in (JOINT_STATES, STATUS):
            infos = self.node.get_publishers_info_by_topic(topic)
            if len(infos) > 1:
                names = sorted(f"{i.node_namespace.rstrip('/')}/{i.node_name}" for i in infos)
                out.append(f"{topic} has {len(infos)} publishers: {', '.join(names)}")
        return out

    def wait_ready(self) -> None:
        """Block until :meth:`missing` is empty; raise :class:`RunFailure` on timeout."""
        self.say(f"waiting up to {self.cfg.wait_timeout:g} s for the graph (bridge, servo"
                 + "".join(f", {m}_feedforward" for m in self.cfg.models)
                 + (", recorder" if self.cfg.wait_for_recorder else "") + ")")
        start = time.monotonic()
        while True:
            self.spin(0.1)
            missing = self.missing()
            if not missing:
                # Everything matched from here; discovery between the other nodes runs in
                # parallel: give it a moment to settle in every direction.
                self.spin(self.cfg.settle)
                if not self.missing():
                    extra = self.extra_bridges()
                    if extra:
                        raise RunFailure(f"more than one bridge on the graph ({'; '.join(extra)}): refusing "
                                         "to move (each would apply the commands); stop all but one")
                    self.say(f"graph ready after {time.monotonic() - start:.1f} s")
                    return
            if time.monotonic() - start > self.cfg.wait_timeout:
                raise RunFailure(f"the graph was not ready after {self.cfg.wait_timeout:g} s; missing: "
                                 + "; ".join(missing))

    def probe_models(self) -> None:
        """Publish the start reference for one sample and wait until every model node answers it.

        The model nodes must have taken the plan (the DBM node inverts it first) and be answering
        before the arm moves, or their first outputs would be missing. A probe that gets no answer
        within ``probe_interval`` is repeated with a later sample; after ``wait_timeout``: failure.
        """
        self.phase = "probe"
        start = time.monotonic()
        while True:
            self.executor.spin_once(timeout_sec=0.02)
            if self.probe_stamp is not None and all(self.model_last.get(m, -1) >= self.probe_stamp
                                                    for m in self.cfg.models):
                self.last_ref_stamp = self.probe_stamp
                self.say(f"model nodes answering ({', '.join(self.cfg.models)}) after "
                         f"{time.monotonic() - start:.1f} s")
                return
            if time.monotonic() - start > self.cfg.wait_timeout:
                silent = [m for m in self.cfg.models if self.model_last.get(m, -1) < (self.probe_stamp or 0)]
                raise RunFailure(f"no answer on {', '.join(MODEL_TOPICS[m] for m in silent)} to "
                                 f"{REFERENCE} within {self.cfg.wait_timeout:g} s (are the model nodes "
                                 "rejecting the reference? see their log)")

    def call(self, client: Any, name: str, timeout: float | None = None) -> tuple[bool, str]:
        """Call a Trigger service; return (success, message)."""
        if not client.service_is_ready():
            return False, f"{name} is not available"
        wait = self.cfg.service_timeout if timeout is None else timeout
        future = client.call_async(Trigger.Request())
        end = time.monotonic() + wait
        while not future.done() and time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.02)
        if not future.done():
            return False, f"{name} did not answer within {wait:g} s"
        res = future.result()
        return bool(res.success), str(res.message)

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
        self.say(f"published {PLANNED_TRAJECTORY} ({self.traj.n_samples} samples); run of {self.seq.total} "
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
        ok, message = self.call(self.activate, SRV_ACTIVATE)
        if not ok:
            self.phase = "done"
            print(f"error: move: the bridge refused {SRV_ACTIVATE}: {message}", file=sys.stderr, flush=True)
            return EXIT_FAILED
        self.activated = True
        self.say(f"bridge activated ({message})" if message else "bridge activated")
        self.phase = "run"
        self.last_js_wall = time.monotonic()
        while self.phase == "run" and not self.failure:
            self.executor.spin_once(timeout_sec=0.02)
            if self.pending is not None and time.monotonic() - self.last_ref_wall > cfg.pace_timeout:
                self.pace_timeouts += 1
                lagging = [m for m in cfg.models if self.model_last.get(m, -1) < (self.last_ref_stamp or 0)]
                self.log.warning(f"model node(s) {lagging} did not answer within {cfg.pace_timeout:g} s; "
                                 "going on without them", throttle_duration_sec=2.0)
                self._release(force=True)
            silent = time.monotonic() - self.last_js_wall
            if silent > cfg.joint_state_timeout and self.phase == "run":
                done = self.seq.last_index + 1
                self.failure = (f"the bridge stopped publishing {JOINT_STATES} for {silent:.1f} s (timeout "
                                f"{cfg.joint_state_timeout:g} s) at run sample {done}/{self.seq.total}")
        completed = not self.failure and self.seq.done
        self.phase = "done"
        if self.failure:
            # say it now: the deactivation below may have to time out on a dead bridge
            print(f"move: FAILED: {self.failure}", flush=True)
        ok, message = self.call(self.deactivate, SRV_DEACTIVATE,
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
                    "malformed_joint_states": self.bad_js, "paced_waits": self.paced_waits,
                    "pace_timeouts": self.pace_timeouts,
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
                ok, message = self.call(self.deactivate, SRV_DEACTIVATE, timeout=1.0)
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
            node.destroy_node()
        rclpy.try_shutdown()
    sys.exit(code)


if __name__ == "__main__":
    main()
