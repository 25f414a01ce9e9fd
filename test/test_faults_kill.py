"""Fault tests: every node of the graph SIGKILLed mid-move, in turn; the supervisor beside a lone bridge.

``graph --timing realtime --no-compare -- --duration 8`` (the whole graph, physics sim at 25 Hz of
wall clock; the joint servo runs in the bridge, ``move`` streams the references 0.5 s ahead) and,
at the first progress line of move sample 40 or later, SIGKILL (a crash: no clean shutdown) of one
node. (Real time, not the graph's default lockstep: with the servo in the bridge a lockstep run
takes about a second of wall clock, so a kill triggered by a forwarded progress line landed after
the run had ended on a loaded machine.) Expected for every node:

* the run fails: ``graph`` exits non-zero and names the node that died (``<node> exited with
  status -9`` / ``failed with exit status -9``), everything else is torn down;
* the arm's outputs go neutral: the surviving bridge reports ``outputs neutral`` when it stops,
  and every /joint_states it publishes from then on has effort 0 (the supervisor gone: the graph
  tears down at once, within 1.5 s; a model node gone while the servo runs without feedforward
  leaves the loop intact: the graph stops the run after its 5 s task grace and the teardown
  deactivates the bridge: within 8 s). When the bridge itself is killed there is nothing left to
  drive the outputs: the simulated arm stops with its process; on hardware the DAQ's own watchdog
  must do it (docs/RELIABILITY.md);
* nothing recorded before the fault is lost beyond the recorder's stated bound: with the recorder
  alive the bag is finalised and holds every /joint_states sample from the first recorded one up to
  the kill without a gap, and the reference of every run sample recorded up to the kill; with the
  recorder killed, ``bag reindex`` recovers every sample received more than ``flush_interval``
  (0.5 s) + 0.5 s (delivery, scheduling) before the kill.

The graph tears the bridge down as soon as the supervisor dies, so the bridge's own reaction is
checked without the graph (``test_supervisor_killed_the_bridge_goes_neutral_by_itself``): a
lockstep ``daq_bridge`` (servo) and ``move`` alone, ``move`` SIGKILLed mid-move, the bridge left
running. Expected: the bridge applies the references already streamed, then, at the first sample
without one, the lockstep timeout (1 s wall) sets ``watchdog`` ("lockstep timeout: no reference for
the sample") and neutral outputs, held by the bridge itself (nobody deactivates it); never a sample
beyond the last streamed reference. With ``--lookahead 0.5`` the stream ends mid-move (at most
0.5 s of references ahead); with the graph's lockstep lookahead (60 s) the whole run was streamed
at activation and the bridge finishes the planned run before it goes neutral.

The supervisor cases run in the default suite (the bridge case is covered by test_system_move.py);
the others are marked slow (~25 s each).
"""

from __future__ import annotations

import itertools
import os
import re
import signal
import subprocess
import time
from pathlib import Path
from typing import Any

import pytest
from systest import exe, read_bag, stamp

pytestmark = pytest.mark.ros

NODES = ["daq_bridge", "fem_feedforward", "dbm_feedforward", "recorder", "move"]
FLUSH_INTERVAL = 0.5  # s, the recorder's default (config/recorder.yaml)
PERIOD = 40_000_000  # ns, 25 Hz
LOCKSTEP_TIMEOUT = 1.0  # s, the bridge's default
#: ns after the kill from which every output must be neutral. The supervisor gone: the graph's
#: teardown at once (move was its task; the bridge, SIGINTed, goes neutral). A model node gone while
#: the servo runs without feedforward: the control loop is intact, the graph stops the run after
#: its task grace (5 s) and the teardown deactivates the bridge.
NEUTRAL_WITHIN = {
    "move": 1_500_000_000,
    "fem_feedforward": 8_000_000_000,
    "dbm_feedforward": 8_000_000_000,
}


def _params() -> list[Any]:
    return [pytest.param(n, id=n, marks=[] if n == "move" else [pytest.mark.slow]) for n in NODES]


@pytest.mark.quiet_machine  # a real-time bridge (conftest._machine_share)
@pytest.mark.parametrize("victim", _params())
def test_node_killed_mid_move(victim: str, tmp_path: Path, ros_process: Any) -> None:
    """Expected: run fails naming the node, outputs neutral, recording kept within the bound."""
    out = tmp_path / "run"
    proc = ros_process(
        [exe("arm_supervisor", "graph"), "--timing", "realtime", "--out", str(out), "--no-compare", "--",
         "--duration", "8"],
        env={"PYTHONUNBUFFERED": "1", "MPLBACKEND": "Agg"},
    )
    assert proc.stdout is not None
    lines: list[str] = []
    pids: dict[str, int] = {}
    killed_at = None
    deadline = time.monotonic() + 150
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        lines.append(line)
        m = re.match(r"\[graph\] started (\w+) \(pid (\d+)\)", line)
        if m:
            pids[m.group(1)] = int(m.group(2))
        m = re.search(r"\[move\] move: move +sample (\d+)/(\d+)", line)
        if m and killed_at is None and int(m.group(1)) >= 40:
            os.kill(pids[victim], signal.SIGKILL)
            killed_at = time.time_ns()
    rest, _ = proc.communicate(timeout=60)
    text = "".join(lines) + rest
    assert killed_at is not None, "the move never got going:\n" + text[-4000:]
    # 1. the run fails and says which node died
    assert proc.returncode not in (0, None), text[-4000:]
    assert re.search(rf"{victim} (exited|failed) with (exit )?status -9", text), text[-4000:]
    # 2. the outputs go neutral
    if victim != "daq_bridge":
        assert re.search(r"\[daq_bridge\].*outputs neutral", text), text[-4000:]
    bag = out / "bag"
    if victim == "recorder":
        assert not (bag / "metadata.yaml").is_file()
        assert "reindex" in text, text[-3000:]
        res = subprocess.run(
            [exe("arm_supervisor", "bag"), "reindex", str(bag)], capture_output=True, text=True, timeout=60
        )
        assert res.returncode == 0, res.stdout + res.stderr
    else:
        assert (bag / "metadata.yaml").is_file(), text[-3000:]
    msgs = read_bag(bag)
    js = msgs["/joint_states"]
    if victim not in ("recorder", "daq_bridge"):
        late = [m for t, m in js if t > killed_at + NEUTRAL_WITHIN[victim]]
        assert all(list(m.effort) == [0.0] * 4 for m in late), (
            f"non-zero effort after the {victim} died: {[list(m.effort) for m in late][:5]}"
        )
    # 3. the recording before the fault: contiguous samples up to the kill (minus the stated bound)
    period = 40_000_000
    bound = int((FLUSH_INTERVAL + 0.5) * 1e9) if victim == "recorder" else 200_000_000
    active = [
        stamp(m)
        for _, m in msgs.get("/arm/status", [])
        if any(kv.key == "state" and kv.value == "active" for st in m.status for kv in st.values)
    ]
    if victim == "recorder" and not active:
        # Lockstep runs several times faster than real time: the activation may lie inside the
        # last unflushed second of wall time the recorder's bound allows it to lose. The bound
        # itself (recording ends < FLUSH_INTERVAL + 0.5 s of wall time before the kill) is checked below.
        run_start = max((stamp(m) for _, m in msgs.get("/arm/reference", [])), default=0)
    else:
        assert active, "no /arm/status with state active recorded"
        run_start = min(active)  # the bridge's sample when /arm/activate was served
    # /joint_states: gap-free, and recorded up to the kill (minus the bound)
    js_stamps = sorted({stamp(m) for _, m in js})
    gaps = [(a, b) for a, b in itertools.pairwise(js_stamps) if b - a != period]
    assert not gaps, f"/joint_states: gaps in the recording {gaps[:3]}"
    before = [t for t, _ in js if t <= killed_at]
    assert before, "nothing of /joint_states recorded before the fault"
    # gap-free through the kill (the bridge and the recorder alive): nothing up to it was lost
    through = victim not in ("recorder", "daq_bridge") and max(t for t, _ in js) > killed_at
    assert through or killed_at - max(before) < bound, (
        f"/joint_states: recording ends {(killed_at - max(before)) / 1e9:.2f} s before the kill "
        f"(bound {bound / 1e9} s)"
    )
    # /arm/reference: streamed ahead (0.5 s; in lockstep the whole run at activation), so the claim is that
    # the run's references are gap-free and cover every run sample the bridge ran up to the kill
    # (minus the bound): the reference of each such sample was received before its /joint_states
    refs = [(t, m) for t, m in msgs.get("/arm/reference", []) if len(m.points) == 1]
    if victim == "recorder" and not refs:
        return  # the whole move so far lay inside the last, unflushed second
    # the supervisor's model probes (one start reference every ~2 s until the model nodes answer)
    # precede the run; the run itself, from its first sample on, must be gap-free
    # (the recorder killed: only what it received more than the bound before the kill is promised)
    promised = killed_at - bound if victim == "recorder" else killed_at + 10**12
    # (a probe is stamped with a sample the supervisor saw, at the latest the activation sample
    # run_start; the run begins after it)
    run_refs = sorted({stamp(m) for t, m in refs if stamp(m) > run_start and t <= promised})
    if victim == "recorder" and not run_refs:
        return  # the run's references (streamed at activation) lay inside the last, unflushed second
    assert run_refs, "no reference of the run recorded"
    gaps = [(a, b) for a, b in itertools.pairwise(run_refs) if b - a != period]
    assert not gaps, f"/arm/reference: gaps in the recording {gaps[:3]}"
    ran = {stamp(m) for t, m in js if t <= killed_at - bound and stamp(m) >= run_refs[0]}
    missing = sorted(ran - set(run_refs))
    assert not missing, f"/arm/reference: {len(missing)} run samples recorded without their reference"
    if victim != "recorder":
        assert ran and len(run_refs) >= 40, "references before the fault lost"


class _Observer:
    """In-process node beside a lone bridge: records /joint_states, /arm/status and /arm/reference."""

    def __init__(self, ctx: Any) -> None:
        import threading

        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.executors import SingleThreadedExecutor
        from sensor_msgs.msg import JointState
        from trajectory_msgs.msg import JointTrajectory

        from arm_description.ros_common import control_qos, time_to_ns

        self.node = rclpy.create_node("kill_observer", context=ctx)
        self.lock = threading.Lock()
        self.js: list[tuple[int, list[float], float]] = []  # (stamp, effort, monotonic receive time)
        self.status: list[tuple[int, str, str]] = []  # (stamp, state, reason)
        self.refs: set[int] = set()

        def on_js(m: Any) -> None:
            with self.lock:
                self.js.append((time_to_ns(m.header.stamp), list(m.effort), time.monotonic()))

        def on_status(m: Any) -> None:
            vals = {kv.key: kv.value for kv in m.status[0].values}
            with self.lock:
                self.status.append((time_to_ns(m.header.stamp), vals.get("state", ""),
                                    vals.get("reason", "")))

        def on_ref(m: Any) -> None:
            with self.lock:
                self.refs.add(time_to_ns(m.header.stamp))

        qos = control_qos()
        self.node.create_subscription(JointState, "/joint_states", on_js, qos)
        self.node.create_subscription(DiagnosticArray, "/arm/status", on_status, qos)
        self.node.create_subscription(JointTrajectory, "/arm/reference", on_ref, qos)
        self.ex = SingleThreadedExecutor(context=ctx)
        self.ex.add_node(self.node)
        self.running = True
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self) -> None:
        while self.running:
            try:
                self.ex.spin_once(timeout_sec=0.05)
            except Exception:
                return

    def close(self) -> None:
        self.running = False
        self.thread.join(timeout=2)
        self.ex.remove_node(self.node)
        self.node.destroy_node()


@pytest.mark.parametrize("lookahead", [pytest.param(0.5, id="lookahead-0.5"),
                                       pytest.param(60.0, id="whole-run-streamed")])
def test_supervisor_killed_the_bridge_goes_neutral_by_itself(lookahead: float, ros_process: Any,
                                                             rclpy_context: Any) -> None:
    """Expected: after the last streamed reference, watchdog + neutral by the bridge alone (never later)."""
    obs = _Observer(rclpy_context)
    try:
        ros_process([exe("arm_daq_bridge", "daq_bridge"), "--ros-args", "-p", "timing:=lockstep",
                     "-p", "plant:=physics", "-p", "control:=servo", "-p", "status_every:=1"])
        move = ros_process([exe("arm_supervisor", "move"), "--duration", "8", "--lookahead", str(lookahead),
                            "--ros-args", "-p", "models:=['']", "-p", "wait_timeout:=30.0"],
                           env={"PYTHONUNBUFFERED": "1"})
        assert move.stdout is not None
        lines: list[str] = []
        total = None
        killed = False
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline:
            line = move.stdout.readline()
            if not line:
                break
            lines.append(line)
            m = re.search(r"run of (\d+) samples", line)
            if m:
                total = int(m.group(1))
            m = re.search(r"move: move +sample (\d+)/(\d+)", line)
            if m and int(m.group(1)) >= 40:
                os.kill(move.pid, signal.SIGKILL)
                killed = True
                break
        assert killed and total, "the move never got going:\n" + "".join(lines)[-4000:]
        move.wait(timeout=10)
        time.sleep(LOCKSTEP_TIMEOUT + 3.0)  # the bridge runs on alone
        with obs.lock:
            js, status, refs = list(obs.js), list(obs.status), sorted(obs.refs)
    finally:
        obs.close()
    assert refs, "no reference heard"
    origin, last_ref = refs[0], refs[-1]
    assert refs == list(range(origin, last_ref + 1, PERIOD)), "the observer missed references"
    trips = [(s, why) for s, state, why in status if state == "watchdog"]
    assert trips, f"the bridge never went to watchdog: {status[-3:]}"
    t_w, why = trips[0]
    assert "lockstep timeout: no reference for the sample" in why, why
    # the first sample without a reference trips it; every sample before had its own. The SIGKILL
    # can land between the deliveries of the last reference: the observer has it, the bridge not
    # (then it trips at that sample; never later). The observer is a subscriber like the bridge:
    # when the writer dies it may also lose a tail the bridge got (seen once under load: the observer
    # heard references to 8.36 s, the bridge had them all to 12.72 s and tripped at 12.76 s). What the
    # bridge got shows in what it applied: it drives every sample it has a reference for, so a later
    # trip must follow driven samples only, and never comes after the run's last reference.
    effort = {s: e for s, e, _ in js}
    run_end = origin + (total - 1) * PERIOD
    assert last_ref <= t_w <= run_end + PERIOD, (t_w, last_ref, run_end)
    if t_w > last_ref + PERIOD:
        tail = [effort[s] for s in range(last_ref + 2 * PERIOD, t_w + PERIOD, PERIOD) if s in effort]
        assert len(tail) >= 0.9 * (t_w - last_ref - PERIOD) // PERIOD, "the observer missed joint states too"
        assert sum(any(e) for e in tail) >= 0.9 * len(tail), (t_w, last_ref, "tripped late, not driving")
        assert lookahead > 1.0 or t_w - last_ref <= round(lookahead * 1e9) + 2 * PERIOD
    driven = [effort[s + PERIOD] for s in refs if s + PERIOD in effort]
    assert sum(any(e) for e in driven) >= 0.9 * len(driven), "the servo did not drive the arm"
    # js(t) carries the output of the interval before t: neutral from js(t_w + T) on, held by the bridge
    after = [(s, e) for s, e, _ in js if s > t_w]
    assert len(after) >= 25 and all(e == [0.0] * 4 for _, e in after), after[:5]
    assert all(state == "watchdog" for s, state, _ in status if s >= t_w), status[-3:]
    # wall time from the last driven sample to the first neutral one: the lockstep timeout
    recv = {s: r for s, _, r in js}
    if last_ref + PERIOD in recv and t_w + PERIOD in recv:
        assert recv[t_w + PERIOD] - recv[last_ref + PERIOD] < LOCKSTEP_TIMEOUT + 0.5
    assert len(refs) <= total
    # what the bridge had: the samples before its trip (the observer may have lost a tail, above)
    covered = (t_w - origin) // PERIOD
    if lookahead < 1.0:  # the stream ended mid-move: at most the lookahead beyond the kill
        assert covered < total - 50, f"{covered} of {total} references streamed"
    else:  # the whole run streamed ahead (ramped in): far beyond the kill point, run sample ~50
        assert covered >= 50 + 2 * round(0.5e9 / PERIOD), f"{covered} of {total} references streamed"


def test_the_graphs_domain_check_does_not_count_its_own_bridge(tmp_path: Path, ros_process: Any) -> None:
    """Expected: a graph alone on its domain runs its move (exit 0), whatever the domain check's wait.

    (A wait longer than the bridge's start-up makes the race certain; with the default 1.5 s it hit
    1 to 5 of the 5 graph cases above in three runs on a loaded machine.)
    """
    proc = ros_process(
        [exe("arm_supervisor", "graph"), "--domain-check-wait", "6", "--out", str(tmp_path / "run"),
         "--no-compare"],
        env={"PYTHONUNBUFFERED": "1", "MPLBACKEND": "Agg"},
    )
    out, _ = proc.communicate(timeout=120)
    assert "another arm is already running" not in out, out[-3000:]
    assert proc.returncode in (0, 3), out[-3000:]  # 3: the move ran, outside its goal tolerance (rig)
    assert "[graph] move: exit" in out
