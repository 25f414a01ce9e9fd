"""The move's run without ROS (arm_supervisor.move_run): pacing, phases, watchdog, verdict.

A small in-process lockstep bridge stands in for the ROS transport (``LockstepBridge``): it keeps
the sample clock, applies the reference stamped for each sample (the arm follows it exactly, or
with a given offset) and reports the sample back, as daq_bridge's servo does in lockstep. The
run under test is the real :class:`MoveRun` with the real planner, sequencer and summary; the
system tests (test/test_system_move.py) run the same logic through the real graph.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from arm_description.interfaces import ACTIVATED_FROM
from arm_description.params import load_arm
from arm_description.trajectory import Trajectory, plan_paper_move
from arm_supervisor.bridge_client import RunFailure
from arm_supervisor.move_config import PARAMETERS, MoveConfig, build_config
from arm_supervisor.move_ready import GraphView, missing
from arm_supervisor.move_run import (
    RAMP,
    RAMP_LOCKSTEP,
    MoveRun,
    lookahead_samples,
    origin_after,
    planned_content,
    point_content,
    reference_content,
    stream_limit,
)
from arm_supervisor.supervisor import MoveSequencer, ReferencePoint, summarise

ARM = load_arm()
PERIOD = 40_000_000
DEPTH = 1000


class LockstepBridge:
    """The bridge conversation of BridgeClient, in process: one sample per spin_once (see module doc)."""

    def __init__(self, theta0: np.ndarray, timing: str = "lockstep", offset_deg: float = 0.0,
                 models: tuple[str, ...] = (), stop_after: int | None = None, activate_ok: bool = True,
                 control: str = "servo", slow_models: int = 0, mute_models_at: int | None = None,
                 unseen: int = 0, after_run_at: int | None = None) -> None:
        self.run: MoveRun | None = None
        #: the client's note that the bridge went to watchdog after the run's last sample, reported
        #: while move has read this many run samples (move behind the bridge)
        self.after_run_at = after_run_at
        self.after_run = ""
        self.run_end_ns: int | None = None
        #: slow model nodes answer one queued reference per ``slow_models`` spin_once (a loaded node);
        #: mute ones stop answering the references from this many run samples on
        self.slow_models = slow_models
        self.mute_models_at = mute_models_at
        self.model_queue: list[int] = []
        self.spins = 0
        #: samples stepped before the activation's answer reaches the run, unseen by it (a backlog)
        self.unseen = unseen
        self.named: int | None = None
        self.values = {"timing": timing}
        self.control: str | None = control
        self.failure = ""
        self.watching = False
        self.on_state: Any = None
        self.theta = np.asarray(theta0, dtype=float)
        self.offset = math.radians(offset_deg)
        self.stamp = 10 * PERIOD
        self.now = 0.0
        self.refs: dict[int, ReferencePoint] = {}
        self.published: list[tuple[int, int]] = []  # (stamp, newest stamp seen when published)
        self.batches: list[int] = []  # references released per /joint_states
        self.models = models
        self.stop_after = stop_after
        self.samples = 0
        self.activate_ok = activate_ok
        self.active = False
        self.calls: list[str] = []
        self.plans: list[tuple[Trajectory, int]] = []

    def publish(self, point: ReferencePoint, stamp: int) -> None:
        assert stamp not in self.refs or not self.active, f"reference {stamp} published twice"
        self.refs[stamp] = point
        self.published.append((stamp, self.stamp))
        if self.slow_models:
            self.model_queue.append(stamp)
            return
        self._answer(stamp)

    def _answer(self, stamp: int) -> None:
        assert self.run is not None
        seq = self.run.seq
        if self.mute_models_at is not None and seq is not None and seq.origin_ns is not None \
                and stamp >= seq.origin_ns + self.mute_models_at * PERIOD:
            return
        for m in self.models:  # the model nodes answer every reference with its stamp
            self.run.on_model(m, stamp)

    def publish_plan(self, traj: Trajectory, stamp: int) -> None:
        self.plans.append((traj, stamp))

    def graph(self) -> GraphView:
        return GraphView(joint_state_publishers=1, reference_subscribers=1 + len(self.models),
                         model_publishers={m: 1 for m in self.models})

    def clock(self) -> float:
        return self.now

    # --- BridgeClient's interface
    def services_missing(self) -> list[str]:
        return []

    def wait_ready(self, missing_fn: Any, timeout: float, settle: float) -> float:
        start = self.now
        while missing_fn():
            self.spin_once()
            if self.now - start > timeout:
                raise RunFailure(f"the graph was not ready after {timeout:g} s; missing: {missing_fn()}")
        return self.now - start

    def spin(self, seconds: float) -> None:
        end = self.now + seconds
        while self.now < end:
            self.spin_once()

    def catch_up(self, newest: Any, period: float, limit: float = 1.0) -> None:
        """Nothing is queued here: each sample reaches the run as it is taken."""

    def spin_once(self, timeout: float = 0.02) -> None:
        self.now += 0.04
        self.spins += 1
        if self.model_queue and self.spins % self.slow_models == 0:
            self._answer(self.model_queue.pop(0))
        if self.stop_after is not None and self.samples >= self.stop_after:
            return  # the bridge died: no more samples
        nxt = self.stamp + PERIOD
        if self.active and self.values["timing"] == "lockstep" and nxt not in self.refs \
                and self.run is not None and self.run.seq is not None and self.run.seq.origin_ns is not None \
                and nxt >= self.run.seq.origin_ns and not self.run.seq.done:
            raise AssertionError(f"lockstep bridge starved at {nxt}: no reference streamed")
        self.stamp = nxt
        if self.active and nxt in self.refs:
            self.theta = self.refs[nxt].positions + self.offset
        assert self.run is not None
        seq = self.run.seq
        if self.after_run_at is not None and seq is not None and seq.last_index + 1 >= self.after_run_at:
            assert self.run_end_ns == seq.stamp_of(seq.total - 1)  # move told the client its run's end
            self.after_run = "the bridge went to 'watchdog' at 99.000 s, after the run's last sample"
        before = len(self.published)
        self.samples += 1
        self.run.on_joint_state(self.stamp, self.theta.copy())
        if self.active:
            self.batches.append(len(self.published) - before)

    def activate(self) -> tuple[bool, str]:
        self.calls.append("activate")
        self.active = self.activate_ok
        if not self.activate_ok:
            return False, "an e-stop is latched"
        if not self.unseen:
            return True, "active"
        self.stamp += self.unseen * PERIOD  # stepped neutral: the run has not seen them
        self.named = self.stamp + PERIOD
        return True, "active" + ACTIVATED_FROM.format(stamp=self.named)

    def deactivate(self, timeout: float | None = None) -> tuple[bool, str]:
        self.calls.append("deactivate")
        self.active = False
        return True, "inactive"


def _cfg(tmp_path: Path, **change: Any) -> MoveConfig:
    params = dict(PARAMETERS)
    params.update({"models": [""], "summary_file": str(tmp_path / "summary.json")})
    cfg = build_config(params, [])
    return replace(cfg, settle=0.0, linger=0.0, **change)


def _run(tmp_path: Path, bridge_kw: dict[str, Any] | None = None, theta0: np.ndarray | None = None,
         **change: Any) -> tuple[int, MoveRun, LockstepBridge]:
    traj = plan_paper_move()
    cfg = _cfg(tmp_path, **change)
    bridge = LockstepBridge(traj.q[0] if theta0 is None else theta0, models=cfg.models, **(bridge_kw or {}))
    run = MoveRun(cfg, ARM, traj, bridge, publish=bridge.publish, publish_plan=bridge.publish_plan,
                  graph=bridge.graph, depth=DEPTH, clock=bridge.clock)
    bridge.run = run
    return run.run(), run, bridge


def test_point_content_rounds_time_and_copies_the_numbers() -> None:
    c = point_content(np.array([1, 2, 3, 4]), [0.5] * 4, np.zeros(4), 0.32)
    assert c.positions == (1.0, 2.0, 3.0, 4.0) and c.time_from_start_ns == 320_000_000
    assert point_content([0.0] * 4, [0.0] * 4, [0.0] * 4, -1e-12).time_from_start_ns == 0
    seq = MoveSequencer(plan_paper_move(), 0.04, hold_start=2, hold_goal=2)
    ref = reference_content(seq.point(10))
    np.testing.assert_array_equal(ref.positions, seq.trajectory.q[8])
    assert ref.time_from_start_ns == 320_000_000


def test_planned_content_has_every_sample_from_time_zero() -> None:
    traj = plan_paper_move()
    pts = planned_content(traj)
    assert len(pts) == traj.n_samples == 81
    assert pts[0].time_from_start_ns == 0 and pts[-1].time_from_start_ns == 3_200_000_000
    np.testing.assert_array_equal(pts[40].accelerations, traj.qdd[40])


def test_pacing_rule_numbers() -> None:
    assert lookahead_samples(0.5, 0.04, DEPTH) == 12  # round(12.5) (banker's rounding) = 12
    assert lookahead_samples(60.0, 0.04, DEPTH) == DEPTH // 2  # half the topics' depth at most
    assert lookahead_samples(1e-6, 0.04, DEPTH) == 1  # at least one sample
    assert stream_limit("lockstep") == RAMP_LOCKSTEP and stream_limit("realtime") == RAMP + 1
    assert stream_limit(None) == RAMP + 1
    seq = MoveSequencer(plan_paper_move(), 0.04)
    assert origin_after(1_000, 0.05, seq) == 1_000 + 2 * PERIOD  # ceil(1.25) = 2 samples
    assert origin_after(1_000, 0.0, seq) == 1_000 + 2 * PERIOD  # never fewer than 2
    assert origin_after(1_000, 0.2, seq) == 1_000 + 5 * PERIOD


def test_missing_names_every_absent_piece(tmp_path: Path) -> None:
    cfg = replace(_cfg(tmp_path), models=("fem", "dbm"), wait_for_recorder=True, wait_for_nodes=("servo",))
    got = missing(cfg, GraphView(), False, None, ["the service /arm/activate (daq_bridge)"])
    assert got[0] == "a publisher of /joint_states (daq_bridge)"
    assert "an /arm/status message of the bridge (its control mode)" in got
    assert "a publisher of /arm/fem/feedforward (fem_feedforward)" in got
    assert "4 matched subscribers of /arm/reference (daq_bridge, 2 model node(s), recorder), have 0" in got
    assert "the recorder's subscription of /arm/dbm/feedforward" in got and "the node 'servo'" in got
    view = GraphView(joint_state_publishers=1, reference_subscribers=4, model_publishers={"fem": 1, "dbm": 1},
                     subscribers={t: {"recorder"}
                                  for t in ("joint_states", "arm/fem/feedforward", "arm/dbm/feedforward")},
                     node_names={"servo"})
    assert missing(cfg, view, False, "servo", []) == ["a message on /joint_states",
                                                      "the recorder's report on its subscriptions"]
    # the recorder's own report: it has matched every publisher move depends on
    view.publishers = {"joint_states": 1, "arm/fem/feedforward": 1, "arm/dbm/feedforward": 1}
    view.recorder_matched = {"/joint_states": 1, "/arm/fem/feedforward": 1, "/arm/dbm/feedforward": 0}
    assert missing(cfg, view, True, "servo", []) == [
        "the recorder matched to the publishers of /arm/dbm/feedforward (0 of 1)"]
    view.recorder_matched["/arm/dbm/feedforward"] = 1
    assert missing(cfg, view, True, "servo", []) == []
    # open_loop: the bridge takes a model's output, not the references (it does not subscribe to them)
    view.reference_subscribers = 3
    assert missing(cfg, view, True, "servo", []) == [
        "4 matched subscribers of /arm/reference (daq_bridge, 2 model node(s), recorder), have 3"]
    assert missing(cfg, view, True, "open_loop", []) == [
        "the bridge's subscription of /arm/fem/feedforward or /arm/dbm/feedforward (control open_loop "
        "applies a model's input)"]
    view.subscribers["arm/fem/feedforward"] = {"recorder", "daq_bridge"}
    assert missing(cfg, view, True, "open_loop", []) == []


@pytest.mark.parametrize("timing", ["lockstep", "realtime"])
def test_every_sample_gets_one_reference_stamped_with_it_within_the_window(
        timing: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, run, bridge = _run(tmp_path, {"timing": timing}, lookahead=0.5)
    assert code == 0, capsys.readouterr()
    seq = run.seq
    assert seq is not None and seq.done
    stamps = sorted(s for s, _ in bridge.published)
    # the run's references: origin + k T for every run sample, each once, the first two samples after
    # the newest /joint_states at activation (lead 0.05 s)
    assert stamps == [seq.origin_ns + k * PERIOD for k in range(seq.total)]
    assert run.streamed == seq.total == 10 + 81 + 50
    limit = RAMP_LOCKSTEP if timing == "lockstep" else RAMP + 1
    assert max(bridge.batches) <= limit
    window = lookahead_samples(0.5, 0.04, DEPTH) * PERIOD
    assert all(stamp <= newest + window for stamp, newest in bridge.published)
    for stamp, point in bridge.refs.items():  # each is the reference of the sample it is stamped with
        np.testing.assert_array_equal(point.positions, seq.point((stamp - seq.origin_ns) // PERIOD).positions)
    assert bridge.calls == ["activate", "deactivate"]
    data = json.loads((tmp_path / "summary.json").read_text())
    assert data["completed"] and data["within_tolerance"] and data["references_streamed"] == seq.total
    assert data["lookahead_s"] == pytest.approx(0.48) and data["samples_skipped"] == 0
    assert data["goal_position_error_mm"] == pytest.approx(0.0, abs=1e-6)
    out = capsys.readouterr().out
    assert "move: done: goal reached within 5 mm / 0.5 deg" in out and "100 %" in out


def test_a_lockstep_run_fills_the_window_in_ramps_of_25(tmp_path: Path) -> None:
    code, _, bridge = _run(tmp_path, {"timing": "lockstep"}, lookahead=60.0)
    assert code == 0
    assert bridge.batches[:3] == [RAMP_LOCKSTEP] * 3  # far ahead, at most 25 per sample


def test_arm_off_the_planned_start_is_refused_before_activation(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    start = plan_paper_move().q[0].copy()
    start[2] += math.radians(3.0)
    code, _, bridge = _run(tmp_path, theta0=start)
    assert code == 2 and bridge.calls == [] and not bridge.published
    err = capsys.readouterr().err
    assert "the arm is not at the planned start: joint 'elbow' is at" in err and "tolerance 2 deg" in err


def test_a_bridge_that_stops_publishing_fails_the_run_and_is_deactivated(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, run, bridge = _run(tmp_path, {"stop_after": 60})
    assert code == 1 and bridge.calls == ["activate", "deactivate"]
    captured = capsys.readouterr()
    assert "move: FAILED: the bridge stopped publishing /joint_states for 1.0" in captured.out
    # how far the stream got: every reference the bridge received (no model nodes here: no probe)
    assert 0 < run.streamed == len(bridge.published) < run.seq.total
    assert (f"move: references published: {run.streamed} of {run.seq.total} (run samples read: "
            f"{run.seq.last_index + 1})") in captured.out
    assert "error: move failed: the bridge stopped publishing" in captured.err
    assert not json.loads((tmp_path / "summary.json").read_text())["completed"]


def test_activation_refused_is_a_runtime_failure(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, run, _ = _run(tmp_path, {"activate_ok": False})
    assert code == 1 and run.phase == "done"
    assert "the bridge refused /arm/activate: an e-stop is latched" in capsys.readouterr().err


def test_outside_the_goal_tolerance_is_exit_3(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, _, _ = _run(tmp_path, {"offset_deg": 1.0})
    assert code == 3
    assert "outside the goal tolerance" in capsys.readouterr().err


def test_direct_input_bridge_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, _, bridge = _run(tmp_path, {"control": "direct"})
    assert code == 1 and bridge.calls == []
    assert "control direct" in capsys.readouterr().err


def test_model_nodes_are_probed_once_before_activation(tmp_path: Path) -> None:
    code, run, bridge = _run(tmp_path, models=("fem", "dbm"))
    assert code == 0
    first = bridge.published[0][0]
    assert run.seq is not None and first < run.seq.origin_ns  # the probe: before the run's stamps
    assert bridge.refs[first].phase == "hold_start"
    assert run.streamed == len(bridge.published) - 1 == run.seq.total


def test_silent_model_nodes_fail_the_probe(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    traj = plan_paper_move()
    cfg = replace(_cfg(tmp_path), models=("fem",), wait_timeout=1.0)
    bridge = LockstepBridge(traj.q[0])  # answers nothing on /arm/fem/feedforward
    run = MoveRun(cfg, ARM, traj, bridge, publish=bridge.publish, publish_plan=bridge.publish_plan,
                  graph=lambda: replace(bridge.graph(), reference_subscribers=2, model_publishers={"fem": 1}),
                  depth=DEPTH, clock=bridge.clock)
    bridge.run = run
    assert run.run() == 1 and bridge.calls == []
    assert "no answer on /arm/fem/feedforward to /arm/reference within 1 s" in capsys.readouterr().err


def test_from_current_plans_from_the_measured_pose(tmp_path: Path) -> None:
    start = plan_paper_move().q[0] + np.radians([2.0, -1.0, 1.5, 0.5])
    traj = plan_paper_move()
    cfg = replace(_cfg(tmp_path), from_current=True)
    bridge = LockstepBridge(start)
    run = MoveRun(cfg, ARM, None, bridge, publish=bridge.publish, publish_plan=bridge.publish_plan,
                  graph=bridge.graph, depth=DEPTH, clock=bridge.clock)
    bridge.run = run
    assert run.run() == 0
    assert run.traj is not None
    np.testing.assert_allclose(run.traj.q[0], start)
    np.testing.assert_allclose(run.traj.q[-1], traj.q[-1], atol=1e-6)
    assert bridge.plans[0][0] is run.traj


def test_abort_deactivates_only_an_active_unfinished_run(tmp_path: Path,
                                                         capsys: pytest.CaptureFixture[str]) -> None:
    traj = plan_paper_move()
    bridge = LockstepBridge(traj.q[0])
    run = MoveRun(_cfg(tmp_path), ARM, traj, bridge, publish=bridge.publish,
                  publish_plan=bridge.publish_plan, graph=bridge.graph, depth=DEPTH, clock=bridge.clock)
    run.abort()
    assert bridge.calls == []
    run.activated, run.phase = True, "run"
    run.abort()
    assert bridge.calls == ["deactivate"]
    assert "move: interrupted: bridge deactivated" in capsys.readouterr().out


def test_malformed_and_old_samples_are_ignored(tmp_path: Path) -> None:
    traj = plan_paper_move()
    bridge = LockstepBridge(traj.q[0])
    run = MoveRun(_cfg(tmp_path), ARM, traj, bridge, publish=bridge.publish,
                  publish_plan=bridge.publish_plan, graph=bridge.graph, depth=DEPTH, clock=bridge.clock)
    run.on_joint_state(100, traj.q[0])
    run.on_joint_state(100, traj.q[0] + 1.0)  # a duplicate stamp changes nothing
    run.on_malformed_joint_state()
    assert run.last_js is not None and run.last_js[0] == 100
    np.testing.assert_array_equal(run.last_js[1], traj.q[0])
    assert run.bad_js == 1


def test_unwritable_summary_is_a_failure(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "file").write_text("x")
    code, _, _ = _run(tmp_path, summary_file=str(tmp_path / "file" / "summary.json"))
    assert code == 1 and "cannot write the summary" in capsys.readouterr().err


def test_move_stays_until_lagging_model_nodes_have_answered_the_last_reference(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A lockstep run is streamed at once: slow model nodes are still answering when the arm is done."""
    traj = plan_paper_move()
    cfg = replace(_cfg(tmp_path), models=("fem", "dbm"))
    bridge = LockstepBridge(traj.q[0], models=cfg.models, slow_models=2)
    run = MoveRun(cfg, ARM, traj, bridge, publish=bridge.publish, publish_plan=bridge.publish_plan,
                  graph=bridge.graph, depth=DEPTH, clock=bridge.clock)
    bridge.run = run
    assert run.run() == 0
    assert run.last_ref_stamp is not None and run.behind() == []
    assert all(run.model_last[m] == run.last_ref_stamp for m in cfg.models)
    assert bridge.model_queue == []  # every reference answered before move left
    assert "model nodes answered the last reference" in capsys.readouterr().out


def test_model_nodes_that_stop_answering_are_said_after_the_timeout(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    traj = plan_paper_move()
    cfg = replace(_cfg(tmp_path), models=("fem",), model_timeout=2.0)
    bridge = LockstepBridge(traj.q[0], models=cfg.models, mute_models_at=100)
    run = MoveRun(cfg, ARM, traj, bridge, publish=bridge.publish, publish_plan=bridge.publish_plan,
                  graph=bridge.graph, depth=DEPTH, clock=bridge.clock)
    bridge.run = run
    t_done: list[float] = []
    conclude = run.conclude
    run.conclude = lambda: (t_done.append(bridge.now), conclude())[1]  # type: ignore[method-assign]
    assert run.run() == 0  # the arm reached its goal: the exit status is the arm's
    assert run.behind() == ["fem"]
    assert bridge.now - t_done[0] >= cfg.model_timeout  # it waited the whole timeout, then left
    err = capsys.readouterr().err
    assert "/arm/fem/feedforward had not answered the last reference after 2 s" in err


def test_a_stale_newest_sample_starts_the_run_after_the_sample_the_bridge_names(tmp_path: Path) -> None:
    """The run's newest /joint_states is 12 samples old at activation: nothing is stamped in the past."""
    code, run, bridge = _run(tmp_path, bridge_kw={"unseen": 12})
    assert code == 0 and bridge.named is not None and run.seq is not None
    assert run.seq.origin_ns == origin_after(bridge.named - PERIOD, run.cfg.lead, run.seq)
    run_stamps = [st for st, _ in bridge.published]
    assert min(run_stamps) >= bridge.named and run.seq.done
    assert summarise(run.seq, ARM, True, "").as_dict()["samples_skipped"] == 0


def test_a_watchdog_after_the_runs_last_sample_does_not_fail_a_run_move_is_behind(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The client reports the bridge's watchdog after the run (move behind): move reads on, exit 0."""
    code, run, bridge = _run(tmp_path, {"after_run_at": 100})
    out = capsys.readouterr().out
    assert code == 0 and run.seq is not None and run.seq.done, out
    assert "after the run's last sample (move is at run sample 101/141: it reads on)" in out, out
    assert out.count("after the run's last sample") == 1 and bridge.calls == ["activate", "deactivate"]
    assert json.loads((tmp_path / "summary.json").read_text())["completed"] is True
