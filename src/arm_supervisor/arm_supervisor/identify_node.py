"""``ros2 run arm_supervisor identify``: the PRBS identification experiment of section 5, end to end.

1. Optionally starts a simulated bridge (``--plant physics|table2``: ``daq_bridge`` with backend sim,
   lockstep timing) and, unless ``--no-record``, the ``recorder`` (into ``OUT/bag``), each its own
   process (logs in ``OUT/logs``). Without ``--plant`` a running bridge is used (the real arm).
   Under a namespace (``--ros-args -r __ns:=/arm1``) the children run in it too, ``/clock``
   remapped to ``/arm1/clock`` as ``graph --namespace`` does (:mod:`arm_supervisor.namespaces`):
   the bag holds ``/arm1/joint_states``, ``/arm1/arm/command``, ``/arm1/clock``, ...
2. Waits until the bridge publishes ``/joint_states``, subscribes ``/arm/command`` and offers
   ``/arm/activate`` / ``/arm/deactivate``, and the recorder is matched. Refuses to run when another
   node (a servo) publishes ``/arm/command``.
3. Calls ``/arm/activate`` and streams the ``/arm/command`` samples ahead of the bridge (direct
   input, docs/DESIGN.md section 7): each ``/joint_states`` sample t_k tops the stream up to
   t_k + ``--command-lead`` samples (default 2), each command stamped with the sample at which it
   applies: the position-aware multi-level PRBS with a slow outer loop of
   :mod:`arm_supervisor.experiment` on all four joints at once (``--samples``, 2000 by default),
   with a progress bar; the guard's look-ahead grows by the lead (it sees the angles that much
   earlier). After the last sample it sends u = 0. The bridge must be in direct-input mode
   (``control: direct``; the bridge ``identify`` starts is): otherwise exit 1 naming the parameter.
4. Calls ``/arm/deactivate``, stops the recorder (the bag is finalised), stops the bridge it started.
5. Unless ``--no-fit``: writes the experiment's samples (``OUT/identification_data.csv``, u = the
   applied input of :data:`arm_supervisor.runio.APPLIED_U_CONVENTION`, y = measured angle in
   degrees, every value exact) and identifies the models from the same samples
   (:func:`arm_dbm_model.identification.identify`, what ``dbm_identify`` runs on that CSV;
   :mod:`arm_supervisor.identify_fit`), writing the models file (``--models-out``, default
   ``OUT/models.yaml``), the Fig. 7-style figure (``OUT/fig7.png``) and ``OUT/report.md``.
   The fit starts where every joint has entered its band (``PrbsExperiment.fit_start``: the
   transient from the release pose is left out, ``dbm_identify --skip``; ``--fit-from auto``: so
   when the gravity offset is on; on the table2 plant, whose models are deviations from the release
   angle, from the first sample), estimates the input
   operating point (u0) of every joint and, for the joints that needed a gravity-holding offset,
   the state-dependent input offset u_g(q) with the pole fixed at 1 (``dbm_identify --gravity
   --integrator``; with the gravity offset on, the experiment starts with a trim phase of
   :data:`TRIM_SAMPLES` that measures the holding input on the arm, left out of the fit;
   ``--gravity-model off`` fits linear models with a constant u0 only). The sanity checks of
   ``dbm_identify`` (poles outside the unit circle; step-test speed against eq. 19, > 30 % off) are printed as
   ``identify: warning: ...``, and recorded in ``identify.json`` (``warnings``) and the report.
   ``OUT/identify.json`` records what ran (configuration, experiment summary, stamps, files).

A watchdog fails the run when ``/joint_states`` stop for ``joint_state_timeout`` s or the bridge
reports e-stop or watchdog. Exit status: 0 done; 1 runtime failure (graph not ready, activation
refused, bridge stopped, recorder or fit failed); 2 bad arguments; 130 interrupted (the bridge is
deactivated and the recording finalised first).

Arguments: ``--samples N``, ``--seed S``, ``--out DIR`` (default ``runs/identify_<UTC>``, ``..._NS``),
``--models-out FILE``, ``--plant physics|table2``, ``--rig default|nominal|PATH``, ``--rig-seed N``,
``--bridge-seed S``, ``--center DEG x4``,
``--lookahead S``, ``--margin DEG``, ``--gravity-offset auto|on|off``, ``--gravity-model auto|on|off``,
``--fit-from auto|band|start``,
``--no-record``, ``--no-fit``, ``--sdp``, ``--wait-timeout S``,
``--joint-state-timeout S``, ``--command-lead N``. ROS arguments after ``--ros-args`` are passed to rclpy.

This module is the ROS conversation only (the command publisher, the ``/joint_states``
subscription, ``main`` through :func:`arm_description.ros_common.run_node`); the experiment's
stream, phases and progress are :class:`arm_supervisor.identify_run.IdentifyRun`, the children, the
fit and the record :class:`arm_supervisor.identify_session.IdentifySession` (both ROS-free).
"""

from __future__ import annotations

import os
import sys
from typing import Any

import numpy as np
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.utilities import remove_ros_args
from sensor_msgs.msg import JointState

from arm_description.cli_help import print_help, wants_help
from arm_description.interfaces import CLOCK, COMMAND, JOINT_NAMES, JOINT_STATES, RECORDER_STATUS, clock_topic
from arm_description.messages import MessageError, joint_vector
from arm_description.params import ArmParams, ParameterError
from arm_description.ros_common import (
    ParameterFailure,
    control_qos,
    flush_publishers,
    init_ros,
    joint_state,
    run_node,
    time_to_ns,
)
from arm_description.rosenv import network_env_problem

from .bridge_client import (
    EXIT_FAILED,
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_USAGE,
    BridgeClient,
    RunFailure,
    UsageError,
    matched_counts,
)
from .experiment import ExperimentError
from .identify_config import IdentifyConfig, argument_parser, build_config
from .identify_run import CommandGraph, IdentifyRun, say
from .identify_session import IdentifySession
from .namespaces import namespace_in_ros_args


class IdentifyNode(Node):
    """The ``identify`` node: the command publisher and ``/joint_states`` around one :class:`IdentifyRun`."""

    def __init__(self, cfg: IdentifyConfig, arm: ArmParams, expect_recorder: bool, stop: Any) -> None:
        """Create the publisher, subscription, bridge client and the run (nothing is sent yet)."""
        super().__init__("identify")
        if cfg.plant is not None:
            self.follow_the_bridges_clock()
        self.client = BridgeClient(self, cfg.service_timeout, stop=stop)
        qos = control_qos()
        self.cmd_pub = self.create_publisher(JointState, COMMAND, qos)
        self.js_sub = self.create_subscription(JointState, JOINT_STATES, self.on_joint_states, qos)
        self.recorder_matched: dict[str, int] | None = None  # the recorder's report (None: none yet)
        if expect_recorder:
            from diagnostic_msgs.msg import DiagnosticArray

            from arm_description.ros_common import latched_qos

            self.create_subscription(DiagnosticArray, RECORDER_STATUS, self._on_recorder_status,
                                     latched_qos())
        self.runner = IdentifyRun(cfg, arm, expect_recorder, self.client, publish=self._command,
                                  graph=self.graph, namespace=self.get_namespace())

    def follow_the_bridges_clock(self) -> None:
        """Run on the lockstep bridge's clock (``use_sim_time``), as its children do, where it can hear it.

        Under a namespace the bridge identify starts publishes ``/NS/clock``; identify's own clock
        subscription is the global ``/clock`` unless the command line remapped it
        (``-r /clock:=/arm1/clock``): without that identify keeps the wall clock and says so.
        """
        want = clock_topic(self.get_namespace())
        heard = self.resolve_topic_name(CLOCK)
        if heard != want:
            say(f"identify's own clock stays wall time: it would listen on {heard}, the bridge publishes "
                f"{want} (add `-r {CLOCK}:={want}` to identify's --ros-args)")
            return
        self.set_parameters([Parameter("use_sim_time", Parameter.Type.BOOL, True)])

    def _on_recorder_status(self, msg: Any) -> None:
        self.recorder_matched = matched_counts(msg)

    def _command(self, stamp: int, u: np.ndarray) -> None:
        self.cmd_pub.publish(joint_state(JOINT_NAMES, stamp, effort=[float(v) for v in u]))

    def on_joint_states(self, msg: JointState) -> None:
        """Hand one sample (stamp, angles; None if malformed) to the run."""
        try:  # NaN kept: the experiment refuses it as a bad measurement and fails the run
            theta: np.ndarray | None = np.array(joint_vector(list(msg.name), list(msg.position),
                                                             JOINT_STATES, finite=False))
        except MessageError:
            theta = None
        self.runner.on_joint_state(time_to_ns(msg.header.stamp), theta)

    def graph(self) -> CommandGraph:
        """Read the counts :func:`arm_supervisor.identify_run.missing` needs off the graph."""
        return CommandGraph(joint_state_publishers=self.js_sub.get_publisher_count(),
                            command_subscribers=self.count_subscribers(COMMAND),
                            command_matched=self.cmd_pub.get_subscription_count(),
                            joint_state_subscribers=self.count_subscribers(JOINT_STATES),
                            command_publishers=self.count_publishers(COMMAND),
                            namespace=self.get_namespace(), recorder_matched=self.recorder_matched)


def main(args: list[str] | None = None) -> int:
    """Entry point of ``identify``: run_node's shape; the exit status (module docstring)."""
    if wants_help(args):  # before rclpy.init and before OUT exists: the options, exit 0
        return int(print_help("identify", __doc__, parser=argument_parser()))
    raw = list(sys.argv if args is None else ["identify", *args])
    try:
        own = remove_ros_args(raw)[1:]
    except Exception:  # rcl cannot parse the ROS arguments (a missing --params-file): say why, exit 2
        try:
            init_ros(raw, "identify")
        except ParameterFailure as exc:
            return exc.report()
        raise
    try:
        cfg, arm = build_config(own, namespace=namespace_in_ros_args(raw, "identify"))
    except (UsageError, ParameterError, ExperimentError) as exc:
        print(f"error: identify: {exc}", file=sys.stderr, flush=True)
        return EXIT_USAGE
    problem = network_env_problem(dict(os.environ))
    if problem is not None:
        print(f"error: identify: refusing to start ROS processes: {problem}", file=sys.stderr, flush=True)
        return EXIT_USAGE
    session = IdentifySession(cfg, arm)
    nodes: list[IdentifyNode] = []

    def make(stop: Any) -> IdentifyNode:
        node = IdentifyNode(cfg, arm, cfg.record, stop)  # first: its namespace is the children's
        try:
            session.start_children(node.get_namespace())
        except BaseException:
            node.destroy_node()
            raise
        nodes.append(node)
        return node

    def finish(node: IdentifyNode, _executor: Any, _stop: Any, status: int) -> int:
        code = status
        if not session.ran:  # the spin ended by an interrupt (or shutdown), not by the run
            session.runner = session.runner or node.runner
            session.interrupted()
            code = EXIT_INTERRUPTED
        # the recorder may be behind a lockstep run (after a failure the bridge may be dead: a dead
        # subscriber would hold the wait to its end)
        if code == EXIT_OK and not flush_publishers(node, 5.0):
            print("identify: warning: a subscriber had not received every command within 5 s",
                  file=sys.stderr, flush=True)
        return code

    code = run_node("identify", raw, make, spin=lambda node, _ex, _stop: session.run(node.runner),
                    finish=finish, errors={RunFailure: EXIT_FAILED},
                    executor_factory=lambda: nodes[0].client.executor)
    return session.finish(code) if session.started else code


if __name__ == "__main__":
    sys.exit(main())
