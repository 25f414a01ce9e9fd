"""identify without ROS: the command stream (identify_run) and the session around it (identify_session).

The stream is driven by an in-process direct-input lockstep bridge on the real Table 2 plant
(arm_daq_bridge.sim_table2, its pots included): each sample applies the command stamped with it
and reports the measured angles back. Checked against an offline replay of the experiment with the
streaming rule (the same replay test_identify_lockstep.py does on the real graph's bag). The session
starts and stops real child processes (small Python scripts installed as ``recorder`` and
``daq_bridge`` in a throw-away ament prefix).
"""

from __future__ import annotations

import io
import json
import os
import stat
import sys
import textwrap
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from arm_daq_bridge.sim_table2 import Table2Sim
from arm_description.interfaces import ACTIVATED_FROM, JOINT_NAMES
from arm_description.params import load_arm
from arm_supervisor.bridge_client import RunFailure
from arm_supervisor.experiment import PrbsExperiment
from arm_supervisor.identify_config import IdentifyConfig, build_config
from arm_supervisor.identify_run import CommandGraph, IdentifyRun, Progress, missing
from arm_supervisor.identify_session import IdentifySession, process_specs

ARM = load_arm()
PERIOD = 40_000_000
READY = CommandGraph(joint_state_publishers=1, command_subscribers=1, command_matched=1,
                     joint_state_subscribers=1, command_publishers=1)


class DirectBridge:
    """BridgeClient's interface over a Table2Sim in lockstep, direct input (see the module docstring)."""

    def __init__(self, stop_after: int | None = None, control: str = "direct", unseen: int = 0) -> None:
        self.sim = Table2Sim(ARM, np.radians([0.0, -5.79, -62.46, -19.25]), seed=3)
        self.sim.open()
        cal = self.sim.pot.calibration()
        self.gain = np.array([cal[n]["gain"] for n in JOINT_NAMES])
        self.off = np.array([cal[n]["offset"] for n in JOINT_NAMES])
        self.values: dict[str, str] = {"timing": "lockstep"}
        self.control: str | None = control
        self.failure = ""
        self.watching = False
        self.run: IdentifyRun | None = None
        self.cmds: dict[int, np.ndarray] = {}
        self.seen: dict[int, np.ndarray] = {}  # stamp -> the angles reported
        self.stamp = 5 * PERIOD
        self.now = 0.0
        self.active = False
        self.stop_after = stop_after
        self.calls: list[str] = []
        #: samples the bridge steps before the activation's answer reaches the run, unseen by it
        #: (its /joint_states backlog on a loaded machine); the answer names the first stream sample
        self.unseen = unseen

    def publish(self, stamp: int, u: np.ndarray) -> None:
        assert stamp not in self.cmds, f"command {stamp} sent twice"
        self.cmds[stamp] = np.array(u, dtype=float)

    def clock(self) -> float:
        return self.now

    def services_missing(self) -> list[str]:
        return []

    def wait_ready(self, missing_fn: Any, timeout: float, settle: float) -> float:
        while missing_fn():
            self.spin_once()
        return 0.0

    def spin(self, seconds: float) -> None:
        for _ in range(max(1, round(seconds / 0.04))):
            self.spin_once()

    def catch_up(self, newest: Any, period: float, limit: float = 1.0) -> None:
        """Nothing is queued here: each sample reaches the run as it is taken."""

    def spin_once(self, timeout: float = 0.02) -> None:
        self.now += 0.04
        if self.stop_after is not None and len(self.seen) >= self.stop_after:
            return
        self.stamp += PERIOD  # sample t_k: measure, report, then apply the command stamped t_k
        theta = self.gain * self.sim.read() + self.off
        self.seen[self.stamp] = theta
        assert self.run is not None
        self.run.on_joint_state(self.stamp, theta)
        u = np.zeros(4)
        if self.active and self.cmds:
            assert self.stamp in self.cmds, f"lockstep bridge starved at {self.stamp}"
            u = self.cmds[self.stamp]
        self.sim.write(u)

    def activate(self) -> tuple[bool, str]:
        self.calls.append("activate")
        self.active = True
        if not self.unseen:
            return True, ""
        for _ in range(self.unseen):  # stepped neutral; their /joint_states still queued for the run
            self.stamp += PERIOD
            self.sim.write(np.zeros(4))
        self.named = self.stamp + PERIOD
        return True, "active" + ACTIVATED_FROM.format(stamp=self.named)

    def deactivate(self, timeout: float | None = None) -> tuple[bool, str]:
        self.calls.append("deactivate")
        self.active = False
        return True, ""


def _cfg(tmp_path: Path, *extra: str) -> IdentifyConfig:
    cfg, _arm = build_config(["--plant", "table2", "--samples", "150", "--seed", "4", "--out",
                              str(tmp_path / "ident"), "--no-fit", *extra])
    return cfg


def _run(cfg: IdentifyConfig, bridge: DirectBridge, graph: CommandGraph = READY,
         expect_recorder: bool = False) -> tuple[IdentifyRun, io.StringIO]:
    stream = io.StringIO()
    run = IdentifyRun(cfg, ARM, expect_recorder, bridge, publish=bridge.publish, graph=lambda: graph,
                      clock=bridge.clock, progress=Progress(cfg.experiment.n_samples, stream, bridge.clock))
    bridge.run = run
    return run, stream


def test_every_sample_gets_the_experiments_command_stamped_with_it(tmp_path: Path) -> None:
    cfg = _cfg(tmp_path)
    bridge = DirectBridge()
    run, progress = _run(cfg, bridge)
    run.run()
    n, lead = 150, cfg.command_lead
    assert run.exp.k == n and bridge.calls == ["activate", "deactivate"]
    assert run.first_stamp is not None and run.final_stamp == run.first_stamp + (n - 1) * PERIOD
    window = [run.first_stamp + k * PERIOD for k in range(n)]
    # replay: the command of sample s was computed from the angles of sample s - lead (the first
    # ones: from the newest sample before the stream began)
    exp = PrbsExperiment(cfg.experiment, ARM)
    replay = np.array([exp.step(bridge.seen[max(s - lead * PERIOD, window[0] - PERIOD)]) for s in window])
    np.testing.assert_allclose(np.array([bridge.cmds[s] for s in window]), replay, rtol=0, atol=0)
    after = [u for s, u in bridge.cmds.items() if s > run.final_stamp]
    assert after and all(not u.any() for u in after)  # u = 0 once the experiment is over
    lines = progress.getvalue().splitlines()
    assert lines[-1].startswith("identify: [" + "#" * 30 + "] 150/150 100 %")
    assert len(lines) == 11  # one line per 10 % step (not a terminal): 0 %, 10 %, ..., 100 %


def test_a_stale_newest_sample_starts_the_stream_at_the_sample_the_bridge_names(tmp_path: Path) -> None:
    """The run saw its newest /joint_states 12 samples before the bridge's next: it starts from the latter.

    Without the stamp in the activation's answer the first commands were stamped for samples already
    stepped (never applied; seen once in a loaded CI run: 11 experiment inputs lost).
    """
    cfg = _cfg(tmp_path)
    bridge = DirectBridge(unseen=12)
    run, _ = _run(cfg, bridge)
    run.run()  # the bridge asserts that it is never starved of its sample's command
    named = bridge.named
    assert min(bridge.cmds) == named  # nothing stamped for a sample the bridge had stepped
    assert run.first_stamp == named - PERIOD + cfg.command_lead * PERIOD
    window = [run.first_stamp + k * PERIOD for k in range(150)]
    assert run.final_stamp == window[-1] and all(s in bridge.cmds for s in window)
    assert all(bridge.cmds[s].any() for s in window[::10])  # the experiment's inputs, not zeros


def test_progress_on_a_terminal_redraws_one_line() -> None:
    class Tty(io.StringIO):
        def isatty(self) -> bool:
            return True

    now = [0.0]
    out = Tty()
    bar = Progress(4, out, lambda: now[0])
    for k in range(1, 5):
        now[0] += 1.0
        bar.update(k)
    text = out.getvalue()
    assert text.count("\r") == 4 and text.endswith("\n") and "4/4 100 %      1 samples/s" in text


def test_missing_lists_what_the_graph_lacks() -> None:
    got = missing(CommandGraph(), False, None, ["the service /arm/activate (daq_bridge)"], True)
    assert got == ["a publisher of /joint_states (daq_bridge)",
                   "a subscriber of /arm/command (daq_bridge in control direct)",
                   "an /arm/status message of the bridge (its control mode)",
                   "the service /arm/activate (daq_bridge)",
                   "the recorder subscribed to /arm/command", "the recorder subscribed to /joint_states",
                   "the recorder's report on its subscriptions"]
    assert missing(READY, False, "direct", [], False) == ["a message on /joint_states"]
    recorded = replace(READY, command_matched=2, joint_state_subscribers=2)
    assert missing(recorded, True, "direct", [], True) == ["the recorder's report on its subscriptions"]
    half = replace(recorded, recorder_matched={"/joint_states": 1, "/arm/command": 0})
    assert missing(half, True, "direct", [], True) == [
        "the recorder matched to the publisher of /arm/command"]
    both = replace(recorded, recorder_matched={"/joint_states": 1, "/arm/command": 1})
    assert missing(both, True, "direct", [], True) == []
    assert missing(replace(both, namespace="/arm1"), True, "direct", [], True) == [  # keys are full names
        "the recorder matched to the publisher of /arm1/joint_states",
        "the recorder matched to the publisher of /arm1/arm/command"]


def test_a_second_command_publisher_is_refused(tmp_path: Path) -> None:
    bridge = DirectBridge()
    run, _ = _run(_cfg(tmp_path), bridge, replace(READY, command_publishers=2))
    with pytest.raises(RunFailure, match=r"1 other node\(s\) publish /arm/command"):
        run.run()
    assert bridge.calls == []


def test_a_servo_bridge_is_refused_naming_the_parameter(tmp_path: Path) -> None:
    bridge = DirectBridge(control="servo")
    run, _ = _run(_cfg(tmp_path), bridge)
    with pytest.raises(RunFailure, match="ros2 param set /daq_bridge control direct"):
        run.run()


def test_a_silent_bridge_fails_the_run_and_is_deactivated(tmp_path: Path) -> None:
    bridge = DirectBridge(stop_after=40)
    run, _ = _run(_cfg(tmp_path), bridge)
    with pytest.raises(RunFailure, match=r"the bridge stopped publishing /joint_states for 2\.0 s at sample"):
        run.run()
    assert bridge.calls == ["activate", "deactivate"] and not run.activated


def test_a_bad_measurement_fails_and_sends_zeros(tmp_path: Path) -> None:
    bridge = DirectBridge()
    run, _ = _run(_cfg(tmp_path), bridge)
    run.phase = "run"
    run.on_joint_state(100 * PERIOD, np.array([np.nan, 0.0, 0.0, 0.0]))
    assert "bad measurement at sample 0" in run.failure
    assert all(not u.any() for u in bridge.cmds.values()) and len(bridge.cmds) == 2
    run.on_joint_state(99 * PERIOD, np.zeros(4))  # older: ignored
    run.on_joint_state(101 * PERIOD, None)  # malformed: counted
    assert run.malformed == 1 and run.last_stamp == 100 * PERIOD


# ----------------------------------------------------------------- the session

CHILD = textwrap.dedent("""\
    #!{python}
    import pathlib, signal, sys, time
    name = pathlib.Path(sys.argv[0]).name
    order = pathlib.Path({order!r})
    def stop(signum, frame):
        with order.open("a") as f:
            f.write(name + "\\n")
        print(name, "stopping", flush=True)
        if name == "recorder":
            out = [a.split(":=", 1)[1] for a in sys.argv if a.startswith("output:=")][0]
            pathlib.Path(out).mkdir(parents=True, exist_ok=True)
            if {finalise}:
                (pathlib.Path(out) / "metadata.yaml").write_text("x")
        sys.exit({code} if name == "recorder" else 0)
    signal.signal(signal.SIGINT, stop)
    print(name, "up", " ".join(sys.argv[1:]), flush=True)
    while True:
        time.sleep(0.02)
""")


def _prefix(tmp_path: Path, recorder_code: int = 0, finalise: bool = True) -> tuple[Path, Path]:
    prefix, order = tmp_path / "prefix", tmp_path / "order.txt"
    for pkg, exe in (("arm_supervisor", "recorder"), ("arm_daq_bridge", "daq_bridge")):
        (prefix / "share" / "ament_index" / "resource_index" / "packages").mkdir(parents=True, exist_ok=True)
        (prefix / "share" / "ament_index" / "resource_index" / "packages" / pkg).write_text("")
        path = prefix / "lib" / pkg / exe
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(CHILD.format(python=sys.executable, order=str(order), code=recorder_code,
                                     finalise=finalise))
        path.chmod(path.stat().st_mode | stat.S_IXUSR)
    return prefix, order


def _wait_up(cfg: IdentifyConfig, names: tuple[str, ...] = ("recorder", "daq_bridge")) -> None:
    """Wait until each child said it is up (its SIGINT handler installed)."""
    import time

    deadline = time.monotonic() + 20
    for name in names:
        log = cfg.out / "logs" / f"{name}.log"
        while not (log.is_file() and f"{name} up" in log.read_text()):
            assert time.monotonic() < deadline, f"{name} never came up"
            time.sleep(0.02)


@pytest.fixture
def child_env(monkeypatch: pytest.MonkeyPatch) -> pytest.MonkeyPatch:
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    monkeypatch.setenv("ROS_DOMAIN_ID", os.environ.get("ROS_DOMAIN_ID", "42"))
    return monkeypatch


def test_process_specs_start_the_recorder_then_a_lockstep_direct_bridge(tmp_path: Path) -> None:
    prefix, _ = _prefix(tmp_path)
    env = {"AMENT_PREFIX_PATH": str(prefix)}
    cfg = _cfg(tmp_path, "--bridge-seed", "7")
    specs = process_specs(cfg, env)
    assert [s.name for s in specs] == ["recorder", "daq_bridge"]
    assert specs[0].argv[-1] == f"output:={cfg.out / 'bag'}"
    bridge = " ".join(specs[1].argv)
    for p in ("backend:=sim", "plant:=table2", "timing:=lockstep", "seed:=7", "control:=direct",
              "use_sim_time:=true"):
        assert f"-p {p}" in bridge
    assert "-p use_sim_time:=true" in " ".join(specs[0].argv)  # the recorder on the bridge's /clock
    assert process_specs(replace(cfg, record=False, plant=None), env) == []
    # an external bridge (maybe a real arm, real time): the recorder keeps the wall clock
    alone = process_specs(replace(cfg, plant=None), env)
    assert [s.name for s in alone] == ["recorder"] and "use_sim_time:=true" not in " ".join(alone[0].argv)
    with pytest.raises(RunFailure, match="executable 'recorder' of package 'arm_supervisor' not found"):
        process_specs(cfg, {"AMENT_PREFIX_PATH": str(tmp_path / "nothing")})


def _rcl_view(argv: tuple[str, ...]) -> tuple[str, dict[str, str], dict[str, Any]]:
    """Return what rcl makes of a child's ROS arguments: its node's full name, resolved names, parameters."""
    import rclpy
    from rclpy.context import Context

    ros_args = list(argv[argv.index("--ros-args"):])
    ctx = Context()
    rclpy.init(args=["child", *ros_args], context=ctx)
    try:
        node = rclpy.create_node("unnamed", context=ctx, start_parameter_services=False,
                                 automatically_declare_parameters_from_overrides=True)
        names = {t: node.resolve_topic_name(t) for t in ("/clock", "joint_states", "arm/command")}
        params = {k: p.value for k, p in node.get_parameters_by_prefix("").items()}
        full = node.get_fully_qualified_name()
        node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)
    return full, names, params


@pytest.mark.parametrize("namespace", ["/arm1", "/lab/arm_2"])
def test_process_specs_put_the_children_in_identifys_namespace(
        tmp_path: Path, ros_env: dict[str, str], namespace: str) -> None:
    """Under a namespace rcl puts both children in it, /clock remapped to NS/clock; none without."""
    prefix, _ = _prefix(tmp_path)
    env = {"AMENT_PREFIX_PATH": str(prefix)}
    cfg = _cfg(tmp_path, "--bridge-seed", "7")
    plain = {s.name: s.argv for s in process_specs(cfg, env)}
    spaced = {s.name: s.argv for s in process_specs(cfg, env, namespace=namespace)}
    assert list(spaced) == list(plain) == ["recorder", "daq_bridge"]
    for name in spaced:
        # the same children with the same parameters; only the namespace and the clock's remap added
        assert [a for a in spaced[name] if a not in plain[name]] == [
            f"__ns:={namespace}", f"/clock:={namespace}/clock"], spaced[name]
        full, names, params = _rcl_view(spaced[name])
        assert full == f"{namespace}/{name}"
        assert names == {"/clock": f"{namespace}/clock", "joint_states": f"{namespace}/joint_states",
                         "arm/command": f"{namespace}/arm/command"}
        full0, names0, params0 = _rcl_view(plain[name])
        assert full0 == f"/{name}" and names0 == {"/clock": "/clock", "joint_states": "/joint_states",
                                                  "arm/command": "/arm/command"}
        assert params == params0 and params, name
    assert spaced["recorder"][-1] == f"output:={cfg.out / 'bag'}"
    # exactly graph --namespace's arguments for its children (one implementation: namespaces.py)
    from arm_supervisor.namespaces import child_ros_args

    ns_args = child_ros_args(namespace)
    for argv in spaced.values():
        i = argv.index("-r", argv.index("--ros-args") + 3)  # after "-r __node:=NAME"
        assert list(argv[i:i + len(ns_args)]) == ns_args


def test_session_stops_the_recorder_first_and_records_the_run(
        tmp_path: Path, child_env: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    prefix, order = _prefix(tmp_path)
    child_env.setenv("AMENT_PREFIX_PATH", str(prefix))
    cfg = _cfg(tmp_path)
    session = IdentifySession(cfg, ARM)
    session.start_children()
    _wait_up(cfg)
    assert session.pm is not None and session.pm.alive("recorder") and session.pm.alive("daq_bridge")
    bridge = DirectBridge()
    run, _ = _run(cfg, bridge, expect_recorder=False)
    assert session.run(run) == 0
    assert session.finish(0) == 0
    assert order.read_text().split() == ["recorder", "daq_bridge"]  # the recorder first
    info = json.loads((cfg.out / "identify.json").read_text())
    assert info["samples_done"] == 150 and info["first_stamp_ns"] == run.first_stamp
    assert info["bag"] == str(cfg.out / "bag") and "failure" not in info
    log = (cfg.out / "logs" / "recorder.log").read_text()
    assert log.startswith("recorder up --ros-args -r __node:=recorder") and "recorder stopping" in log
    out = capsys.readouterr().out
    assert f"identify: recording to {cfg.out / 'bag'}" in out and "identify: 150 samples in" in out
    assert "started daq_bridge (sim, plant table2, lockstep, seed 0)" in out
    assert out.endswith("identify: done\n")
    assert "recorder up" not in out  # the children's output stays in their logs


def test_session_fails_when_the_recorder_fails_or_leaves_no_bag(
        tmp_path: Path, child_env: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    prefix, _ = _prefix(tmp_path, recorder_code=3, finalise=False)
    child_env.setenv("AMENT_PREFIX_PATH", str(prefix))
    cfg = _cfg(tmp_path)
    session = IdentifySession(cfg, ARM)
    session.start_children()
    _wait_up(cfg)
    assert session.finish(0) == 1
    err = capsys.readouterr().err
    assert "error: identify: the recorder exited with 3:" in err and "recorder stopping" in err
    session = IdentifySession(replace(cfg, out=tmp_path / "two"), ARM)
    prefix2, _ = _prefix(tmp_path / "p2", recorder_code=0, finalise=False)
    child_env.setenv("AMENT_PREFIX_PATH", str(prefix2))
    session.start_children()
    _wait_up(session.cfg)
    assert session.finish(0) == 1
    assert f"the recorder did not finalise {tmp_path / 'two' / 'bag'}" in capsys.readouterr().err


def test_session_records_a_failure_and_an_interrupt(tmp_path: Path, child_env: pytest.MonkeyPatch,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    child_env.setenv("AMENT_PREFIX_PATH", str(tmp_path / "empty"))
    cfg = _cfg(tmp_path)
    session = IdentifySession(cfg, ARM)
    with pytest.raises(RunFailure, match="not found on AMENT_PREFIX_PATH"):
        session.start_children()
    assert session.finish(1) == 1
    info = json.loads((cfg.out / "identify.json").read_text())
    assert "not found" in info["failure"]
    cfg2 = _cfg(tmp_path / "b", "--no-record")
    session = IdentifySession(replace(cfg2, plant=None), ARM)
    bridge = DirectBridge(stop_after=30)
    run, _ = _run(cfg2, bridge)
    assert session.run(run) == 1
    assert "stopped publishing" in session.info["failure"]
    session.interrupted()
    assert session.info["failure"] == "interrupted"
    assert "identify: interrupted" in capsys.readouterr().err


def _experiment_bag(path: Path, bridge: DirectBridge) -> None:
    """Write the run's /joint_states as the bridge records them: y_k and the input applied before it."""
    from bag_samples import CONTROL, STORE

    from arm_supervisor.bag.writer import BagWriter

    ts = STORE.types
    with BagWriter(path) as w:
        w.add_topic("/joint_states", "sensor_msgs/msg/JointState", offered_qos_profiles=[CONTROL])
        for s, theta in sorted(bridge.seen.items()):
            u = bridge.cmds.get(s - PERIOD, np.zeros(4))  # applied during [t_k-1, t_k)
            msg = ts["sensor_msgs/msg/JointState"](
                header=ts["std_msgs/msg/Header"](stamp=ts["builtin_interfaces/msg/Time"](
                    sec=s // 10**9, nanosec=s % 10**9), frame_id=""),
                name=list(JOINT_NAMES), position=np.asarray(theta, dtype=float),
                velocity=np.zeros(0), effort=np.asarray(u, dtype=float))
            w.write("/joint_states", s, bytes(STORE.serialize_cdr(msg, "sensor_msgs/msg/JointState")))


def test_session_fits_the_recorded_experiment(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The fit step on the run's own recording: models of the Table 2 plant, and a short bag refused."""
    cfg, _arm = build_config(["--plant", "table2", "--samples", "400", "--seed", "4", "--out",
                              str(tmp_path / "ident"), "--no-record"])
    cfg = replace(cfg, record=True, fit=True)  # the bag below stands in for the recorder's
    bridge = DirectBridge()
    run, _ = _run(cfg, bridge)
    session = IdentifySession(cfg, ARM)
    session.started = True
    cfg.out.mkdir(parents=True)
    assert session.run(run) == 0
    _experiment_bag(cfg.out / "bag", bridge)
    assert session.finish(0) == 0
    info = json.loads((cfg.out / "identify.json").read_text())
    assert info["models"] == str(cfg.models_out) and cfg.models_out.is_file()
    assert (cfg.out / "fig7.png").is_file() and (cfg.out / "report.md").is_file()
    from arm_dbm_model.models_io import load_models

    for name, jm in load_models(cfg.models_out).joints.items():  # the plant is linear-ish near rest
        assert jm.linear_stats["rt2"] > 0.8, (name, jm.linear_stats)
    run.exp.k += 1  # the recording now lacks a sample of the experiment
    assert session.fit(run) == 1
    assert "the recording holds 400 of the experiment's 401 samples" in capsys.readouterr().err
