"""The ``move`` run without ROS: phases, pacing of the reference stream, watchdog, verdict.

:class:`MoveRun` is the whole run of ``ros2 run arm_supervisor move`` (the steps of
:mod:`arm_supervisor.move_node`'s docstring) expressed on plain numbers: a ``/joint_states``
sample is ``(stamp_ns, angles)``, a reference is ``(stamp_ns, ReferencePoint)`` handed to the
``publish`` port, and the graph's state comes from the ``graph`` port (:class:`GraphView`). The
bridge is reached through a :class:`arm_supervisor.bridge_client.BridgeClient` (or anything with its
methods). The shell only converts messages and owns the ROS objects.

The pacing rule (docs/DESIGN.md section 7): every run sample k is stamped t_0 + k T, with the
origin t_0 two samples (``lead``) after the newest ``/joint_states`` at activation; each reference
is published once the newest sample is ``lookahead`` s (at most half the topics' depth in samples)
before its stamp, at most :data:`RAMP` + 1 per ``/joint_states`` in real time and
:data:`RAMP_LOCKSTEP` in lockstep.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from arm_description import kinematics as kin
from arm_description.interfaces import (
    JOINT_NAMES,
    JOINT_STATES,
    MODEL_TOPICS,
    PLANNED_TRAJECTORY,
    REFERENCE,
    resolve,
)
from arm_description.params import ArmParams
from arm_description.trajectory import PlanError, Trajectory, plan_joint

from .bridge_client import (
    EXIT_FAILED,
    EXIT_GOAL,
    EXIT_OK,
    EXIT_USAGE,
    SRV_ACTIVATE,
    RunFailure,
    after_activation,
)
from .move_config import MoveConfig
from .move_ready import GraphView, missing
from .supervisor import (
    MoveSequencer,
    ReferencePoint,
    Summary,
    check_motor_speeds,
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


@dataclass(frozen=True)
class PointContent:
    """The numbers of one trajectory_msgs/JointTrajectoryPoint (rad, rad/s, rad/s^2, ns)."""

    positions: tuple[float, ...]
    velocities: tuple[float, ...]
    accelerations: tuple[float, ...]
    time_from_start_ns: int


def point_content(q: Any, qd: Any, qdd: Any, t: float) -> PointContent:
    """One point's content; ``t`` (s) rounded to whole nanoseconds, never negative."""
    return PointContent(tuple(float(v) for v in q), tuple(float(v) for v in qd),
                        tuple(float(v) for v in qdd), max(0, round(t * 1e9)))


def reference_content(point: ReferencePoint) -> PointContent:
    """Return the single point of one ``/arm/reference`` sample."""
    return point_content(point.positions, point.velocities, point.accelerations, point.time_from_start)


def planned_content(traj: Trajectory) -> list[PointContent]:
    """Every planned sample of ``/arm/planned_trajectory``, times from the plan's first sample."""
    t0 = float(traj.t[0])
    return [point_content(traj.q[k], traj.qd[k], traj.qdd[k], float(traj.t[k]) - t0)
            for k in range(traj.n_samples)]


def lookahead_samples(lookahead: float, dt: float, depth: int) -> int:
    """``lookahead`` s in samples of ``dt``: at least one, at most half the topics' ``depth``.

    A deeper burst could overrun the readers' queues (``depth`` is
    :data:`arm_description.ros_common.CONTROL_DEPTH` in the node).
    """
    return min(max(1, round(lookahead / dt)), depth // 2)


def stream_limit(timing: str | None) -> int:
    """How many references one ``/joint_states`` may release (:data:`RAMP_LOCKSTEP` or RAMP + 1)."""
    return RAMP_LOCKSTEP if timing == "lockstep" else RAMP + 1


def origin_after(newest_ns: int, lead: float, seq: MoveSequencer) -> int:
    """Return the stamp of run sample 0: ``lead`` s (at least 2 samples) after the newest sample seen."""
    return newest_ns + max(2, math.ceil(lead / seq.dt)) * seq.period_ns


def say(text: str) -> None:
    """One progress line on stdout."""
    print(f"move: {text}", flush=True)


def error(text: str) -> None:
    """One ``error: ...`` line on stderr."""
    print(f"error: {text}", file=sys.stderr, flush=True)


class MoveRun:
    """One run through the graph; :meth:`run` returns the exit status (docs/RUNNING.md).

    Ports: ``client`` (the bridge conversation), ``publish(point, stamp_ns)`` (one
    ``/arm/reference``), ``publish_plan(traj, stamp_ns)`` (``/arm/planned_trajectory``) and
    ``graph()`` (a :class:`GraphView`). ``depth`` is the control topics' history depth (samples),
    ``clock`` the wall clock of the watchdogs (s).
    """

    def __init__(self, cfg: MoveConfig, arm: ArmParams, traj: Trajectory | None, client: Any, *,
                 publish: Callable[[ReferencePoint, int], None],
                 publish_plan: Callable[[Trajectory, int], None],
                 graph: Callable[[], GraphView], depth: int,
                 clock: Callable[[], float] = time.monotonic, namespace: str = "/") -> None:
        """Nothing is published yet; ``namespace`` (the node's) resolves the names in messages."""
        self.cfg = cfg
        self.namespace = namespace
        self.arm = arm
        self.traj = traj
        self.client = client
        self._publish_point = publish
        self._publish_plan = publish_plan
        self._graph = graph
        self.depth = depth
        self.clock = clock
        client.on_state = self._on_state
        self.phase = "wait"  # wait -> probe -> pre -> run -> done
        self.model_last: dict[str, int] = {}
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

    def _name(self, name: str) -> str:
        return resolve(name, self.namespace)

    # -------------------------------------------------------------- inputs
    @property
    def failure(self) -> str:
        """Return why the run failed ('' while it has not): ours, or the bridge's state."""
        return self._failure or str(self.client.failure)

    @failure.setter
    def failure(self, why: str) -> None:
        self._failure = why

    @property
    def bridge_control(self) -> str | None:
        """Return the bridge's ``control`` as its /arm/status says."""
        control = self.client.control
        return None if control is None else str(control)

    def _on_state(self, state: str) -> None:
        if self.phase in ("pre", "run"):
            say(f"bridge state: {state}")

    def on_joint_state(self, stamp: int, theta: np.ndarray) -> None:
        """Record one sample and top the reference stream up (the runtime protocol, step 6)."""
        if self.last_js is not None and stamp <= self.last_js[0]:
            return
        self.last_js = (stamp, np.asarray(theta, dtype=float))
        self.last_js_wall = self.clock()
        if self.phase == "probe":
            if self.probe_stamp is None or self.clock() - self.probe_wall > self.cfg.probe_interval:
                assert self.seq is not None
                self._publish(self.seq.point(0), stamp)
                self.probe_stamp, self.probe_wall = stamp, self.clock()
            return
        if self.phase == "run":
            assert self.seq is not None
            self.stream(stamp)
            point = self.seq.on_sample(stamp, theta)
            if point is not None:
                self._progress(point, theta)
            if self.seq.done:
                self.phase = "done"

    def on_malformed_joint_state(self) -> None:
        """Count a ``/joint_states`` the shell could not read."""
        self.bad_js += 1

    def on_model(self, model: str, stamp: int) -> None:
        """Record the newest stamp a model node answered."""
        if stamp > self.model_last.get(model, -1):
            self.model_last[model] = stamp

    def _publish(self, point: ReferencePoint, stamp: int) -> None:
        self._publish_point(point, stamp)
        self.last_ref_stamp, self.last_ref_wall = stamp, self.clock()

    def lookahead_ns(self) -> int:
        """Return how far ahead of the newest sample references are streamed (ns)."""
        assert self.seq is not None
        return lookahead_samples(self.cfg.lookahead, self.seq.dt, self.depth) * self.seq.period_ns

    def stream(self, newest_ns: int) -> None:
        """Publish every run reference stamped up to ``newest_ns`` + the lookahead.

        In real time at most :data:`RAMP` + 1 per call (per ``/joint_states``): the window fills
        over the first samples instead of in one burst, which at 250 Hz (125 references, and the
        model nodes' answers) held the bridge's process up for 3 samples. In lockstep at most
        :data:`RAMP_LOCKSTEP` per call.
        """
        assert self.seq is not None
        limit = stream_limit(self.client.values.get("timing"))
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
        say(f"{point.phase:<10} sample {point.index + 1}/{self.seq.total} ({100 * frac:3.0f} %), "
            f"t = {point.time_from_start:.2f} s of {self.seq.trajectory.duration:g} s, "
            f"|error| max {err.max():.2f} deg ({JOINT_NAMES[int(err.argmax())]})")

    # -------------------------------------------------------------- steps
    def missing(self) -> list[str]:
        """List what the graph still lacks before the move may start (empty when ready)."""
        return missing(self.cfg, self._graph(), self.last_js is not None, self.bridge_control,
                       self.client.services_missing())

    def wait_ready(self) -> None:
        """Block until :meth:`missing` is empty; raise :class:`RunFailure` on timeout or a wrong bridge."""
        say(f"waiting up to {self.cfg.wait_timeout:g} s for the graph (bridge"
            + "".join(f", {m}_feedforward" for m in self.cfg.models)
            + (", recorder" if self.cfg.wait_for_recorder else "") + ")")
        waited = self.client.wait_ready(self.missing, self.cfg.wait_timeout, self.cfg.settle)
        if self.bridge_control == "direct":
            raise RunFailure("the bridge applies /arm/command (control direct), not its servo: set "
                             "`ros2 param set /daq_bridge control servo` (or open_loop) while it is inactive")
        say(f"graph ready after {waited:.1f} s")

    def probe_models(self) -> None:
        """Publish the start reference for one sample and wait until every model node answers it.

        The model nodes must have taken the plan (the DBM node inverts it first) and be answering
        before the arm moves, or their first outputs would be missing. A probe that gets no answer
        within ``probe_interval`` is repeated with a later sample; after ``wait_timeout``: failure.
        """
        self.phase = "probe"
        start = self.clock()
        while True:
            self.client.spin_once()
            if self.probe_stamp is not None and all(self.model_last.get(m, -1) >= self.probe_stamp
                                                    for m in self.cfg.models):
                self.last_ref_stamp = self.probe_stamp
                say(f"model nodes answering ({', '.join(self.cfg.models)}) after "
                    f"{self.clock() - start:.1f} s")
                return
            if self.clock() - start > self.cfg.wait_timeout:
                silent = [m for m in self.cfg.models if self.model_last.get(m, -1) < (self.probe_stamp or 0)]
                raise RunFailure("no answer on "
                                 f"{', '.join(self._name(MODEL_TOPICS[m]) for m in silent)} to "
                                 f"{self._name(REFERENCE)} within {self.cfg.wait_timeout:g} s (are the model "
                                 "nodes rejecting the reference? see their log)")

    def plan_from_current(self, theta: np.ndarray) -> Trajectory:
        """Plan from the measured angles to the goal pose (``from_current``)."""
        req = self.cfg.request
        goal = kin.ik(req.goal_xyz, req.goal_pitch, self.arm, req.elbow, slew_hint=float(theta[0]))
        traj = plan_joint(theta, goal, req.duration, self.arm.sample_time, arm=self.arm, law=req.law,
                          meta={"space": "joint", "from": "current"})
        check_motor_speeds(traj, self.arm, req.speed_margin)
        return traj

    def start_refusal(self, theta0: np.ndarray) -> str:
        """Why the arm may not start the plan from ``theta0`` ('' if it may)."""
        assert self.traj is not None
        cfg = self.cfg
        j, err = start_error(theta0, self.traj.q[0])
        if math.degrees(err) <= cfg.start_tolerance_deg:
            return ""
        return (f"the arm is not at the planned start: joint {JOINT_NAMES[j]!r} is at "
                f"{math.degrees(theta0[j]):.2f} deg, the plan starts at "
                f"{math.degrees(self.traj.q[0][j]):.2f} deg (tolerance {cfg.start_tolerance_deg:g} deg; "
                "use --from-current or move the arm)")

    def run(self) -> int:
        """Do the whole run and return its exit status."""
        cfg = self.cfg
        try:
            self.wait_ready()
        except RunFailure as exc:
            error(f"move: {exc}")
            return EXIT_FAILED
        assert self.last_js is not None
        stamp0, theta0 = self.last_js
        if cfg.from_current:
            try:
                self.traj = self.plan_from_current(theta0)
            except (PlanError, kin.KinematicsError) as exc:
                error(f"move refused before anything moved: {exc}")
                return EXIT_USAGE
        assert self.traj is not None
        refusal = self.start_refusal(theta0)
        if refusal:
            error(f"move refused before anything moved: {refusal}")
            return EXIT_USAGE
        dt = self.arm.sample_time
        self.seq = MoveSequencer(self.traj, dt, hold_start=round(cfg.hold_start / dt),
                                 hold_goal=round(cfg.hold_goal / dt))
        self._publish_plan(self.traj, stamp0)
        # The DBM node inverts the plan before it can answer references: give the latched message
        # time to arrive (the bridge is still inactive; unanswered samples cost nothing).
        self.client.spin(cfg.plan_settle)
        say(f"published {self._name(PLANNED_TRAJECTORY)} "
            f"({self.traj.n_samples} samples); run of {self.seq.total} "
            f"samples: hold start {self.seq.hold_start}, move {self.seq.n_move}, hold goal "
            f"{self.seq.hold_goal}")
        if cfg.models:
            try:
                self.probe_models()
            except RunFailure as exc:
                self.phase = "done"
                error(f"move: {exc}")
                return EXIT_FAILED
        self.phase = "pre"
        self.last_js_wall = self.clock()
        ok, message = self.client.activate()
        if not ok:
            self.phase = "done"
            error(f"move: the bridge refused {self._name(SRV_ACTIVATE)}: {message}")
            return EXIT_FAILED
        self.activated = True
        self.client.watching = True
        say(f"bridge activated ({message})" if message else "bridge activated")
        # The run begins `lead` (0.05 s, >= 2 samples) after the newest sample seen: its first
        # references are in the bridge's buffer before their sample (in lockstep it waits for them).
        self.client.catch_up(lambda: self.last_js[0] if self.last_js is not None else None, dt)
        newest = after_activation(self.last_js[0] if self.last_js is not None else stamp0, message,
                                  self.seq.period_ns)
        self.seq.origin_ns = origin_after(newest, cfg.lead, self.seq)
        self.client.run_end_ns = self.seq.stamp_of(self.seq.total - 1)
        self.phase = "run"
        self.stream(newest)
        say(f"streaming {self.seq.total} references from stamp {self.seq.origin_ns / 1e9:.3f} s, "
            f"{self.lookahead_ns() / 1e9:g} s ahead of the bridge ({self.bridge_control or '?'})")
        self.last_js_wall = self.clock()
        said_after = False
        while self.phase == "run" and not self.failure:
            self.client.spin_once()
            self.check_watchdog()
            if self.client.after_run and not said_after:
                said_after = True
                done = self.seq.last_index + 1
                say(f"{self.client.after_run} (move is at run sample {done}/{self.seq.total}: it reads on)")
        return self.conclude()

    def check_watchdog(self) -> None:
        """Fail the run when ``/joint_states`` stopped for ``joint_state_timeout`` s."""
        assert self.seq is not None
        silent = self.clock() - self.last_js_wall
        if silent > self.cfg.joint_state_timeout and self.phase == "run":
            done = self.seq.last_index + 1
            self.failure = (f"the bridge stopped publishing {self._name(JOINT_STATES)} "
                            f"for {silent:.1f} s (timeout "
                            f"{self.cfg.joint_state_timeout:g} s) at run sample {done}/{self.seq.total}")

    def conclude(self) -> int:
        """After the stream: deactivate, summarise, linger on success; the exit status."""
        cfg = self.cfg
        assert self.seq is not None
        completed = not self.failure and self.seq.done
        self.phase = "done"
        if self.failure:
            # say it now: the deactivation below may have to time out on a dead bridge
            print(f"move: FAILED: {self.failure}", flush=True)
            # how far the stream had got: a bridge that lacks references move did publish lost them
            # on the way (docs/RELIABILITY.md, "Bugs found" 6)
            say(f"references published: {self.streamed} of {self.seq.total} (run samples read: "
                f"{self.seq.last_index + 1})")
        self.client.watching = False
        ok, message = self.client.deactivate(
            timeout=cfg.service_timeout if completed else min(1.0, cfg.service_timeout))
        say("bridge deactivated" if ok else f"could not deactivate the bridge: {message}")
        summary = summarise(self.seq, self.arm, completed, self.failure)
        self.code = self.finish(summary)
        if completed:
            self.wait_models()
            # Stay on the graph a moment: the last references may still be in flight to slow
            # subscribers (a reliable writer that disappears takes its unacknowledged samples along).
            self.client.spin(cfg.linger)
        return self.code

    def behind(self) -> list[str]:
        """Name the model nodes that have not yet answered the run's last reference."""
        last = self.last_ref_stamp if self.last_ref_stamp is not None else -1
        return [m for m in self.cfg.models if self.model_last.get(m, -1) < last]

    def wait_models(self) -> None:
        """Stay until every model node has answered the run's last reference (``model_timeout`` s).

        A lockstep run is streamed at once and stepped faster than a loaded model node computes: the
        graph stops the model nodes when ``move`` leaves, so leaving first would lose their last
        outputs (a loaded run once lost the FEM node's last 31). Not answered within the timeout: said,
        and the comparison lacks those samples (the exit status is the arm's, not the models').
        """
        start = self.clock()
        while self.behind() and self.clock() - start < self.cfg.model_timeout:
            self.client.spin_once()
        late = self.behind()
        waited = self.clock() - start
        if late:
            error(f"move: WARNING: {', '.join(self._name(MODEL_TOPICS[m]) for m in late)} had not "
                  f"answered the last reference after {self.cfg.model_timeout:g} s: the comparison "
                  "will lack their last samples")
        elif waited > 0.05:
            say(f"model nodes answered the last reference {waited:.2f} s after the run")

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
                    # the model nodes the run depended on: the bag check wants their outputs too
                    "models": list(cfg.models),
                })
            except OSError as exc:
                error(f"move: cannot write the summary to {cfg.summary_file}: {exc}")
                return EXIT_FAILED
            say(f"summary written to {path}")
        return verdict(summary, cfg)

    def abort(self) -> None:
        """Best-effort deactivation after an interrupt."""
        if self.activated and self.phase != "done":
            try:
                ok, message = self.client.deactivate(timeout=1.0)
                say("interrupted: bridge deactivated" if ok else f"interrupted: {message}")
            except Exception as exc:  # the context may already be shut down
                say(f"interrupted: could not deactivate the bridge ({exc})")


def verdict(summary: Summary, cfg: MoveConfig) -> int:
    """Return the exit status of a summarised run (0 within tolerance, 1 failed, 3 outside); say it."""
    if not summary.completed:
        error(f"move failed: {summary.failure}")
        return EXIT_FAILED
    if not summary.within(cfg.goal_tolerance_mm, cfg.goal_tolerance_deg):
        error(f"move completed but the end effector is outside the goal tolerance "
              f"({summary.goal_position_error_mm:.2f} mm > {cfg.goal_tolerance_mm:g} mm or "
              f"{abs(summary.goal_pitch_error_deg):.3f} deg > {cfg.goal_tolerance_deg:g} deg)")
        return EXIT_GOAL
    say(f"done: goal reached within {cfg.goal_tolerance_mm:g} mm / {cfg.goal_tolerance_deg:g} deg")
    return EXIT_OK
