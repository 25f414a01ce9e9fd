"""The ``identify`` experiment through the bridge, without ROS: command stream, phases, progress.

:class:`IdentifyRun` is step 3 of :mod:`arm_supervisor.identify_node` on plain numbers: a
``/joint_states`` sample is ``(stamp_ns, angles)``, a command ``(stamp_ns, u)`` goes to the
``publish`` port, the graph's counts come from the ``graph`` port (:class:`CommandGraph`), and the
bridge is reached through a :class:`arm_supervisor.bridge_client.BridgeClient` (or anything with its
methods).

The streaming rule (docs/DESIGN.md section 7, direct input): each ``/joint_states`` sample t_k
tops the stream up to t_k + ``command_lead`` samples; every command is stamped with the sample at
which it applies and computed by :class:`arm_supervisor.experiment.PrbsExperiment` from the newest
measured angles; outside the experiment (after its last sample, after a failure) u = 0.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import IO, Any

import numpy as np

from arm_description.interfaces import COMMAND, JOINT_NAMES, JOINT_STATES, SRV_ACTIVATE, STATUS, resolve
from arm_description.params import ArmParams

from .bridge_client import RunFailure, after_activation
from .experiment import ExperimentError, PrbsExperiment
from .identify_config import IdentifyConfig


def say(text: str) -> None:
    """One line on stdout."""
    print(f"identify: {text}", flush=True)


class Progress:
    """A progress bar on stderr (carriage return on a terminal, a line per 10 % otherwise)."""

    def __init__(self, total: int, stream: IO[str] | None = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        """Start at 0 of ``total``."""
        self.total = max(1, int(total))
        self.stream = stream or sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.clock = clock
        self.start = clock()
        self.last_line = -1
        self.last_draw = 0.0

    def update(self, done: int, note: str = "") -> None:
        """Show ``done`` samples."""
        frac = min(1.0, done / self.total)
        rate = done / max(1e-9, self.clock() - self.start)
        width = 30
        bar = "#" * int(frac * width) + "." * (width - int(frac * width))
        text = f"identify: [{bar}] {done}/{self.total} {100 * frac:3.0f} % {rate:6.0f} samples/s {note}"
        if self.tty:
            now = self.clock()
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


@dataclass(frozen=True)
class CommandGraph:
    """What the shell reads off the graph for :func:`missing` (counts only)."""

    joint_state_publishers: int = 0
    command_subscribers: int = 0  # count_subscribers(/arm/command)
    command_matched: int = 0  # our publisher's matched subscriptions
    joint_state_subscribers: int = 0
    command_publishers: int = 1  # ours included
    namespace: str = "/"  # the node's: the names in the messages are resolved in it
    #: the recorder's report (resolved topic -> publishers its subscription matched); None: none yet
    recorder_matched: dict[str, int] | None = None


def missing(graph: CommandGraph, have_sample: bool, control: str | None, services_missing: list[str],
            expect_recorder: bool) -> list[str]:
    """List what the graph lacks before the experiment may start."""
    def r(name: str) -> str:
        return resolve(name, graph.namespace)

    out = []
    if graph.joint_state_publishers < 1:
        out.append(f"a publisher of {r(JOINT_STATES)} (daq_bridge)")
    elif not have_sample:
        out.append(f"a message on {r(JOINT_STATES)}")
    if graph.command_subscribers < 1:
        out.append(f"a subscriber of {r(COMMAND)} (daq_bridge in control direct)")
    if control is None:
        out.append(f"an {r(STATUS)} message of the bridge (its control mode)")
    out += services_missing
    if expect_recorder:
        if graph.command_matched < 2:
            out.append(f"the recorder subscribed to {r(COMMAND)}")
        if graph.joint_state_subscribers < 2:
            out.append(f"the recorder subscribed to {r(JOINT_STATES)}")
        # and matched to the bridge's and our publishers itself (pairwise discovery)
        if graph.recorder_matched is None:
            out.append("the recorder's report on its subscriptions")
        else:
            for topic in (JOINT_STATES, COMMAND):
                if graph.recorder_matched.get(r(topic), 0) < 1:
                    out.append(f"the recorder matched to the publisher of {r(topic)}")
    return out


class IdentifyRun:
    """The experiment through the bridge (see the module docstring); :meth:`run` raises RunFailure."""

    def __init__(self, cfg: IdentifyConfig, arm: ArmParams, expect_recorder: bool, client: Any, *,
                 publish: Callable[[int, np.ndarray], None], graph: Callable[[], CommandGraph],
                 clock: Callable[[], float] = time.monotonic, progress: Progress | None = None,
                 namespace: str = "/") -> None:
        """Nothing is sent yet; ``namespace`` (the node's) resolves the names in messages."""
        self.cfg = cfg
        self.namespace = namespace
        self.arm = arm
        self.expect_recorder = expect_recorder
        self.client = client
        self._publish = publish
        self._graph = graph
        self.clock = clock
        self.exp = PrbsExperiment(cfg.experiment, arm)
        self.phase = "wait"  # wait -> pre -> run -> post
        self.last_stamp: int | None = None
        self.last_js_wall = clock()
        self._failure = ""
        self.activated = False
        self.first_stamp: int | None = None
        self.final_stamp: int | None = None
        self.progress = progress or Progress(cfg.experiment.n_samples)
        self.malformed = 0
        self.period_ns = round(arm.sample_time * 1e9)
        self.next_stamp: int | None = None  # the next sample a command is to be sent for
        self.run_from = 0  # the first sample of the experiment (set at activation)
        self.theta = np.zeros(len(JOINT_NAMES))  # the newest measured angles

    @property
    def failure(self) -> str:
        """Return why the experiment failed ('' while it has not): ours, or the bridge's state."""
        return self._failure or str(self.client.failure)

    @failure.setter
    def failure(self, why: str) -> None:
        self._failure = why

    def on_joint_state(self, stamp: int, theta: np.ndarray | None) -> None:
        """Record the newest sample and top the command stream up (``theta`` None: malformed)."""
        if self.last_stamp is not None and stamp <= self.last_stamp:
            return
        if theta is None:
            self.malformed += 1
            return
        self.last_stamp = stamp
        self.last_js_wall = self.clock()
        self.theta = np.asarray(theta, dtype=float)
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
            self._publish(stamp, u)

    def _name(self, name: str) -> str:
        return resolve(name, self.namespace)

    def missing(self) -> list[str]:
        """List what the graph lacks before the experiment may start."""
        return missing(self._graph(), self.last_stamp is not None, self.client.control,
                       list(self.client.services_missing()), self.expect_recorder)

    def missing_or_refused(self) -> list[str]:
        """:meth:`missing`, after refusing a second publisher of /arm/command (RunFailure)."""
        others = self._graph().command_publishers - 1
        if others > 0:
            raise RunFailure(f"{others} other node(s) publish {self._name(COMMAND)}; the experiment drives "
                             "the bridge "
                             "directly, stop them first")
        return self.missing()

    def wait_ready(self) -> None:
        """Block until the graph is ready; RunFailure on timeout or a wrong graph.

        Wrong: a second command publisher, or a bridge that does not take /arm/command.
        """
        self.client.wait_ready(self.missing_or_refused, self.cfg.wait_timeout, 0.1)
        if self.client.control != "direct":
            raise RunFailure(f"the bridge applies its {self.client.control} (control {self.client.control}), "
                             f"not {self._name(COMMAND)}: set `ros2 param set /daq_bridge control direct` "
                             "while it is "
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
            raise RunFailure(f"the bridge refused {self._name(SRV_ACTIVATE)}: {message}")
        self.activated = True
        self.client.watching = True
        say(f"bridge activated{': ' + message if message else ''}; {self.exp.n_samples} samples of "
            f"multi-level PRBS on all joints, each command {self.cfg.command_lead} samples ahead")
        self.client.catch_up(lambda: self.last_stamp, self.period_ns / 1e9)
        # the stream starts after the newest sample (the activation emptied the bridge's buffer), or
        # just before the first sample a lockstep bridge names
        self.next_stamp = None
        base = self.last_stamp
        if base is not None:
            base = after_activation(base, message, self.period_ns)
            # The experiment begins `command_lead` samples after that sample (u = 0 until then): its
            # first input is in the bridge's buffer before its sample even if that newest sample was
            # not the bridge's last (one in flight); each input is computed from the angles
            # `command_lead` samples before its own sample.
            self.run_from = base + self.cfg.command_lead * self.period_ns
        self.phase = "run"
        if base is not None:
            self.stream(base)
        self.last_js_wall = self.clock()
        while not self.exp.done and not self.failure:
            self.client.spin_once()
            silent = self.clock() - self.last_js_wall
            if silent > self.cfg.joint_state_timeout:
                self.failure = (f"the bridge stopped publishing {self._name(JOINT_STATES)} for "
                                f"{silent:.1f} s at sample {self.exp.k}/{self.exp.n_samples}")
        self.phase = "post"
        # Until the bridge has applied (and reported) the last experiment input; u = 0 meanwhile.
        end = self.clock() + 1.0 + self.cfg.command_lead * self.period_ns / 1e9
        target = self.final_stamp
        while self.clock() < end and target is not None and (self.last_stamp or 0) <= target:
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
