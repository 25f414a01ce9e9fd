"""The ROS-free per-sample cycle of the DAQ bridge.

Each sample k (stamp t_k), in this order (docs/DESIGN.md section 2 / ros2_control read-update-write):

1. :meth:`Bridge.sense`: read the backend -> validate (rails, finiteness) and calibrate ->
   the state to publish (theta, velocity estimate, effort = u applied during [t_{k-1}, t_k)).
2. commands arrive through :meth:`Bridge.submit` (bad ones latch the e-stop).
3. :meth:`Bridge.actuate`: watchdog and soft limits -> write the outputs for [t_k, t_{k+1}).

Lockstep: :meth:`Bridge.command_for` tells the node whether the command stamped t_k is in.
Real time: the newest valid command not older than the last applied one is used.

Which commands may be applied at sample k (stamp t_k): a command stamped s with

* ``s <= t_k`` (none from the future),
* ``s > `` the stamp of the last applied command (none applied twice, none older),
* ``s >= t_k - command_max_age`` (default one sample period: the command of this sample or of
  the previous one; a command older than its sample's window is never applied),
* ``s >= `` the *floor*: the stamp of the sample at which the bridge last changed state
  (activation, deactivation, e-stop, reset, watchdog trip). A command stamped before the bridge
  was (re)activated or re-armed, e.g. one replayed from an old bag or one delayed past a watchdog
  trip, cannot drive the arm.

Others are ignored and counted (``ignored_commands``; the old ones also in ``stale_commands``).
The lockstep handshake's command is stamped exactly t_k, so it always qualifies.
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
from .safety import Command, CommandError, Safety, SafetyConfig, State, limit_clamp, validate_command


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
    limit_clamps: int = 0
    io_errors: int = 0
    last_limits: list[str] = field(default_factory=list)


class Bridge:
    """Backend + calibration + safety: one sample at a time."""

    def __init__(self, backend: Backend, calibration: Calibration, arm: ArmParams,
                 safety: SafetyConfig | None = None, command_max_age: float | None = None) -> None:
        """Wire the parts; call :meth:`open` next.

        ``command_max_age`` (s, default one sample period): a command stamped more than this before
        the current sample is ignored.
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
        self.pending: Command | None = None
        self._held = np.zeros(4)  # the last applied command, held for one missed sample
        self.last_applied_stamp = -1
        age = self.dt if command_max_age is None else float(command_max_age)
        if not (math.isfinite(age) and age >= 0.0):
            raise ValueError(f"command_max_age: must be a finite number >= 0 s, got {command_max_age!r}")
        self.max_age_ns = round(age * 1e9)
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
        self.pending = None
        self._held = np.zeros(4)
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
            if self.pending is not None and self.pending.stamp_ns < self.floor_ns:
                self.pending = None

    def _too_old(self, stamp_ns: int) -> bool:
        """Return True if a command stamped ``stamp_ns`` may not be applied at the current sample."""
        return (stamp_ns <= self.last_applied_stamp or stamp_ns < self.floor_ns
                or stamp_ns < self.stamp_ns - self.max_age_ns)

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

    def submit(self, names: Sequence[str], effort: Sequence[float], stamp_ns: int) -> bool:
        """Take a command message; return True if accepted. A bad command latches the e-stop."""
        try:
            cmd = validate_command(names, effort, stamp_ns)
        except CommandError as exc:
            self.counters.bad_commands += 1
            self.safety.estop(f"bad command: {exc}")
            self._neutral()
            self._sync_floor()
            return False
        self.safety.note_command(cmd)
        if cmd.stamp_ns > self.stamp_ns:
            self.counters.ignored_commands += 1  # from the future
            return False
        if self._too_old(cmd.stamp_ns):
            self.counters.ignored_commands += 1
            self.counters.stale_commands += 1
            return False
        self.counters.commands += 1
        if self.pending is None or cmd.stamp_ns >= self.pending.stamp_ns:
            self.pending = cmd
        return True

    def command_for(self, stamp_ns: int) -> bool:
        """Return True if the command stamped exactly ``stamp_ns`` is pending (lockstep handshake)."""
        return self.pending is not None and self.pending.stamp_ns == stamp_ns

    def actuate(self, timeout: bool = False, overrun: bool = False) -> np.ndarray:
        """Watchdog and limits, then write the outputs for the coming interval; return u."""
        self.safety.overrun(overrun)
        u = np.zeros(4)
        if self.safety.state in (State.ACTIVE, State.WATCHDOG):
            cmd = self.pending
            self.pending = None
            if cmd is not None and self._too_old(cmd.stamp_ns):
                # submitted in time, but this sample came before it was applied (outside its window now)
                self.counters.ignored_commands += 1
                self.counters.stale_commands += 1
                cmd = None
            if cmd is not None and not timeout:
                self.safety.fresh()
                self.last_applied_stamp = cmd.stamp_ns
                self._held = cmd.u
                u = cmd.u.copy()
            else:
                self.counters.watchdog_misses += 1
                if not self.safety.miss(immediate=timeout):
                    u = self._held.copy()
            if self.safety.state != State.ACTIVE:
                u = np.zeros(4)
        else:
            self.pending = None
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
