"""``ros2 run arm_supervisor identify``: the PRBS identification experiment of section 5, end to end.

1. Optionally starts a simulated bridge (``--plant physics|table2``: ``daq_bridge`` with backend sim,
   lockstep timing) and, unless ``--no-record``, the ``recorder`` (into ``OUT/bag``), each its own
   process (logs in ``OUT/logs``). Without ``--plant`` a running bridge is used (the real arm).
2. Waits until the bridge publishes ``/joint_states``, subscribes ``/arm/command`` and offers
   ``/arm/activate`` / ``/arm/deactivate``, and the recorder is matched. Refuses to run when another
   node (a servo) publishes ``/arm/command``.
3. Calls ``/arm/activate`` and answers every ``/joint_states`` sample t_k with one ``/arm/command``
   stamped t_k: the position-aware multi-level PRBS with a slow outer loop of
   :mod:`arm_supervisor.experiment` on all four joints at once (``--samples``, 2000 by default),
   with a progress bar. Before activation and after the last sample it answers with u = 0.
4. Calls ``/arm/deactivate``, stops the recorder (the bag is finalised), stops the bridge it started.
5. Unless ``--no-fit``: writes the experiment's samples (``OUT/identification_data.csv``, u = the
   applied input of :data:`arm_supervisor.runio.APPLIED_U_CONVENTION`, y = measured angle in
   degrees) and runs arm_dbm_model's ``dbm_identify`` on it, writing the models file
   (``--models-out``, default ``OUT/models.yaml``) and the Fig. 7-style figure (``OUT/fig7.png``).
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

Arguments: ``--samples N``, ``--seed S``, ``--out DIR`` (default ``runs/identify_<UTC>``),
``--models-out FILE``, ``--plant physics|table2``, ``--rig default|nominal|PATH``, ``--rig-seed N``,
``--bridge-seed S``, ``--center DEG x4``,
``--lookahead S``, ``--margin DEG``, ``--gravity-offset auto|on|off``, ``--gravity-model auto|on|off``,
``--fit-from auto|band|start``,
``--no-record``, ``--no-fit``, ``--sdp``, ``--wait-timeout S``,
``--joint-state-timeout S``. ROS arguments after ``--ros-args`` are passed to rclpy.
"""

from __future__ import annotations

import argparse
import contextlib
import datetime as _dt
import io
import json
import math
import os
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import IO, Any

import numpy as np

from arm_description.interfaces import (
    COMMAND,
    JOINT_NAMES,
    JOINT_STATES,
    SRV_ACTIVATE,
    SRV_DEACTIVATE,
    STATUS,
)
from arm_description.params import ArmParams, ParameterError, load_arm

from . import graph
from .experiment import ExperimentConfig, ExperimentError, PrbsExperiment, gravity_offsets

EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130
#: Joints whose gravity-holding input at the band centre exceeds this (u) get the u_g(q) model.
GRAVITY_MIN_U = 0.5
#: Samples of the experiment's trim phase when the gravity offset is on (arm_supervisor.experiment,
#: point 5: the holding input measured on the arm itself; 8 s at 0.04 s, left out of the fit).
TRIM_SAMPLES = 200
PLANTS = ("physics", "table2")
BAD_BRIDGE_STATES = ("estop", "watchdog")


class UsageError(ValueError):
    """Bad arguments (exit 2)."""


class RunFailure(RuntimeError):
    """The experiment failed at runtime (exit 1)."""


@dataclass(frozen=True)
class IdentifyConfig:
    """Everything ``identify`` needs."""

    experiment: ExperimentConfig
    out: Path
    models_out: Path
    plant: str | None = None
    bridge_seed: int = 0
    record: bool = True
    fit: bool = True
    sdp: bool = False
    coordinates: str = "motor"
    gravity_joints: tuple[str, ...] = ()
    fit_from_band: bool = True
    wait_timeout: float = 30.0
    joint_state_timeout: float = 2.0
    service_timeout: float = 5.0
    settle: float = 1.5  # s between "graph ready" and activation when recording
    arm_file: str = ""
    rig: str = ""  # the bridge's rig parameter (physics plant), its seed and the concrete rig.yaml text
    rig_seed: int = 1
    rig_yaml: str = ""


def argument_parser() -> argparse.ArgumentParser:
    """Arguments of ``identify``."""
    ap = argparse.ArgumentParser(prog="identify", description="PRBS identification experiment (section 5): "
                                 "excite all joints, record, identify the DBM models.")
    ap.add_argument("--samples", type=int, default=2000, help="experiment samples (default 2000)")
    ap.add_argument("--seed", type=int, default=1, help="PRBS seed (default 1)")
    ap.add_argument("--out", help="output folder (default runs/identify_<UTC timestamp>)")
    ap.add_argument("--models-out", metavar="FILE", help="models file to write (default OUT/models.yaml)")
    ap.add_argument("--plant", choices=PLANTS, help="start a simulated bridge with this plant (lockstep)")
    ap.add_argument("--rig", metavar="default|nominal|PATH", default=None,
                    help="simulated rig of --plant physics (default: default, seed 1; docs/DAQ.md)")
    ap.add_argument("--rig-seed", type=int, default=None, metavar="N", help="seed of the rig (default 1)")
    ap.add_argument("--bridge-seed", type=int, default=0, help="simulation seed of the started bridge")
    ap.add_argument("--center", type=float, nargs=4, metavar="DEG",
                    help="centre of the excitation bands, DH angles in degrees")
    ap.add_argument("--lookahead", type=float, help="guard look-ahead in seconds (default 0.3)")
    ap.add_argument("--margin", type=float, help="distance kept from the soft limits, deg (default 10)")
    ap.add_argument("--gravity-offset", choices=("auto", "on", "off"), default="auto",
                    help="add the FE model's gravity-holding input at the band centre to every joint's "
                    "PRBS (auto: on, except for --plant table2, whose models have no gravity)")
    ap.add_argument("--gravity-model", choices=("auto", "on", "off"), default="auto",
                    help="fit the state-dependent input offset u_g(q) for the joints that get a gravity "
                    "offset (auto: when the gravity offset is on)")
    ap.add_argument("--fit-from", choices=("auto", "band", "start"), default="auto",
                    help="fit from where every joint entered its band (band) or from the first sample "
                    "(start); auto: band when the gravity offset is on, else start (Table 2's deviations are "
                    "from the release angle)")
    ap.add_argument("--no-record", action="store_true", help="do not start the recorder (and do not fit)")
    ap.add_argument("--no-fit", action="store_true", help="do not run dbm_identify afterwards")
    ap.add_argument("--sdp", action="store_true", help="also fit SDP models (dbm_identify --sdp)")
    ap.add_argument("--coordinates", choices=("auto", "joint", "motor"), default="auto",
                    help="angles the models describe (dbm_identify --coordinates; auto: joint for --plant "
                    "table2, whose models are Table 2's per-joint angles, else motor: the belt-driven "
                    "elbow and wrist motors drive absolute link angles)")
    ap.add_argument("--wait-timeout", type=float, default=30.0, help="seconds to wait for the graph")
    ap.add_argument("--joint-state-timeout", type=float, default=2.0,
                    help="fail when /joint_states stop for this long (s)")
    ap.add_argument("--arm-file", default="", help="arm parameter file (default: the shipped one)")
    return ap


def build_config(argv: Sequence[str], now: _dt.datetime | None = None) -> tuple[IdentifyConfig, ArmParams]:
    """Parse and validate the arguments (raises UsageError / ParameterError / ExperimentError)."""
    ap = argument_parser()
    try:
        ns = ap.parse_args(list(argv))
    except SystemExit as exc:
        if exc.code == 0:  # --help: printed, nothing else to do (exit 0)
            raise
        raise UsageError("bad arguments (see above)") from exc
    arm = load_arm(ns.arm_file or None)
    exp = replace(ExperimentConfig(), n_samples=int(ns.samples), seed=int(ns.seed),
                  sample_time=arm.sample_time)
    if ns.center is not None:
        exp = replace(exp, center_deg=tuple(float(v) for v in ns.center))
    if ns.lookahead is not None:
        exp = replace(exp, lookahead=float(ns.lookahead))
    if ns.margin is not None:
        exp = replace(exp, margin_deg=float(ns.margin))
    exp.validated(arm)
    gravity = ns.gravity_offset == "on" or (ns.gravity_offset == "auto" and ns.plant != "table2")
    gravity_joints: tuple[str, ...] = ()
    if gravity:
        offsets = [float(v) for v in gravity_offsets(exp, arm)]
        trim = min(TRIM_SAMPLES, int(exp.n_samples) // 4)
        exp = replace(exp.with_offsets(offsets), trim_samples=trim)
        if ns.gravity_model != "off":
            gravity_joints = tuple(j for j, o in zip(JOINT_NAMES, offsets) if abs(o) > GRAVITY_MIN_U)
    elif ns.gravity_model == "on":
        gravity_joints = tuple(j for j, o in zip(JOINT_NAMES, gravity_offsets(exp, arm))
                               if abs(o) > GRAVITY_MIN_U)
    for name in ("wait_timeout", "joint_state_timeout"):
        v = float(getattr(ns, name))
        if not (math.isfinite(v) and v > 0):
            raise UsageError(f"--{name.replace('_', '-')}: must be > 0, got {v}")
    now = now or _dt.datetime.now(_dt.UTC)
    out = Path(ns.out) if ns.out else Path("runs") / f"identify_{now.strftime('%Y%m%dT%H%M%SZ')}"
    if (out / "bag").exists() and not ns.no_record:
        raise UsageError(f"{out / 'bag'} already exists; choose another --out")
    models_out = Path(ns.models_out) if ns.models_out else out / "models.yaml"
    rig, rig_seed, rig_yaml = "", 1, ""
    if ns.plant == "physics":  # the rig the started bridge simulates (written to OUT/rig.yaml)
        from arm_daq_bridge.rig import RigError, rig_for_run
        try:
            concrete, rig = rig_for_run(ns.rig, ns.rig_seed)
        except RigError as exc:
            raise UsageError(str(exc)) from None
        rig_seed, rig_yaml = concrete.seed, concrete.to_yaml()
    elif ns.rig is not None or ns.rig_seed is not None:
        raise UsageError(
            f"--rig/--rig-seed: the rig is simulated by --plant physics only, got --plant {ns.plant}")
    cfg = IdentifyConfig(
        rig=rig, rig_seed=rig_seed, rig_yaml=rig_yaml,
        experiment=exp, out=out, models_out=models_out, plant=ns.plant, bridge_seed=int(ns.bridge_seed),
        record=not ns.no_record, fit=not (ns.no_fit or ns.no_record), sdp=bool(ns.sdp),
        coordinates=(("joint" if ns.plant == "table2" else "motor") if ns.coordinates == "auto"
                     else str(ns.coordinates)),
        gravity_joints=gravity_joints,
        fit_from_band=ns.fit_from == "band" or (ns.fit_from == "auto" and gravity),
        wait_timeout=float(ns.wait_timeout), joint_state_timeout=float(ns.joint_state_timeout),
        arm_file=str(ns.arm_file))
    return cfg, arm


# ----------------------------------------------------------------------------- child processes


def find_executable(pkg: str, exe: str) -> str:
    """``<prefix>/lib/<pkg>/<exe>`` on AMENT_PREFIX_PATH, as ``ros2 run`` finds it (graph's lookup)."""
    try:
        return graph.find_executable(pkg, exe)
    except graph.GraphError as exc:
        raise RunFailure(str(exc)) from None


class Child:
    """A child process in its own session, output to a log file."""

    def __init__(self, name: str, argv: list[str], log_dir: Path) -> None:
        """Start ``argv``."""
        log_dir.mkdir(parents=True, exist_ok=True)
        self.name = name
        self.log_path = log_dir / f"{name}.log"
        self.log: IO[str] = self.log_path.open("w", encoding="utf-8")
        self.proc = subprocess.Popen(argv, stdout=self.log, stderr=subprocess.STDOUT, start_new_session=True)

    def alive(self) -> bool:
        """Tell whether the process still runs."""
        return self.proc.poll() is None

    def stop(self, timeout: float = 10.0) -> int:
        """SIGINT, then SIGTERM, then SIGKILL; returns the exit status."""
        for sig, wait in ((signal.SIGINT, timeout), (signal.SIGTERM, 3.0), (signal.SIGKILL, 3.0)):
            if self.proc.poll() is not None:
                break
            try:
                os.killpg(self.proc.pid, sig)
            except ProcessLookupError:
                break
            try:
                self.proc.wait(timeout=wait)
            except subprocess.TimeoutExpired:
                continue
        code = self.proc.wait()
        self.log.close()
        return int(code)

    def tail(self, lines: int = 8) -> str:
        """Return the last lines of the child's log."""
        try:
            text = self.log_path.read_text(encoding="utf-8", errors="replace")
        except OSError:
            return ""
        return "\n".join(text.strip().splitlines()[-lines:])


# ----------------------------------------------------------------------------- progress


class Progress:
    """A progress bar on stderr (carriage return on a terminal, a line per 10 % otherwise)."""

    def __init__(self, total: int, stream: IO[str] | None = None) -> None:
        """Start at 0 of ``total``."""
        self.total = max(1, int(total))
        self.stream = stream or sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.start = time.monotonic()
        self.last_line = -1
        self.last_draw = 0.0

    def update(self, done: int, note: str = "") -> None:
        """Show ``done`` samples."""
        frac = min(1.0, done / self.total)
        rate = done / max(1e-9, time.monotonic() - self.start)
        width = 30
        bar = "#" * int(frac * width) + "." * (width - int(frac * width))
        text = f"identify: [{bar}] {done}/{self.total} {100 * frac:3.0f} % {rate:6.0f} samples/s {note}"
        if self.tty:
            now = time.monotonic()
            if now - self.last_draw > 0.05 or done >= self.total:
                self.stream.write("\r" + text)
                self.last_draw = now
                if done >= self.total:
                    self.stream.write("\n")
                self.stream.flush()
        else:
            step = int(frac * 10)
            if step != self.last_line:
                self.last_line = step
                self.stream.write(text + "\n")
                self.stream.flush()


# ----------------------------------------------------------------------------- the ROS part


class IdentifyRun:
    """The experiment through the bridge (see the module docstring)."""

    def __init__(self, node: Any, cfg: IdentifyConfig, arm: ArmParams, expect_recorder: bool) -> None:
        """Create the publisher, subscriptions and clients."""
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.executors import SingleThreadedExecutor
        from sensor_msgs.msg import JointState
        from std_srvs.srv import Trigger

        from arm_description.ros_common import control_qos

        self.node = node
        self.cfg = cfg
        self.arm = arm
        self.expect_recorder = expect_recorder
        self.executor = SingleThreadedExecutor(context=node.context)
        self.executor.add_node(node)
        qos = control_qos()
        self.cmd_pub = node.create_publisher(JointState, COMMAND, qos)
        self.js_sub = node.create_subscription(JointState, JOINT_STATES, self.on_joint_states, qos)
        self.status_sub = node.create_subscription(DiagnosticArray, STATUS, self.on_status, qos)
        self.activate = node.create_client(Trigger, SRV_ACTIVATE)
        self.deactivate = node.create_client(Trigger, SRV_DEACTIVATE)
        self.trigger = Trigger
        self.exp = PrbsExperiment(cfg.experiment, arm)
        self.phase = "wait"  # wait -> pre -> run -> post
        self.last_stamp: int | None = None
        self.last_js_wall = time.monotonic()
        self.state: str | None = None
        self.failure = ""
        self.activated = False
        self.first_stamp: int | None = None
        self.final_stamp: int | None = None
        self.progress = Progress(cfg.experiment.n_samples)
        self.malformed = 0

    def on_status(self, msg: Any) -> None:
        """Track the bridge state; e-stop or watchdog while running fails the experiment."""
        for st in msg.status:
            for kv in st.values:
                if kv.key == "state":
                    self.state = str(kv.value).strip().lower()
        if self.state in BAD_BRIDGE_STATES and self.phase == "run" and not self.failure:
            self.failure = f"the bridge reports {self.state!r} on {STATUS}"

    def _command(self, stamp: int, u: Sequence[float] | np.ndarray) -> None:
        from arm_description.ros_common import joint_state

        self.cmd_pub.publish(joint_state(JOINT_NAMES, stamp, effort=[float(v) for v in u]))

    def on_joint_states(self, msg: Any) -> None:
        """Answer one sample with its command (u = 0 outside the experiment)."""
        from arm_description.ros_common import time_to_ns

        stamp = time_to_ns(msg.header.stamp)
        if self.last_stamp is not None and stamp <= self.last_stamp:
            return
        names = list(msg.name)
        try:
            theta = np.array([msg.position[names.index(j)] for j in JOINT_NAMES], dtype=float)
        except (ValueError, IndexError):
            self.malformed += 1
            return
        self.last_stamp = stamp
        self.last_js_wall = time.monotonic()
        if self.phase == "run" and not self.exp.done and not self.failure:
            try:
                u = self.exp.step(theta)
            except ExperimentError as exc:
                self.failure = f"bad measurement at sample {self.exp.k}: {exc}"
                u = np.zeros(len(JOINT_NAMES))
            if self.first_stamp is None:
                self.first_stamp = stamp
            self.final_stamp = stamp
            self._command(stamp, u)
            self.progress.update(self.exp.k)
        elif self.phase in ("pre", "run", "post"):
            self._command(stamp, np.zeros(len(JOINT_NAMES)))

    def spin(self, seconds: float) -> None:
        """Process callbacks for about ``seconds``."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.02)

    def missing(self) -> list[str]:
        """List what the graph lacks before the experiment may start."""
        out = []
        if self.js_sub.get_publisher_count() < 1:
            out.append(f"a publisher of {JOINT_STATES} (daq_bridge)")
        elif self.last_stamp is None:
            out.append(f"a message on {JOINT_STATES}")
        if self.node.count_subscribers(COMMAND) < 1:
            out.append(f"a subscriber of {COMMAND} (daq_bridge)")
        for name, client in ((SRV_ACTIVATE, self.activate), (SRV_DEACTIVATE, self.deactivate)):
            if not client.service_is_ready():
                out.append(f"the service {name} (daq_bridge)")
        if self.expect_recorder:
            if self.cmd_pub.get_subscription_count() < 2:
                out.append(f"the recorder subscribed to {COMMAND}")
            if self.node.count_subscribers(JOINT_STATES) < 2:
                out.append(f"the recorder subscribed to {JOINT_STATES}")
        return out

    def wait_ready(self) -> None:
        """Block until the graph is ready; RunFailure on timeout or a second command publisher."""
        start = time.monotonic()
        while True:
            self.spin(0.1)
            others = self.node.count_publishers(COMMAND) - 1
            if others > 0:
                raise RunFailure(f"{others} other node(s) publish {COMMAND} (a servo?); the experiment "
                                 "drives the bridge directly, stop them first")
            missing = self.missing()
            if not missing:
                self.spin(0.3)
                if not self.missing():
                    return
            if time.monotonic() - start > self.cfg.wait_timeout:
                raise RunFailure(f"the graph was not ready after {self.cfg.wait_timeout:g} s; missing: "
                                 + "; ".join(missing))

    def call(self, client: Any, name: str) -> tuple[bool, str]:
        """Call a Trigger service; (success, message)."""
        if not client.service_is_ready():
            return False, f"{name} is not available"
        future = client.call_async(self.trigger.Request())
        end = time.monotonic() + self.cfg.service_timeout
        while not future.done() and time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.02)
        if not future.done():
            return False, f"{name} did not answer within {self.cfg.service_timeout:g} s"
        res = future.result()
        return bool(res.success), str(res.message)

    def run(self) -> None:
        """Activate, excite every sample, deactivate; raises RunFailure."""
        say(f"waiting up to {self.cfg.wait_timeout:g} s for the bridge"
            + (" and the recorder" if self.expect_recorder else ""))
        self.wait_ready()
        self.phase = "pre"
        if self.expect_recorder:
            # Discovery is pairwise: the recorder may match the bridge's /joint_states a moment after
            # it matched us. Let it settle (answering u = 0) before anything moves.
            self.spin(self.cfg.settle)
        ok, message = self.call(self.activate, SRV_ACTIVATE)
        if not ok:
            raise RunFailure(f"the bridge refused {SRV_ACTIVATE}: {message}")
        self.activated = True
        say(f"bridge activated{': ' + message if message else ''}; {self.exp.n_samples} samples of "
            "multi-level PRBS on all joints")
        self.phase = "run"
        self.last_js_wall = time.monotonic()
        while not self.exp.done and not self.failure:
            self.executor.spin_once(timeout_sec=0.02)
            silent = time.monotonic() - self.last_js_wall
            if silent > self.cfg.joint_state_timeout:
                self.failure = (f"the bridge stopped publishing {JOINT_STATES} for {silent:.1f} s at sample "
                                f"{self.exp.k}/{self.exp.n_samples}")
        self.phase = "post"
        # One more sample so the bridge applies (and reports) the last experiment input.
        end = time.monotonic() + 1.0
        target = self.final_stamp
        while time.monotonic() < end and target is not None and (self.last_stamp or 0) <= target:
            self.executor.spin_once(timeout_sec=0.02)
        self.deactivate_bridge()
        if self.failure:
            raise RunFailure(self.failure)

    def deactivate_bridge(self) -> None:
        """Deactivate if activated (best effort)."""
        if not self.activated:
            return
        ok, message = self.call(self.deactivate, SRV_DEACTIVATE)
        self.activated = not ok
        say("bridge deactivated" if ok else f"could not deactivate the bridge: {message}")


def say(text: str) -> None:
    """One line on stdout."""
    print(f"identify: {text}", flush=True)


# ----------------------------------------------------------------------------- fitting


def write_identification_csv(bag: Path, out: Path, start_ns: int, stop_ns: int) -> tuple[Path, int]:
    """Write u (applied) and y (deg) of the experiment's samples [start_ns, stop_ns] as CSV."""
    from .runio import load_identification

    u, y = load_identification(bag, start_ns, stop_ns)
    header = ",".join([f"u_{j}" for j in JOINT_NAMES] + [f"y_{j}" for j in JOINT_NAMES])
    np.savetxt(out, np.hstack([u, y]), delimiter=",", header=header, comments="", fmt="%.9g")
    return out, int(u.shape[0])


class _Tee(io.TextIOBase):
    """Write to a stream and keep a copy."""

    def __init__(self, stream: IO[str]) -> None:
        self.stream = stream
        self.buf = io.StringIO()

    def write(self, text: str) -> int:
        self.buf.write(text)
        return self.stream.write(text)

    def flush(self) -> None:
        self.stream.flush()


def run_fit(csv: Path, models_out: Path, figure: Path, dt: float, sdp: bool,
            coordinates: str = "joint", skip: int = 0, gravity: Sequence[str] = (),
            arm_file: str = "", integrator: Sequence[str] = ()) -> tuple[int, str]:
    """Run ``dbm_identify`` on the CSV (in-process); its exit status and what it printed.

    ``integrator``: joints fitted with the pole at z = 1 (``dbm_identify --integrator``: the
    gravity-aware joints, whose u_g(q) a free denominator would absorb; arm_dbm_model.integrator).
    """
    argv = [str(csv), "--out", str(models_out), "--dt", repr(dt), "--figure", str(figure),
            "--coordinates", coordinates]
    if sdp:
        argv.append("--sdp")
    if skip:
        argv += ["--skip", str(int(skip))]
    if gravity:
        argv += ["--gravity", ",".join(gravity)]
    if integrator:
        argv += ["--integrator", ",".join(integrator)]
    if arm_file:
        argv += ["--arm-file", arm_file]
    from arm_dbm_model import identify_cli

    tee = _Tee(sys.stdout)
    with contextlib.redirect_stdout(tee):
        try:
            code = identify_cli.main(argv)
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else 1
    return int(code or 0), tee.buf.getvalue()


def model_warnings(models_file: Path) -> list[str]:
    """Return the sanity flags ``dbm_identify`` wrote into the models file (empty if unreadable)."""
    from arm_dbm_model.models_io import ModelFileError, load_models

    try:
        ms = load_models(models_file)
    except ModelFileError:
        return []
    return [str(f) for jm in ms.joints.values() for f in jm.linear_stats.get("flags", [])]


def write_report(out: Path, info: dict[str, Any], fit_text: str) -> Path:
    """``OUT/report.md``: what ran, the excitation per joint, the ranked models, the figure."""
    lines = ["# Identification run (section 5): multi-level PRBS on all joints", ""]
    warnings = info.get("warnings") or []
    if warnings:
        lines += ["**Sanity checks failed** (the models are written, flagged in the models file):", ""]
        lines += [f"* warning: {w}" for w in warnings] + [""]
    exp = info.get("experiment", {})
    lines += [f"* plant: {info.get('plant')}",
              f"* samples: {info.get('samples_done')} of {exp.get('n_samples')} at "
              f"{exp.get('sample_time')} s, "
              f"PRBS seed {exp.get('seed')}, balanced blocks of {exp.get('balance_block')} clock periods, "
              f"guard look-ahead {exp.get('lookahead')} s, margin {exp.get('margin_deg')} deg",
              f"* wall time of the experiment: {info.get('wall_time_s')} s (lockstep when simulated)",
              f"* bag: `{info.get('bag', '')}`; data: `{info.get('data_csv', '')}` (u = applied input of "
              "sample k, the effort of the next /joint_states; y = angle in degrees)",
              f"* fit from sample {info.get('fit_start', 0)} (the transient from the release pose into the "
              "bands, and the trim phase, left out); gravity-aware joints (u_g(q), pole fixed at 1): "
              f"{', '.join(info.get('gravity_joints', [])) or 'none'}",
              f"* models: `{info.get('models', '')}`", ""]
    lines += ["| joint | levels (u) | clock | offset (u) | band (deg) | θ range (deg) | u range | guarded |",
              "|---|---|---:|---:|---|---|---|---:|"]
    for j, name in enumerate(JOINT_NAMES):
        ex = exp.get("joints", [{}] * 4)[j]
        sm = info.get("summary", {}).get(name)
        if not sm:
            continue
        lines.append(
            f"| {name} | {', '.join(f'{v:g}' for v in ex.get('levels', []))} | {ex.get('clock')} | "
            f"{ex.get('offset', 0.0):.1f} | {sm['band_deg'][0]:.0f} .. {sm['band_deg'][1]:.0f} | "
            f"{sm['theta_min_deg']:.1f} .. {sm['theta_max_deg']:.1f} | "
            f"{sm['u_min']:.1f} .. {sm['u_max']:.1f} | "
            f"{100 * sm['guard_fraction']:.1f} % |")
    lines += ["", "## dbm_identify (ranked structures per joint, chosen model, SDP fit)", "", "```",
              fit_text.strip(), "```", "", "![Fig. 7](fig7.png)", ""]
    path = out / "report.md"
    path.write_text("\n".join(lines), encoding="utf-8")
    return path


# ----------------------------------------------------------------------------- main


def _interrupt(signum: int, _frame: Any) -> None:
    raise KeyboardInterrupt(signal.Signals(signum).name)


def main(args: list[str] | None = None) -> None:
    """Entry point of ``identify``."""
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.signals import SignalHandlerOptions

    raw = list(sys.argv if args is None else ["identify", *args])
    argv = rclpy.utilities.remove_ros_args(raw)[1:]
    try:
        cfg, arm = build_config(argv)
    except (UsageError, ParameterError, ExperimentError) as exc:
        print(f"error: identify: {exc}", file=sys.stderr, flush=True)
        sys.exit(EXIT_USAGE)
    from arm_description.rosenv import network_env_problem

    problem = network_env_problem(dict(os.environ))
    if problem is not None:
        print(f"error: identify: refusing to start ROS processes: {problem}", file=sys.stderr, flush=True)
        sys.exit(EXIT_USAGE)
    from arm_description.ros_common import ParameterFailure, init_ros

    try:
        init_ros(raw, "identify", signal_handler_options=SignalHandlerOptions.NO)
    except ParameterFailure as exc:
        sys.exit(exc.report())
    signal.signal(signal.SIGINT, _interrupt)
    signal.signal(signal.SIGTERM, _interrupt)
    code = EXIT_OK
    children: list[Child] = []
    recorder: Child | None = None
    runner: IdentifyRun | None = None
    node = None
    info: dict[str, Any] = {"format": "armlab-identify/1", "plant": cfg.plant or "external bridge",
                            "experiment": _jsonable_config(cfg.experiment)}
    cfg.out.mkdir(parents=True, exist_ok=True)
    t_start = time.monotonic()
    try:
        if cfg.record:
            exe = find_executable("arm_supervisor", "recorder")
            recorder = Child("recorder", [exe, "--ros-args", "-r", "__node:=recorder",
                                          "-p", f"output:={cfg.out / 'bag'}"], cfg.out / "logs")
            children.append(recorder)
            say(f"recording to {cfg.out / 'bag'}")
        if cfg.plant is not None:
            exe = find_executable("arm_daq_bridge", "daq_bridge")
            children.append(Child("daq_bridge", [exe, "--ros-args", "-r", "__node:=daq_bridge",
                                                 "-p", "backend:=sim", "-p", f"plant:={cfg.plant}",
                                                 "-p", "timing:=lockstep", "-p", f"seed:={cfg.bridge_seed}",
                                                 *(["-p", f"rig:={cfg.rig}", "-p",
                                                    f"rig_seed:={cfg.rig_seed}"] if cfg.rig else [])],
                                  cfg.out / "logs"))
            if cfg.rig:
                (cfg.out / "rig.yaml").write_text(cfg.rig_yaml, encoding="utf-8")
                say(f"rig {cfg.rig} seed {cfg.rig_seed} ({cfg.out / 'rig.yaml'})")
            say(f"started daq_bridge (sim, plant {cfg.plant}, lockstep, seed {cfg.bridge_seed})")
        node = rclpy.create_node("identify")
        runner = IdentifyRun(node, cfg, arm, expect_recorder=cfg.record)
        try:
            runner.run()
        finally:
            elapsed = time.monotonic() - t_start
            info["summary"] = runner.exp.summary()
            info["samples_done"] = runner.exp.k
            info["first_stamp_ns"] = runner.first_stamp
            info["last_stamp_ns"] = runner.final_stamp
            info["wall_time_s"] = round(elapsed, 2)
        say(f"{runner.exp.k} samples in {info['wall_time_s']} s")
        for name, s in runner.exp.summary().items():
            assert isinstance(s, dict)
            say(f"  {name:<9} θ {s['theta_min_deg']:7.1f} .. {s['theta_max_deg']:6.1f} deg (band "
                f"{s['band_deg'][0]:.0f} .. {s['band_deg'][1]:.0f}), u {s['u_min']:6.1f} .. "
                f"{s['u_max']:5.1f}, "
                f"guard {100 * s['guard_fraction']:.1f} %")
    except RunFailure as exc:
        print(f"error: identify: {exc}", file=sys.stderr, flush=True)
        info["failure"] = str(exc)
        code = EXIT_FAILED
    except (KeyboardInterrupt, ExternalShutdownException):
        print("identify: interrupted", file=sys.stderr, flush=True)
        info["failure"] = "interrupted"
        code = EXIT_INTERRUPTED
        if runner is not None:
            try:
                runner.deactivate_bridge()
            except Exception as exc:  # the context may be gone already
                print(f"identify: could not deactivate the bridge ({exc})", file=sys.stderr, flush=True)
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        # Recorder first (while the bridge still runs nothing new is applied: it is inactive).
        for child in ([recorder] if recorder else []) + [c for c in reversed(children) if c is not recorder]:
            rc = child.stop()
            if child is recorder and rc != 0 and code == EXIT_OK:
                print(f"error: identify: the recorder exited with {rc}:\n{child.tail()}", file=sys.stderr)
                code = EXIT_FAILED
    bag = cfg.out / "bag"
    if cfg.record:
        info["bag"] = str(bag)
        if (bag / "metadata.yaml").is_file():
            say(f"bag: {bag}")
        elif code == EXIT_OK:
            print(f"error: identify: the recorder did not finalise {bag}", file=sys.stderr)
            code = EXIT_FAILED
    if code == EXIT_OK and cfg.fit and runner is not None and runner.first_stamp is not None:
        assert runner.final_stamp is not None
        try:
            csv, n = write_identification_csv(bag, cfg.out / "identification_data.csv", runner.first_stamp,
                                              runner.final_stamp)
            if n != runner.exp.k:
                raise ValueError(f"the recording holds {n} of the experiment's {runner.exp.k} samples "
                                 f"(the recorder missed some; see {cfg.out / 'logs' / 'recorder.log'})")
            info["data_csv"] = str(csv)
            say(f"identification data: {csv} ({n} samples)")
            figure = cfg.out / "fig7.png"
            cfg.models_out.parent.mkdir(parents=True, exist_ok=True)
            skip = runner.exp.fit_start() if cfg.fit_from_band else 0
            if skip > n - 200:
                raise ValueError(f"only {n - skip} samples after the joints entered their bands (from sample "
                                 f"{skip}); more --samples needed")
            info["fit_start"] = skip
            info["gravity_joints"] = list(cfg.gravity_joints)
            say(f"fitting from sample {skip}" + (" (every joint inside its band)" if skip else "")
                + "; gravity-aware joints: "
                f"{', '.join(cfg.gravity_joints) or 'none'}")
            if runner.exp.trimmed_offset is not None:
                info["trimmed_offset"] = [round(float(v), 4) for v in runner.exp.trimmed_offset]
                say("trim phase: holding inputs at the band centre "
                    + ", ".join(f"{n} {v:.2f}" for n, v in zip(JOINT_NAMES, runner.exp.trimmed_offset))
                    + " u (the PRBS offsets from there on)")
            rc, fit_text = run_fit(csv, cfg.models_out, figure, arm.sample_time, cfg.sdp, cfg.coordinates,
                                   skip=skip, gravity=cfg.gravity_joints, arm_file=cfg.arm_file,
                                   integrator=cfg.gravity_joints)
            if rc != 0:
                print(f"error: identify: dbm_identify failed with exit status {rc}", file=sys.stderr)
                code = EXIT_FAILED
            else:
                info["models"] = str(cfg.models_out)
                info["figure"] = str(figure)
                info["warnings"] = model_warnings(cfg.models_out)
                for w in info["warnings"]:
                    say(f"warning: {w}")
                say(f"models: {cfg.models_out}")
                say(f"figure: {figure}")
                say(f"report: {write_report(cfg.out, info, fit_text)}")
        except (ValueError, OSError) as exc:
            print(f"error: identify: {exc}", file=sys.stderr)
            code = EXIT_FAILED
    (cfg.out / "identify.json").write_text(json.dumps(info, indent=2, default=str) + "\n", encoding="utf-8")
    say("done" if code == EXIT_OK else f"FAILED (exit {code})")
    sys.exit(code)


def _jsonable_config(exp: ExperimentConfig) -> dict[str, Any]:
    from dataclasses import asdict

    return asdict(exp)


if __name__ == "__main__":
    main()
