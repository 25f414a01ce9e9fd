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

This module is the ROS conversation only (messages, publishers, subscriptions, ``main`` through
:func:`arm_description.ros_common.run_node`); the run itself, its phases, pacing and verdict are
:class:`arm_supervisor.move_run.MoveRun` (ROS-free).
"""

from __future__ import annotations

import sys
from typing import Any

import numpy as np
from builtin_interfaces.msg import Duration
from rclpy.node import Node
from rclpy.utilities import remove_ros_args
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from arm_description import kinematics as kin
from arm_description.cli_help import print_help
from arm_description.interfaces import (
    JOINT_NAMES,
    JOINT_STATES,
    MODEL_TOPICS,
    PLANNED_TRAJECTORY,
    RECORDER_STATUS,
    REFERENCE,
)
from arm_description.messages import MessageError, joint_vector
from arm_description.params import ParameterError, load_arm
from arm_description.ros_common import (
    CONTROL_DEPTH,
    control_qos,
    flush_publishers,
    latched_qos,
    ns_to_time,
    run_node,
    time_to_ns,
)
from arm_description.trajectory import PlanError, Trajectory

from .bridge_client import (
    EXIT_GOAL,
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_USAGE,
    BridgeClient,
    UsageError,
    matched_counts,
)
from .move_config import BOUNDS, PARAMETERS, argument_parser, build_config
from .move_ready import GraphView, recorder_topics
from .move_run import MoveRun, PointContent, planned_content, reference_content
from .supervisor import ReferencePoint, plan_move


def reference_message(point: ReferencePoint, stamp_ns: int) -> JointTrajectory:
    """Build the /arm/reference message of one sample: exactly one point, stamped t_k."""
    msg = JointTrajectory()
    msg.header.stamp = ns_to_time(stamp_ns)
    msg.joint_names = list(JOINT_NAMES)
    msg.points = [_point(reference_content(point))]
    return msg


def planned_message(traj: Trajectory, stamp_ns: int) -> JointTrajectory:
    """/arm/planned_trajectory: every planned sample with positions, velocities, accelerations, time."""
    msg = JointTrajectory()
    msg.header.stamp = ns_to_time(stamp_ns)
    msg.joint_names = list(traj.joint_names)
    msg.points = [_point(c) for c in planned_content(traj)]
    return msg


def _point(c: PointContent) -> JointTrajectoryPoint:
    pt = JointTrajectoryPoint()
    pt.positions = list(c.positions)
    pt.velocities = list(c.velocities)
    pt.accelerations = list(c.accelerations)
    ns = c.time_from_start_ns
    pt.time_from_start = Duration(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
    return pt


def declare(node: Node) -> dict[str, Any]:
    """Declare the move's parameters; return their values."""
    out = {}
    for name, default in PARAMETERS.items():
        node.declare_parameter(name, default)
        out[name] = node.get_parameter(name).value
    return out


class MoveNode(Node):
    """The ``move`` node: parameters, plan, topics and the bridge client around one :class:`MoveRun`."""

    def __init__(self, argv: list[str], stop: Any) -> None:
        """Declare and check the parameters, plan; then the topics (none if the plan is refused).

        Raises UsageError / ParameterError (exit 2 via run_node); a refused plan is kept in
        :attr:`refusal` and said by :meth:`run_move` (before any topic exists).
        """
        super().__init__("move")
        cfg = build_config(declare(self), argv)
        arm = load_arm(cfg.arm_file or None)
        self.refusal = ""
        self.runner: MoveRun | None = None
        try:
            traj = None if cfg.from_current else plan_move(cfg.request, arm)
        except (PlanError, kin.KinematicsError) as exc:
            self.refusal = str(exc)
            return
        print(f"move: {cfg.request.describe()}" if not cfg.from_current else
              f"move: from the current pose to the goal of {cfg.request.describe()}", flush=True)
        self.client = BridgeClient(self, cfg.service_timeout, stop=stop)
        qos = control_qos()
        self.ref_pub = self.create_publisher(JointTrajectory, REFERENCE, qos)
        self.plan_pub = self.create_publisher(JointTrajectory, PLANNED_TRAJECTORY, latched_qos())
        self.js_sub = self.create_subscription(JointState, JOINT_STATES, self.on_joint_states, qos)
        self.cfg = cfg
        self.runner = MoveRun(cfg, arm, traj, self.client, publish=self._publish,
                              publish_plan=self._publish_plan, graph=self.graph_view, depth=CONTROL_DEPTH,
                              namespace=self.get_namespace())
        for m in cfg.models:
            self.create_subscription(JointState, MODEL_TOPICS[m], self._on_model(m), qos)
        self.recorder_matched: dict[str, int] | None = None  # the recorder's report (None: none yet)
        if cfg.wait_for_recorder:
            from diagnostic_msgs.msg import DiagnosticArray

            self.create_subscription(DiagnosticArray, RECORDER_STATUS, self._on_recorder_status,
                                     latched_qos())

    def _on_recorder_status(self, msg: Any) -> None:
        self.recorder_matched = matched_counts(msg)

    def executor_of(self) -> Any:
        """Return the executor the run spins (the bridge client's; a plain one after a refused plan)."""
        if self.runner is None:
            from rclpy.executors import SingleThreadedExecutor

            return SingleThreadedExecutor(context=self.context)
        return self.client.executor

    def on_joint_states(self, msg: JointState) -> None:
        """Hand one sample (stamp, angles) to the run; count a malformed one."""
        assert self.runner is not None
        try:
            theta = np.array(joint_vector(list(msg.name), list(msg.position), JOINT_STATES))
        except MessageError as exc:
            self.runner.on_malformed_joint_state()
            self.get_logger().warning(f"ignoring a malformed joint state: {exc}", throttle_duration_sec=2.0)
            return
        self.runner.on_joint_state(time_to_ns(msg.header.stamp), theta)

    def _on_model(self, model: str) -> Any:
        def cb(msg: JointState) -> None:
            assert self.runner is not None
            self.runner.on_model(model, time_to_ns(msg.header.stamp))

        return cb

    def _publish(self, point: ReferencePoint, stamp: int) -> None:
        self.ref_pub.publish(reference_message(point, stamp))

    def _publish_plan(self, traj: Trajectory, stamp: int) -> None:
        self.plan_pub.publish(planned_message(traj, stamp))

    def graph_view(self) -> GraphView:
        """Read the counts and names :func:`arm_supervisor.move_ready.missing` needs off the graph."""
        cfg = self.cfg
        view = GraphView(joint_state_publishers=self.js_sub.get_publisher_count(),
                         reference_subscribers=self.ref_pub.get_subscription_count(),
                         model_publishers={m: self.count_publishers(MODEL_TOPICS[m]) for m in cfg.models},
                         namespace=self.get_namespace())
        # who subscribes to /joint_states and the model topics: the recorder, and in open_loop the bridge
        view.subscribers = {t: {i.node_name for i in self.get_subscriptions_info_by_topic(t)}
                            for t in recorder_topics(cfg)}
        if cfg.wait_for_recorder:
            view.publishers = {t: self.count_publishers(t) for t in recorder_topics(cfg)}
            view.recorder_matched = self.recorder_matched
        if cfg.wait_for_nodes:
            view.node_names = set(self.get_node_names())
        return view

    def run_move(self) -> int:
        """Do the whole run (run_node's spin); return the exit status."""
        if self.runner is None:
            print(f"error: move refused before anything moved: {self.refusal}", file=sys.stderr, flush=True)
            return EXIT_USAGE
        return self.runner.run()


def _finish(node: MoveNode, _executor: Any, stop: Any, status: int) -> int:
    """Interrupted before the summary: deactivate, 130; a completed run: flush the references."""
    runner = node.runner
    code = status
    if stop and not (runner is not None and runner.code is not None):
        if runner is not None:
            runner.abort()
        print("move: interrupted", file=sys.stderr, flush=True)
        code = EXIT_INTERRUPTED
    elif stop and runner is not None and runner.code is not None:
        code = runner.code  # interrupted after the summary (lingering): keep the run's verdict
    # a completed run: the recorder may be behind a lockstep run (a failed one: the bridge may
    # be dead, and a dead subscriber would hold the wait to its end)
    if code in (EXIT_OK, EXIT_GOAL) and not flush_publishers(node, 5.0):
        print("move: warning: a subscriber had not received every reference within 5 s",
              file=sys.stderr, flush=True)
    return code


def main(args: list[str] | None = None) -> int:
    """Entry point of ``move``: run_node's shape; the exit status (docs/RUNNING.md)."""
    holder: list[MoveNode] = []

    def make(stop: Any) -> MoveNode:  # after rclpy.init: the ROS arguments are known to parse
        holder.append(MoveNode(remove_ros_args(sys.argv if args is None else args)[1:], stop))
        return holder[0]

    return run_node("move", args, make,
                    help=lambda: print_help("move", __doc__, parser=argument_parser(), parameters=PARAMETERS,
                                            bounds=BOUNDS),
                    spin=lambda node, _ex, _stop: node.run_move(), finish=_finish,
                    errors={UsageError: EXIT_USAGE, ParameterError: EXIT_USAGE},
                    executor_factory=lambda: holder[0].executor_of())


if __name__ == "__main__":
    sys.exit(main())
