"""``ros2 run arm_supervisor identify``: the PRBS identification experiment of section 5, end to end.

1. Optionally starts a simulated bridge (``--plant physics|table2``: ``daq_bridge`` with backend sim,
   lockstep timing) and, unless ``--no-record``, the ``recorder`` (into ``OUT/bag``), each its own
   process (logs in ``OUT/logs``). Without ``--plant`` a running bridge is used (the real arm).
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

Arguments: ``--samples N``, ``--seed S``, ``--out DIR`` (default ``runs/identify_<UTC>``),
``--models-out FILE``, ``--plant physics|table2``, ``--rig default|nominal|PATH``, ``--rig-seed N``,
``--bridge-seed S``, ``--center DEG x4``,
``--lookahead S``, ``--margin DEG``, ``--gravity-offset auto|on|off``, ``--gravity-model auto|on|off``,
``--fit-from auto|band|start``,
``--no-record``, ``--no-fit``, ``--sdp``, ``--wait-timeout S``,
``--joint-state-timeout S``, ``--command-lead N``. ROS arguments after ``--ros-args`` are passed to rclpy.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import IO, Any

import numpy as np

from arm_description.cli_help import print_help, wants_help
from arm_description.interfaces import (
    COMMAND,
    JOINT_NAMES,
    JOINT_STATES,
    SRV_ACTIVATE,
    STATUS,
)
from arm_description.params import ArmParams, ParameterError

from . import graph
from .bridge_client import (
    EXIT_FAILED,
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_USAGE,
    BridgeClient,
    RunFailure,
    UsageError,
)
from .experiment import ExperimentConfig, ExperimentError, PrbsExperiment
from .identify_config import IdentifyConfig, argument_parser, build_config
from .identify_fit import FitSettings, fit_experiment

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
        """Create the publisher, subscriptions and the bridge client."""
        from sensor_msgs.msg import JointState

        from arm_description.ros_common import control_qos

        self.node = node
        self.cfg = cfg
        self.arm = arm
        self.expect_recorder = expect_recorder
        self.client = BridgeClient(node, cfg.service_timeout)
        qos = control_qos()
        self.cmd_pub = node.create_publisher(JointState, COMMAND, qos)
        self.js_sub = node.create_subscription(JointState, JOINT_STATES, self.on_joint_states, qos)
        self.exp = PrbsExperiment(cfg.experiment, arm)
        self.phase = "wait"  # wait -> pre -> run -> post
        self.last_stamp: int | None = None
        self.last_js_wall = time.monotonic()
        self._failure = ""
        self.activated = False
        self.first_stamp: int | None = None
        self.final_stamp: int | None = None
        self.progress = Progress(cfg.experiment.n_samples)
        self.malformed = 0
        self.period_ns = round(arm.sample_time * 1e9)
        self.next_stamp: int | None = None  # the next sample a command is to be sent for
        self.run_from = 0  # the first sample of the experiment (set at activation)
        self.theta = np.zeros(len(JOINT_NAMES))  # the newest measured angles

    @property
    def failure(self) -> str:
        """Return why the experiment failed ('' while it has not): ours, or the bridge's state."""
        return self._failure or self.client.failure

    @failure.setter
    def failure(self, why: str) -> None:
        self._failure = why

    def _command(self, stamp: int, u: Sequence[float] | np.ndarray) -> None:
        from arm_description.ros_common import joint_state

        self.cmd_pub.publish(joint_state(JOINT_NAMES, stamp, effort=[float(v) for v in u]))

    def on_joint_states(self, msg: Any) -> None:
        """Record the newest sample and top the command stream up (u = 0 outside the experiment)."""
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
        self.theta = theta
        if self.phase in ("run", "post"):
            self.stream(stamp)

    def stream(self, newest: int) -> None:
        """Send the commands of every sample up to ``newest`` + the lead (each stamped with its sample).

        Experiment inputs are computed from the newest measured angles; after the experiment's last
        sample (or a failure) the commands are u = 0.
        """
        until = newest + self.cfg.command_lead * self.period_ns
        if self.next_stamp is None:
            self.next_stamp = newest + self.period_ns
        while self.next_stamp <= until:
            stamp = self.next_stamp
            self.next_stamp += self.period_ns
            u = np.zeros(len(JOINT_NAMES))
            if self.phase == "run" and stamp >= self.run_from and not self.exp.done and not self.failure:
                try:
                    u = self.exp.step(self.theta)
                except ExperimentError as exc:
                    self.failure = f"bad measurement at sample {self.exp.k}: {exc}"
                    u = np.zeros(len(JOINT_NAMES))
                else:
                    if self.first_stamp is None:
                        self.first_stamp = stamp
                    self.final_stamp = stamp
                    self.progress.update(self.exp.k)
            self._command(stamp, u)

    def missing(self) -> list[str]:
        """List what the graph lacks before the experiment may start."""
        out = []
        if self.js_sub.get_publisher_count() < 1:
            out.append(f"a publisher of {self.js_sub.topic_name} (daq_bridge)")
        elif self.last_stamp is None:
            out.append(f"a message on {self.js_sub.topic_name}")
        if self.node.count_subscribers(COMMAND) < 1:
            out.append(f"a subscriber of {self.cmd_pub.topic_name} (daq_bridge in control direct)")
        if self.client.control is None:
            out.append(f"an {self.node.resolve_topic_name(STATUS)} message of the bridge (its control mode)")
        out += self.client.services_missing()
        if self.expect_recorder:
            if self.cmd_pub.get_subscription_count() < 2:
                out.append(f"the recorder subscribed to {self.cmd_pub.topic_name}")
            if self.node.count_subscribers(JOINT_STATES) < 2:
                out.append(f"the recorder subscribed to {self.js_sub.topic_name}")
        return out

    def missing_or_refused(self) -> list[str]:
        """:meth:`missing`, after refusing a second publisher of /arm/command (RunFailure)."""
        others = self.node.count_publishers(COMMAND) - 1
        if others > 0:
            raise RunFailure(f"{others} other node(s) publish {self.cmd_pub.topic_name}; the experiment "
                             "drives the bridge "
                             "directly, stop them first")
        return self.missing()

    def wait_ready(self) -> None:
        """Block until the graph is ready; RunFailure on timeout or a wrong graph.

        Wrong: a second command publisher, or a bridge that does not take /arm/command.
        """
        self.client.wait_ready(self.missing_or_refused, self.cfg.wait_timeout, 0.1)
        if self.client.control != "direct":
            raise RunFailure(f"the bridge applies its {self.client.control} (control {self.client.control}), "
                             f"not {self.cmd_pub.topic_name}: set "
                             "`ros2 param set /daq_bridge control direct` while it is "
                             "inactive")

    def run(self) -> None:
        """Activate, excite every sample, deactivate; raises RunFailure."""
        say(f"waiting up to {self.cfg.wait_timeout:g} s for the bridge"
            + (" and the recorder" if self.expect_recorder else ""))
        self.wait_ready()
        self.phase = "pre"
        if self.expect_recorder:
            # Discovery is pairwise: the recorder may match the bridge's /joint_states a moment after
            # it matched us. Let it settle (answering u = 0) before anything moves.
            self.client.spin(self.cfg.settle)
        ok, message = self.client.activate()
        if not ok:
            raise RunFailure(f"the bridge refused {self.node.resolve_service_name(SRV_ACTIVATE)}: {message}")
        self.activated = True
        self.client.watching = True
        say(f"bridge activated{': ' + message if message else ''}; {self.exp.n_samples} samples of "
            f"multi-level PRBS on all joints, each command {self.cfg.command_lead} samples ahead")
        self.client.catch_up(lambda: self.last_stamp, self.period_ns / 1e9)
        self.next_stamp = None  # the stream starts after the newest sample (the activation emptied
        if self.last_stamp is not None:  # the bridge's buffer)
            # The experiment begins `command_lead` samples after the newest sample seen (u = 0 until
            # then): its first input is in the bridge's buffer before its sample even if that newest
            # sample was not the bridge's last (one in flight); each input is computed from the
            # angles `command_lead` samples before its own sample.
            self.run_from = self.last_stamp + self.cfg.command_lead * self.period_ns
        self.phase = "run"
        if self.last_stamp is not None:
            self.stream(self.last_stamp)
        self.last_js_wall = time.monotonic()
        while not self.exp.done and not self.failure:
            self.client.spin_once()
            silent = time.monotonic() - self.last_js_wall
            if silent > self.cfg.joint_state_timeout:
                self.failure = (f"the bridge stopped publishing {self.js_sub.topic_name} for {silent:.1f} s "
                                f"at sample "
                                f"{self.exp.k}/{self.exp.n_samples}")
        self.phase = "post"
        # Until the bridge has applied (and reported) the last experiment input; u = 0 meanwhile.
        end = time.monotonic() + 1.0 + self.cfg.command_lead * self.period_ns / 1e9
        target = self.final_stamp
        while time.monotonic() < end and target is not None and (self.last_stamp or 0) <= target:
            self.client.spin_once()
        self.client.watching = False
        self.deactivate_bridge()
        if self.failure:
            raise RunFailure(self.failure)

    def deactivate_bridge(self) -> None:
        """Deactivate if activated (best effort)."""
        if not self.activated:
            return
        ok, message = self.client.deactivate()
        self.activated = not ok
        say("bridge deactivated" if ok else f"could not deactivate the bridge: {message}")


def say(text: str) -> None:
    """One line on stdout."""
    print(f"identify: {text}", flush=True)


# ----------------------------------------------------------------------------- fitting


# The fit step (ROS-free): arm_supervisor.identify_fit (fit_experiment, run_fit, write_report).


# ----------------------------------------------------------------------------- main


def _interrupt(signum: int, _frame: Any) -> None:
    raise KeyboardInterrupt(signal.Signals(signum).name)


def main(args: list[str] | None = None) -> None:
    """Entry point of ``identify``."""
    if wants_help(args):  # before rclpy.init and before OUT exists: the options, exit 0
        sys.exit(print_help("identify", __doc__, parser=argument_parser()))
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
                                                 "-p", "control:=direct",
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
            from arm_description.ros_common import flush_publishers

            # the recorder may be behind a lockstep run (after a failure the bridge may be dead: a dead
            # subscriber would hold the wait to its end)
            if code == EXIT_OK and not flush_publishers(node, 5.0):
                print("identify: warning: a subscriber had not received every command within 5 s",
                      file=sys.stderr, flush=True)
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
            from .runio import load_identification

            u, y = load_identification(bag, runner.first_stamp, runner.final_stamp)
            if u.shape[0] != runner.exp.k:
                log = cfg.out / "logs" / "recorder.log"
                raise ValueError(f"the recording holds {u.shape[0]} of the experiment's {runner.exp.k} "
                                 f"samples (the recorder missed some; see {log})")
            settings = FitSettings(out=cfg.out, models_out=cfg.models_out, sample_time=arm.sample_time,
                                   sdp=cfg.sdp, coordinates=cfg.coordinates,
                                   gravity_joints=cfg.gravity_joints, arm_file=cfg.arm_file)
            fit_experiment(u, y, settings, runner.exp.fit_start() if cfg.fit_from_band else 0,
                           runner.exp.trimmed_offset, info, say)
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
