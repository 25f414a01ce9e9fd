"""The ROS-free per-sample cycle of the DAQ bridge.

Each sample k (stamp t_k), in this order (docs/DESIGN.md section 7; ros2_control's read-update-write):

1. :meth:`Bridge.sense`: read the backend -> validate (rails, finiteness) and calibrate ->
   the state to publish (theta, velocity estimate, effort = u applied during [t_{k-1}, t_k)).
2. :meth:`Bridge.actuate`: the controller (:mod:`arm_daq_bridge.control`: servo, open loop or
   direct input) takes sample k's values from the stream buffers, then the watchdog and the soft
   limits, then the write of the outputs for [t_k, t_{k+1}).

Stream samples (reference, feedforward, command) arrive ahead of their sample through
:meth:`Bridge.submit_stream` (:meth:`Bridge.submit` for ``/arm/command``); a malformed or
non-finite one of a stream in use latches the e-stop (so does a reference outside the joint limits
or an input outside +-100). Sample k takes the stream sample stamped s with

    t_k - command_max_age  <=  s  <  t_k + T/2

(default ``command_max_age`` T/2: exactly this sample's), and never one stamped before the *floor*:
the sample at which the bridge last changed state (activation, deactivation, e-stop, reset,
watchdog trip). Every state change also empties the buffers, so a sample sent before the bridge was
(re)activated or re-armed, e.g. one replayed from an old bag or one delayed past a watchdog trip,
cannot drive the arm. A sample that lacks its values holds the last ones for at most
``watchdog_samples`` samples, then the outputs go neutral and the state is ``watchdog``.
Refused samples are counted (``ignored_commands``; the stale ones also in ``stale_commands``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from arm_description.interfaces import JOINT_NAMES
from arm_description.params import ArmParams

from .backend import Backend, BackendError
from .calibration import Calibration
from .control import ControlConfig, Controller
from .safety import CommandError, Safety, SafetyConfig, State, limit_clamp, validate_command


@dataclass
class Sample:
    """What the bridge publishes for one sample."""

    stamp_ns: int
    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray
    volts: np.ndarray


@dataclass
class Counters:
    """Counts reported in /arm/status."""

    samples: int = 0
    commands: int = 0
    bad_commands: int = 0
    ignored_commands: int = 0
    stale_commands: int = 0  # ignored because older than the window or than the floor
    watchdog_misses: int = 0
    waiting_samples: int = 0  # active, before the first stream sample (neutral output)
    late_samples: int = 0  # stream samples that arrived after their sample's window
    limit_clamps: int = 0
    io_errors: int = 0
    last_limits: list[str] = field(default_factory=list)


class Bridge:
    """Backend + calibration + safety: one sample at a time."""

    def __init__(self, backend: Backend, calibration: Calibration, arm: ArmParams,
                 safety: SafetyConfig | None = None, command_max_age: float | None = None,
                 control: ControlConfig | None = None, start_timeout: float = 1.0) -> None:
        """Wire the parts; call :meth:`open` next.

        ``command_max_age`` (s, default half a sample period): a stream sample stamped more than this
        before the current sample is never applied. ``control`` (default: direct input, the
        ``/arm/command`` stream) chooses what is applied while active (:mod:`arm_daq_bridge.control`).
        ``start_timeout`` (s): active this long without any stream sample -> ``watchdog``.
        """
        self.backend = backend
        self.cal = calibration
        self.arm = arm
        self.safety = Safety(safety)
        self.dt = arm.sample_time
        self.lower = np.array([lim.lower for lim in arm.limits])
        self.upper = np.array([lim.upper for lim in arm.limits])
        self.counters = Counters()
        self.applied = np.zeros(4)  # u during the current interval
        self.controller = Controller(control or ControlConfig(control="direct"), self.dt)
        self.half_ns = round(self.dt * 1e9) // 2
        age = self.dt / 2 if command_max_age is None else float(command_max_age)
        if not (math.isfinite(age) and age >= 0.0):
            raise ValueError(f"command_max_age: must be a finite number >= 0 s, got {command_max_age!r}")
        self.max_age_ns = round(age * 1e9)
        self.reference_applied: tuple[float, ...] | None = None
        self.start_samples = max(1, round(float(start_timeout) / self.dt))
        self.waited = 0  # consecutive waiting samples since the last state change
        self.floor_ns = -1  # commands stamped before this are ignored (moved on every state change)
        self._transitions = 0
        self.prev_position: np.ndarray | None = None
        self.last: Sample | None = None
        self.fault = ""  # a present (not latched) fault, e.g. a pot at a rail
        self.stamp_ns = 0
        self.is_open = False

    # ------------------------------------------------------------------ lifecycle
    def open(self) -> None:
        """Open the backend (raises BackendUnavailable); outputs neutral."""
        self.backend.open()
        self.is_open = True

    def close(self) -> None:
        """Neutral outputs and release the backend."""
        if self.is_open:
            try:
                self.backend.close()
            finally:
                self.is_open = False

    def _neutral(self) -> None:
        self.applied = np.zeros(4)
        try:
            self.backend.neutral()
        except Exception as exc:
            self.counters.io_errors += 1
            self.safety.estop(f"I/O error while going neutral: {exc}")

    def activate(self) -> tuple[bool, str]:
        """Service /arm/activate."""
        if not self.is_open:
            return False, "backend not open"
        if self.fault:
            return False, f"fault present: {self.fault}"
        result = self.safety.activate()
        self._sync_floor()
        return result

    def deactivate(self) -> tuple[bool, str]:
        """Service /arm/deactivate: outputs neutral at once."""
        ok, msg = self.safety.deactivate()
        self._neutral()
        self._sync_floor()
        return ok, msg

    def estop(self, reason: str = "e-stop requested") -> tuple[bool, str]:
        """Service /arm/estop: latch and go neutral at once."""
        self.safety.estop(reason)
        self._neutral()
        self._sync_floor()
        return True, f"e-stop latched: {self.safety.reason}"

    def reset(self) -> tuple[bool, str]:
        """Service /arm/reset."""
        result = self.safety.reset(self.fault or None)
        self._sync_floor()
        return result

    def _sync_floor(self) -> None:
        """After any state change, move the floor to the current sample (older commands never apply)."""
        if self.safety.transitions != self._transitions:
            self._transitions = self.safety.transitions
            self.floor_ns = max(self.floor_ns, self.stamp_ns)
            self.waited = 0
            self.controller.reset()  # buffered samples from before the change never apply

    def configure(self, control: ControlConfig) -> tuple[bool, str]:
        """Choose what is applied while active (servo, open loop, direct; gains): only while inactive."""
        if self.safety.state in (State.ACTIVE, State.WATCHDOG):
            return False, f"the bridge is {self.safety.state.value}: deactivate it first"
        self.controller.configure(control)
        return True, f"control {control.control}, feedforward {control.feedforward}"

    def window(self, stamp_ns: int | None = None) -> tuple[int, int]:
        """Return the stamps [lo, hi) a stream sample may carry to apply at the sample ``stamp_ns``."""
        t = self.stamp_ns if stamp_ns is None else int(stamp_ns)
        return t - self.max_age_ns, t + self.half_ns

    @property
    def state(self) -> State:
        """Return the current state."""
        return self.safety.state

    # ------------------------------------------------------------------ cycle
    def sense(self, stamp_ns: int) -> Sample | None:
        """Read, validate and calibrate; None if the read failed (e-stop latched)."""
        self.stamp_ns = int(stamp_ns)
        self.counters.samples += 1
        try:
            volts = np.asarray(self.backend.read(), dtype=float)
            if volts.shape != (4,):
                raise BackendError(f"backend returned {volts.shape} readings, expected 4")
        except Exception as exc:
            self.counters.io_errors += 1
            self.safety.estop(f"I/O error on read: {exc}")
            self._neutral()
            self.fault = f"read failed: {exc}"
            self._sync_floor()
            return None
        rails = self.cal.rails(volts)
        if rails:
            self.fault = ", ".join(f"{JOINT_NAMES[i]} pot at a rail ({volts[i]:.3f} V)" for i in rails)
            self.safety.estop(self.fault)
            self._neutral()
        else:
            self.fault = ""
        self._sync_floor()
        position = self.cal.angles(volts)
        # a railed joint keeps its last good angle so the published state stays finite
        if rails and self.prev_position is not None:
            for i in rails:
                position[i] = self.prev_position[i]
        if self.prev_position is None:
            velocity = np.zeros(4)
        else:
            velocity = (position - self.prev_position) / self.dt
        self.prev_position = position
        sample = Sample(self.stamp_ns, position, velocity, self.applied.copy(), volts)
        self.last = sample
        return sample

    def _bad(self, what: str, exc: Exception) -> bool:
        self.counters.bad_commands += 1
        self.safety.estop(f"bad {what}: {exc}")
        self._neutral()
        self._sync_floor()
        return False

    def submit(self, names: Sequence[str], effort: Sequence[float], stamp_ns: int) -> bool:
        """Take an ``/arm/command`` message; return True if buffered. A bad command latches the e-stop."""
        try:
            cmd = validate_command(names, effort, stamp_ns)
        except CommandError as exc:
            return self._bad("command", exc)
        self.safety.note_command(cmd)
        return self._put("command", cmd.stamp_ns, tuple(float(v) for v in cmd.u))

    def submit_stream(self, stream: str, values: Sequence[float], stamp_ns: int) -> bool:
        """Buffer a reference (rad, joint order) or a feedforward (u) sample; True if kept.

        Samples of a stream the controller does not use are ignored (False). Non-finite values,
        a reference outside the joint limits or a feedforward outside +-100 latch the e-stop.
        """
        if not self.controller.uses(stream):
            return False
        v = np.asarray(values, dtype=float)
        try:
            if v.shape != (4,) or not np.all(np.isfinite(v)):
                raise CommandError(f"expected 4 finite values, got {v.tolist()}")
            if stream == "reference":
                out = [f"{JOINT_NAMES[i]} {math.degrees(v[i]):.2f} deg" for i in range(4)
                       if not self.lower[i] <= v[i] <= self.upper[i]]
                if out:
                    raise CommandError(f"outside the joint limits: {', '.join(out)}")
            elif np.any(np.abs(v) > 100.0):
                raise CommandError(f"outside [-100, 100]: {v.tolist()}")
        except CommandError as exc:
            return self._bad(stream, exc)
        return self._put(stream, int(stamp_ns), tuple(float(x) for x in v))

    def _put(self, stream: str, stamp_ns: int, values: tuple[float, ...]) -> bool:
        if not self.controller.uses(stream):
            return False
        if self.safety.state not in (State.ACTIVE, State.WATCHDOG):
            self.counters.ignored_commands += 1  # never buffered: activation would empty it anyway
            return False
        why = self.controller.streams[stream].put(stamp_ns, values, self.window()[0], self.floor_ns)
        if why:
            self.counters.ignored_commands += 1
            if why == "stale":
                self.counters.stale_commands += 1
            elif why == "late":
                self.counters.late_samples = sum(b.counts.late for b in self.controller.streams.values())
            return False
        self.counters.commands += 1
        return True

    def ready(self) -> bool:
        """Tell whether the current sample may be stepped at once (lockstep: its values are in).

        Also True when the streams begin later (the sample is stepped neutral, waiting).
        """
        lo, hi = self.window()
        return self.controller.ready(lo, hi) or self.controller.begins_later(hi)

    def actuate(self, timeout: bool = False, overrun: bool = False) -> np.ndarray:
        """Run the controller, watchdog and limits, then write the outputs for the interval; return u.

        ``timeout`` (lockstep): the sample's values did not arrive within the wall-clock timeout:
        neutral and ``watchdog`` at once.
        """
        self.safety.overrun(overrun)
        u = np.zeros(4)
        self.reference_applied = None
        if self.safety.state in (State.ACTIVE, State.WATCHDOG):
            lo, hi = self.window()
            step = self.controller.step(lo, hi, self.last.position if self.last is not None else np.zeros(4))
            # the buffers count what came late, at arrival or when taken: one place
            self.counters.late_samples = sum(b.counts.late for b in self.controller.streams.values())
            if step.fresh and not timeout:
                self.safety.fresh()
                u = step.u.copy()
                self.reference_applied = step.reference
            elif step.waiting and not timeout and self.waited < self.start_samples:
                self.counters.waiting_samples += 1  # neutral until the streams begin
                self.waited += 1
            else:
                self.counters.watchdog_misses += 1
                why = (f"no {'/'.join(step.missing)} sample within {self.start_samples} samples of "
                       "activation") if step.waiting else (
                       f"lockstep timeout: no {'/'.join(step.missing)} for the sample" if timeout else
                       f"no {'/'.join(step.missing)} for {self.safety.misses + 1} samples")
                if not self.safety.miss(immediate=timeout or step.waiting, reason=why):
                    u = step.u.copy()  # the last values held (at most watchdog_samples samples)
                    self.reference_applied = step.reference
            if self.safety.state != State.ACTIVE:
                u = np.zeros(4)
                self._sync_floor()
        if np.any(u != 0.0) and self.last is not None:
            clamped, hits = limit_clamp(u, self.last.position, self.last.velocity, self.lower,
                                        self.upper, self.safety.cfg)
            if not np.array_equal(clamped, u):
                self.counters.limit_clamps += 1
            self.counters.last_limits = hits
            u = clamped
        try:
            self.backend.write(u)
        except Exception as exc:
            self.counters.io_errors += 1
            self.safety.estop(f"I/O error on write: {exc}")
            self._neutral()
            self._sync_floor()
            return np.zeros(4)
        self.applied = u
        self._sync_floor()
        return u

    def cycle(self, stamp_ns: int, command: tuple[Sequence[str], Sequence[float]] | None = None,
              overrun: bool = False) -> Sample | None:
        """Run sense -> (submit the command stamped stamp_ns) -> actuate; for plain tests and benches."""
        sample = self.sense(stamp_ns)
        if command is not None:
            self.submit(command[0], command[1], stamp_ns)
        self.actuate(overrun=overrun)
        return sample


def ns(seconds: float) -> int:
    """Integer nanoseconds of seconds (sample stamps are k * T exactly)."""
    return round(seconds * 1e9) if math.isfinite(seconds) else 0
