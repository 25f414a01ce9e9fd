"""``dbm_feedforward``: the inverted DBM as a feedforward node (thin shell around feedforward.py).

Parameters: ``models_file`` (default: the shipped Table 2 file; it must hold models for all four
joints, a file without one is refused naming it, exit 2), ``model`` (``linear`` | ``sdp``),
``position_tolerance_deg`` (0.05: how far a reference may be from the plan).

Subscribes ``/arm/planned_trajectory`` (latched; positions converted from rad to degrees, the
models' unit) and ``/arm/reference``; publishes ``/arm/dbm/feedforward`` (sensor_msgs/JointState,
``effort`` = u, ``position``/``velocity`` = the reference, ``header.stamp`` = the reference's
stamp) for every valid reference sample. A reference that does not match the plan (by
time_from_start and position) or carries NaN is rejected with a logged reason and gets no
output. See :mod:`arm_dbm_model.feedforward` for the timing rule and the deviation form (the
start hold gets u = 0, the goal hold the model's holding input).

The whole plan is inverted once, when it arrives (linear models: one convolution and one
``lfilter`` per joint, < 1 ms for the 81-sample move; SDP models: the per-step inverse, and the
bounded inverse capped at ``feedforward.SDP_BOUNDED_NFEV`` evaluations where it saturates), so
each reference is a table look-up.
"""

from __future__ import annotations

import sys
import time
from typing import Any

from rclpy.node import Node
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from arm_description.cli_help import print_help
from arm_description.interfaces import DBM_FEEDFORWARD, JOINT_NAMES, PLANNED_TRAJECTORY, REFERENCE
from arm_description.messages import MessageError, duration_s, reference_sample
from arm_description.ros_common import control_qos, flush_publishers, latched_qos, run_node

from .models_io import ModelFileError, default_models_path, load_models
from .tf import ModelError

#: the node's parameters and their defaults: declared from here and printed by ``--help``
#: (test/test_help.py checks them)
PARAMETERS: dict[str, Any] = {"models_file": "", "model": "linear", "position_tolerance_deg": 0.05}


class DbmFeedforwardNode(Node):
    """Publishes the DBM feedforward for each /arm/reference sample."""

    def __init__(self, **kw: Any) -> None:
        """Load the models and set up the topics."""
        super().__init__("dbm_feedforward", **kw)
        for name, default in PARAMETERS.items():
            self.declare_parameter(name, default)
        path = str(self.get_parameter("models_file").value) or str(default_models_path())
        kind = str(self.get_parameter("model").value)
        tol = float(self.get_parameter("position_tolerance_deg").value)
        models = load_models(path, require_joints=JOINT_NAMES)  # the feedforward drives all four
        # imported here, at start and not for --help: scipy's import takes ~1.7 s (2.4 s for --help)
        from .feedforward import FeedforwardPlanner

        self.planner = FeedforwardPlanner(models, kind, position_tol_deg=tol)
        self.get_logger().info(f"models {path} ({kind}), joints {list(self.planner.joints)}")
        for j in self.planner.joints:  # the identification's sanity flags: never used silently
            for flag in models.joints[j].linear_stats.get("flags", []) if kind == "linear" else []:
                self.get_logger().warning(f"model of {j!r} flagged by its identification: {flag}")
        self.pub = self.create_publisher(JointState, DBM_FEEDFORWARD, control_qos())
        self.create_subscription(JointTrajectory, PLANNED_TRAJECTORY, self.on_plan, latched_qos())
        self.create_subscription(JointTrajectory, REFERENCE, self.on_reference, control_qos())
        self.rejected = 0

    def on_plan(self, msg: JointTrajectory) -> None:
        """Invert the models over a new plan."""
        t0 = time.perf_counter()
        try:
            times = [duration_s(p.time_from_start) for p in msg.points]
            pos = [list(p.positions) for p in msg.points]
            table = self.planner.set_plan(list(msg.joint_names), times, pos)
        except (ModelError, ValueError) as exc:
            self.planner.plan = None
            self.get_logger().error(f"planned trajectory rejected: {exc}")
            return
        ms = 1e3 * (time.perf_counter() - t0)
        form = self.planner.models.form
        self.get_logger().info(
            f"plan of {len(times)} samples inverted in {ms:.1f} ms ({table.methods}, form {form})"
        )

    def on_reference(self, msg: JointTrajectory) -> None:
        """One reference sample -> one feedforward message (or a logged rejection).

        Read by the shared rule (:func:`arm_description.messages.reference_sample`): positions
        required, velocities optional (zero when absent), in joint order.
        """
        try:
            s = reference_sample(msg.joint_names, msg.points, REFERENCE, required=("positions",),
                                 optional=("velocities",))
        except MessageError as exc:
            self._reject(str(exc))
            return
        u, reason = self.planner.lookup(JOINT_NAMES, s.time_from_start, s.positions, s.velocities)
        if u is None:
            self._reject(reason)
            return
        out = JointState()
        out.header.stamp = msg.header.stamp
        out.name = list(self.planner.joints)
        index = [JOINT_NAMES.index(j) for j in self.planner.joints]
        out.position = [s.positions[i] for i in index]
        if s.velocities:
            out.velocity = [s.velocities[i] for i in index]
        out.effort = [float(v) for v in u]
        self.pub.publish(out)

    def _reject(self, reason: str) -> None:
        self.rejected += 1
        self.get_logger().warning(f"reference rejected: {reason}", throttle_duration_sec=1.0)


def main(args: list[str] | None = None) -> int:
    """Run the node until SIGINT/SIGTERM (:func:`arm_description.ros_common.run_node`); 2 on bad models."""
    return run_node("dbm_feedforward", args, lambda _stop: DbmFeedforwardNode(),
                    help=lambda: print_help("dbm_feedforward", __doc__, parameters=PARAMETERS),
                    errors={ModelFileError: 2, ModelError: 2},
                    # a recorder a few samples behind still gets the last outputs (a destroyed
                    # reliable writer takes its unacknowledged samples along)
                    finish=lambda node, _ex, _stop, _status: flush_publishers(node, 2.0) and None)


if __name__ == "__main__":
    sys.exit(main())
