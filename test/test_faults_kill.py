"""Fault tests: every node of the graph SIGKILLed mid-move, in turn.

``graph --no-compare -- --duration 8`` (the whole graph, lockstep physics sim) and, at move sample
40 of 200, SIGKILL (a crash: no clean shutdown) of one node. Expected for every node:

* the run fails: ``graph`` exits non-zero and names the node that died (``<node> exited with
  status -9``), everything else is torn down;
* the arm's outputs go neutral: the surviving bridge reports ``outputs neutral`` when it stops,
  and every /joint_states it publishes from then on has effort 0 (the bridge's
  lockstep command timeout / watchdog when the servo or the supervisor died: within 1.5 s; a
  model node gone while the servo runs without feedforward leaves the loop intact: the graph
  stops the run after its 5 s task grace and the teardown deactivates the bridge: within 8 s).
  When the bridge itself is killed there is nothing left to drive the outputs: the simulated
  arm stops with its process; on hardware the DAQ's own watchdog must do it (docs/RELIABILITY.md);
* nothing recorded before the fault is lost beyond the recorder's stated bound: with the recorder
  alive the bag is finalised and holds every /joint_states sample from the first recorded one up to
  the kill without a gap; with the recorder killed, ``bag reindex`` recovers every sample received
  more than ``flush_interval`` (0.5 s) + 0.5 s (delivery, scheduling) before the kill.

The servo case runs in the default suite (the bridge case is covered by test_system_move.py);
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

NODES = ["daq_bridge", "servo", "fem_feedforward", "dbm_feedforward", "recorder", "move"]
FLUSH_INTERVAL = 0.5  # s, the recorder's default (config/recorder.yaml)
#: ns after the kill from which every output must be neutral. The servo or supervisor gone: the
#: bridge's lockstep command timeout (1 s) -> watchdog. A model node gone while the servo runs
#: without feedforward: the control loop is intact, the graph stops the run after its task grace
#: (5 s) and the teardown deactivates the bridge.
NEUTRAL_WITHIN = {
    "servo": 1_500_000_000,
    "move": 1_500_000_000,
    "fem_feedforward": 8_000_000_000,
    "dbm_feedforward": 8_000_000_000,
}


def _params() -> list[Any]:
    return [pytest.param(n, id=n, marks=[] if n == "servo" else [pytest.mark.slow]) for n in NODES]


@pytest.mark.parametrize("victim", _params())
def test_node_killed_mid_move(victim: str, tmp_path: Path, ros_process: Any) -> None:
    """Expected: run fails naming the node, outputs neutral, recording kept within the bound."""
    out = tmp_path / "run"
    proc = ros_process(
        [exe("arm_supervisor", "graph"), "--out", str(out), "--no-compare", "--", "--duration", "8"],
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
        if victim == "servo":  # the graph runs on: the bridge must hold neutral by itself
            assert late, "the bridge published nothing after the fault (expected: neutral state)"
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
    topics = ["/joint_states", "/arm/reference"]
    if victim == "recorder" and "/arm/reference" not in msgs:
        topics = ["/joint_states"]  # the whole move so far lay inside the last, unflushed second
    for topic in topics:
        rec = [(t, m) for t, m in msgs[topic] if len(getattr(m, "points", [None])) == 1]
        stamps = sorted({stamp(m) for _, m in rec})
        gaps = [(a, b) for a, b in itertools.pairwise(stamps) if b - a != period]
        if topic == "/arm/reference":
            # the supervisor's model probes (one start reference every ~2 s until the model nodes
            # answer) precede the run; the run itself, from its first sample on, must be gap-free
            gaps = [(a, b) for a, b in gaps if a >= run_start]
        assert not gaps, f"{topic}: gaps in the recording {gaps[:3]}"
        before = [t for t, _ in rec if t <= killed_at]
        assert before, f"nothing of {topic} recorded before the fault"
        assert killed_at - max(before) < bound, (
            f"{topic}: recording ends {(killed_at - max(before)) / 1e9:.2f} s before the kill "
            f"(bound {bound / 1e9} s)"
        )
    if victim != "recorder":
        assert len(msgs["/arm/reference"]) >= 40, "references before the fault lost"
