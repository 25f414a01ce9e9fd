"""What the bridge applies at each sample while active: servo, open loop or direct input (no ROS).

Inside the bridge's sample loop, between the read and the write of sample k (docs/DESIGN.md
section 7, the ros2_control pattern: the controller runs in the hardware loop, the trajectory
arrives ahead of time):

* ``servo``: u_k = PI(r_k, theta_k) + ff_k (:class:`arm_daq_bridge.servo.PIServo`, anti-windup,
  clipped to +-100), r_k from the ``reference`` stream, ff_k from the ``fem`` or ``dbm`` stream
  (``feedforward``; none: 0);
* ``open_loop``: u_k = ff_k, no feedback at all (the purest test of a feedforward model);
* ``direct``: u_k from the ``command`` stream (the identification's PRBS).

Each stream is a :class:`arm_daq_bridge.stream.StreamBuffer` of samples stamped ahead. A sample
whose values have not all arrived by t_k is *missing*: the last values are held (the PI keeps
tracking the held reference) and :class:`Controller.step` says so; the bridge's safety counts the
misses and goes neutral (``watchdog``) after ``watchdog_samples`` of them. Before the first sample
of a stream has been taken after activation, the output is neutral and nothing is missing yet
(``waiting``): the bridge bounds that wait separately.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .servo import (
    DEFAULT_KI,
    DEFAULT_KP,
    U_LIMIT,
    PIServo,
    ServoError,
    ServoGains,
    validate_control,
    validate_feedforward,
)
from .stream import StreamBuffer

STREAMS = ("reference", "fem", "dbm", "command")


@dataclass(frozen=True)
class ControlConfig:
    """The controller's choice and gains (bridge parameters ``control``, ``feedforward``, ``kp``, ``ki``)."""

    control: str = "servo"
    feedforward: str = "none"
    gains: ServoGains = field(default_factory=lambda: ServoGains(DEFAULT_KP, DEFAULT_KI))
    u_limit: float = U_LIMIT

    def __post_init__(self) -> None:
        """Check the choices (ServoError names the key)."""
        validate_control(self.control)
        validate_feedforward(self.feedforward)
        if self.control == "open_loop" and self.feedforward == "none":
            raise ServoError("control open_loop applies the feedforward alone: feedforward must be "
                             "fem or dbm, got none")

    @property
    def needs(self) -> tuple[str, ...]:
        """Return the streams a sample needs."""
        if self.control == "direct":
            return ("command",)
        ff = () if self.feedforward == "none" else (self.feedforward,)
        return ff if self.control == "open_loop" else ("reference", *ff)


@dataclass(frozen=True)
class Step:
    """The controller's output for one sample."""

    u: np.ndarray
    fresh: bool  # every needed stream had this sample
    waiting: bool = False  # no stream sample taken since activation yet: neutral, not a miss
    missing: tuple[str, ...] = ()
    reference: tuple[float, ...] | None = None


class Controller:
    """Per-sample control from the buffered streams (see the module docstring)."""

    def __init__(self, config: ControlConfig, dt: float) -> None:
        """Build the PI and the empty stream buffers."""
        self.dt = float(dt)
        self.streams = {name: StreamBuffer(name) for name in STREAMS}
        self.config = config
        self.servo = PIServo(config.gains, self.dt, u_limit=config.u_limit)
        self.last: dict[str, tuple[float, ...]] | None = None
        self.missed_samples = 0  # samples of a started stream that lacked a needed value
        self.waited_samples = 0

    def configure(self, config: ControlConfig) -> None:
        """Take a new choice or gains (only while inactive: the bridge checks); forget everything."""
        self.config = config
        self.servo = PIServo(config.gains, self.dt, u_limit=config.u_limit)
        self.reset()

    def uses(self, stream: str) -> bool:
        """Tell whether samples of ``stream`` are used by the current choice."""
        return stream in self.config.needs

    def reset(self) -> int:
        """Forget the buffers, the held values and the integrators (every state change)."""
        self.servo.reset()
        self.last = None
        return sum(buf.clear() for buf in self.streams.values())

    @property
    def started(self) -> bool:
        """Tell whether a complete sample has been taken since the last reset."""
        return self.last is not None

    def ready(self, lo_ns: int, hi_ns: int) -> bool:
        """Tell whether every needed stream has a sample in [lo_ns, hi_ns) (lockstep: step now)."""
        return all(self.streams[s].has(lo_ns, hi_ns) for s in self.config.needs)

    def begins_later(self, hi_ns: int) -> bool:
        """Tell whether the streams have not started yet but their first samples are buffered ahead."""
        if self.started:
            return False
        firsts = [self.streams[s].earliest() for s in self.config.needs]
        return all(f is not None and f >= hi_ns for f in firsts)

    def step(self, lo_ns: int, hi_ns: int, theta: np.ndarray) -> Step:
        """Take this sample's values from the buffers and compute u (the module docstring's rules)."""
        cfg = self.config
        got = {s: self.streams[s].take(lo_ns, hi_ns) for s in cfg.needs}
        missing = tuple(s for s, v in got.items() if v is None)
        if not missing:
            self.last = {s: v[1] for s, v in got.items() if v is not None}
            values = self.last
        elif self.last is not None:
            self.missed_samples += 1
            values = self.last
        else:
            self.waited_samples += 1
            return Step(np.zeros(4), fresh=False, waiting=True, missing=missing)
        if cfg.control == "direct":
            u = np.asarray(values["command"], dtype=float)
            ref = None
        elif cfg.control == "open_loop":
            u = np.clip(np.asarray(values[cfg.feedforward], dtype=float), -cfg.u_limit, cfg.u_limit)
            ref = None
        else:
            ff = None if cfg.feedforward == "none" else values[cfg.feedforward]
            ref = values["reference"]
            u = self.servo.step(ref, theta, ff)
        return Step(np.asarray(u, dtype=float), fresh=not missing, missing=missing, reference=ref)
