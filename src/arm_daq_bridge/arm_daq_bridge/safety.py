"""Safety of the bridge (no ROS): states, command validation, watchdog, e-stop latch, soft limits.

States follow ros2_control's lifecycle idea (docs/DESIGN.md section 6):

* ``inactive``: reads and publishes, never moves (outputs neutral). Initial state.
* ``active``: applies valid commands.
* ``watchdog``: active, but no valid command for ``watchdog_samples`` samples (or, in lockstep,
  none within the wall-clock timeout): outputs neutral until a fresh command arrives.
* ``estop``: latched. Entered on request, on a pot at a rail (open wiper), an I/O exception,
  a NaN/inf/out-of-range/wrongly named command (in any state), or ``overrun_limit``
  consecutive overruns while active. Left only by :meth:`Safety.reset`, which requires that the
  fault is gone and that the latest command since the latch is all zero (or there was none);
  reset leads to ``inactive`` (activate again to move). The reason is the first fault's (at most
  :data:`REASON_MAX` characters) and a count of the further ones while latched ("... (+N more)"):
  it stays short however many faults follow.

Soft limits (:func:`limit_clamp`) are one-sided: near a DH limit, only inputs that move the
joint away from it pass. "Near" includes the stopping distance: joint j is near its upper
limit when ``theta_j + max(omega_j, 0) * stop_time_j >= upper_j - margin``. Because the elbow
and wrist motors drive absolute angles q = T theta, a DH limit restricts every motor whose q
enters that theta (theta3 = q3 - q2: near theta3's upper limit, u3 <= 0 and u2 >= 0).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from enum import StrEnum

import numpy as np

from arm_description.interfaces import JOINT_NAMES, U_LIMIT

#: the longest reason kept (characters); a longer one is cut with "..."
REASON_MAX = 300

#: theta = T_INV q (d theta_j / d q_i)
T_INV = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, -1.0, 1.0, 0.0], [0.0, 0.0, -1.0, 1.0]])


class State(StrEnum):
    """Bridge states as reported in /arm/status."""

    INACTIVE = "inactive"
    ACTIVE = "active"
    WATCHDOG = "watchdog"
    ESTOP = "estop"


class CommandError(ValueError):
    """A command that must not be applied (the message says why)."""


@dataclass(frozen=True)
class Command:
    """A validated command: stamp (ns) and u in joint order."""

    stamp_ns: int
    u: np.ndarray


def validate_command(names: Sequence[str], effort: Sequence[float], stamp_ns: int) -> Command:
    """Check names, lengths, finiteness and |u| <= 100; return u in joint order."""
    names = list(names)
    eff = list(effort)
    if sorted(names) != sorted(JOINT_NAMES) or len(names) != len(set(names)):
        raise CommandError(f"command joint names {names} are not {list(JOINT_NAMES)}")
    if len(eff) != len(names):
        raise CommandError(f"command has {len(eff)} efforts for {len(names)} names")
    u = np.array([float(eff[names.index(n)]) for n in JOINT_NAMES])
    if not np.all(np.isfinite(u)):
        raise CommandError(f"command contains NaN/inf: {u.tolist()}")
    if np.any(np.abs(u) > U_LIMIT):
        raise CommandError(f"command outside [-{U_LIMIT:g}, {U_LIMIT:g}]: {u.tolist()}")
    return Command(int(stamp_ns), u)


@dataclass(frozen=True)
class SafetyConfig:
    """Safety knobs."""

    watchdog_samples: int = 2
    overrun_limit: int = 3
    limit_margin: float = math.radians(2.0)
    stop_time: tuple[float, ...] = (0.3, 0.3, 0.3, 0.3)


def limit_clamp(u: np.ndarray, theta: np.ndarray, omega: np.ndarray, lower: np.ndarray,
                upper: np.ndarray, cfg: SafetyConfig) -> tuple[np.ndarray, list[str]]:
    """One-sided clamp of u near the DH limits (margin includes the stopping distance)."""
    lo_u = np.full(4, -math.inf)
    hi_u = np.full(4, math.inf)
    hits = []
    stop = np.asarray(cfg.stop_time, dtype=float)
    for j in range(4):
        near_hi = theta[j] + max(float(omega[j]), 0.0) * stop[j] >= upper[j] - cfg.limit_margin
        near_lo = theta[j] + min(float(omega[j]), 0.0) * stop[j] <= lower[j] + cfg.limit_margin
        for i in range(4):
            c = T_INV[j, i]
            if c == 0.0:
                continue
            if near_hi:  # forbid d theta_j > 0: c * u_i <= 0
                if c > 0:
                    hi_u[i] = min(hi_u[i], 0.0)
                else:
                    lo_u[i] = max(lo_u[i], 0.0)
            if near_lo:
                if c > 0:
                    lo_u[i] = max(lo_u[i], 0.0)
                else:
                    hi_u[i] = min(hi_u[i], 0.0)
        if near_hi:
            hits.append(f"{JOINT_NAMES[j]}:upper")
        if near_lo:
            hits.append(f"{JOINT_NAMES[j]}:lower")
    out = np.where(lo_u > hi_u, 0.0, np.clip(u, lo_u, hi_u))
    return out, hits


def _short(reason: str) -> str:
    """Return the reason cut to :data:`REASON_MAX` characters."""
    return reason if len(reason) <= REASON_MAX else reason[: REASON_MAX - 3] + "..."


class Safety:
    """The state machine; every transition is recorded in ``events``."""

    def __init__(self, cfg: SafetyConfig | None = None) -> None:
        """Start inactive."""
        self.cfg = cfg or SafetyConfig()
        self.state = State.INACTIVE
        self.reason = ""
        self.events: list[tuple[str, str, str]] = []
        self.transitions = 0  # state changes so far (the bridge moves its command floor on each)
        self.more_reasons = 0  # further e-stop reasons while latched (counted, not kept)
        self._first = ""
        self.misses = 0
        self.overruns = 0
        self.cmd_since_latch: Command | None = None

    def _go(self, new: State, why: str) -> None:
        why = _short(why)
        self._first = why
        if new != self.state:
            self.events.append((self.state.value, new.value, why))
            self.transitions += 1
        self.state = new
        self.reason = why
        self.more_reasons = 0

    @property
    def moving_allowed(self) -> bool:
        """Return True in active (a command may be applied)."""
        return self.state == State.ACTIVE

    def activate(self) -> tuple[bool, str]:
        """Inactive -> active."""
        if self.state == State.ESTOP:
            return False, f"e-stop latched ({self.reason}); call reset first"
        if self.state in (State.ACTIVE, State.WATCHDOG):
            return True, f"already {self.state.value}"
        self.misses = 0
        self.overruns = 0
        self._go(State.ACTIVE, "activate requested")
        return True, "active"

    def deactivate(self) -> tuple[bool, str]:
        """Active/watchdog -> inactive (an e-stop stays latched)."""
        if self.state == State.ESTOP:
            return False, f"e-stop latched ({self.reason}); deactivate does not clear it"
        self._go(State.INACTIVE, "deactivate requested")
        return True, "inactive"

    def estop(self, reason: str) -> None:
        """Latch the e-stop."""
        self.cmd_since_latch = None
        if self.state == State.ESTOP:
            if _short(reason) != self._first:  # the same fault again (a railed pot each sample) is no news
                self.more_reasons += 1
                self.reason = f"{self._first} (+{self.more_reasons} more)"
            return
        self._go(State.ESTOP, reason)

    def reset(self, fault_present: str | None) -> tuple[bool, str]:
        """E-stop -> inactive, if the fault is gone and the latest command is zero."""
        if self.state != State.ESTOP:
            return False, f"not in e-stop (state {self.state.value})"
        if fault_present:
            return False, f"fault still present: {fault_present}"
        cmd = self.cmd_since_latch
        if cmd is not None and np.any(cmd.u != 0.0):
            return False, f"latest command is not zero ({cmd.u.tolist()}); send u = 0 first"
        self.overruns = 0
        self.misses = 0
        self._go(State.INACTIVE, "reset requested")
        return True, "inactive"

    def note_command(self, cmd: Command) -> None:
        """Record a valid command (for the reset condition)."""
        if self.state == State.ESTOP:
            self.cmd_since_latch = cmd

    def fresh(self) -> None:
        """Record that a fresh valid command arrived for this sample."""
        self.misses = 0
        if self.state == State.WATCHDOG:
            self._go(State.ACTIVE, "fresh command")

    def miss(self, immediate: bool = False, reason: str = "") -> bool:
        """No fresh command this sample; return True if outputs must go neutral."""
        if self.state not in (State.ACTIVE, State.WATCHDOG):
            return True
        self.misses += 1
        if immediate or self.misses >= self.cfg.watchdog_samples:
            self._go(State.WATCHDOG, reason or ("lockstep timeout: no values for the sample" if immediate
                                                else f"no valid values for {self.misses} samples"))
            return True
        return False

    def overrun(self, happened: bool) -> None:
        """Count consecutive overruns; latch when active (driving the arm) and the limit is reached.

        In ``watchdog`` the outputs are already neutral: late samples hold nothing but neutral, so
        they do not count towards the latch (the bridge's own total still reports them: a single
        310 ms stall of a real-time bridge in watchdog, the loop catching up on the samples it
        missed, e-stopped it: 1 run in ~8 of a replay test). A fresh command re-arms it, and
        ``overrun_limit`` consecutive late samples while driving latch as before.
        """
        self.overruns = self.overruns + 1 if happened and self.state == State.ACTIVE else 0
        if self.overruns >= self.cfg.overrun_limit:
            self.estop(f"{self.overruns} consecutive overruns")
