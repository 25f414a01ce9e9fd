"""Pieces shared by the simulated plants: potentiometer model, motor-driver model, sim backend base.

Potentiometer (section 2 of the paper: resistive pots on a 5 V supply, read by the DAQ
boards): the wiper voltage is ``center + k (theta)`` with ``k = 5 V / travel`` (a
``pot_travel_deg`` single-turn element centred on theta = 0), plus Gaussian noise, clipped to
the rails and quantised to 12 bits over 0..5 V (~0.085 deg/bit for 350 deg of travel).

Motor driver (the rig's signal-conditioning unit, not described in the paper): an optional
input delay of whole samples, a dead zone on |u| (inside it the output is zero and the drive
brakes) and saturation at +-V_s; the dead zone is re-scaled so that u = 100 still gives V_s.
"""

from __future__ import annotations

import functools
import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .backend import POT_SUPPLY, Backend, BackendConfigError, Vector, check_u

N_JOINTS = 4
ADC_BITS = 12


def initial_pose(initial_theta: Vector) -> np.ndarray:
    """Return the start angles (rad) of a simulated arm, checked: N_JOINTS finite values."""
    theta0 = np.asarray(initial_theta, dtype=float)
    if theta0.shape != (N_JOINTS,) or not np.all(np.isfinite(theta0)):
        raise BackendConfigError(f"initial_positions: need {N_JOINTS} finite angles, got {initial_theta!r}")
    return theta0


@dataclass(frozen=True)
class PotModel:
    """Simulated potentiometers: theta (rad) -> wiper volts, with noise and quantisation."""

    travel_deg: float = 350.0
    noise_volts: float = 0.0007
    bits: int = ADC_BITS
    sign: tuple[float, ...] = (1.0, 1.0, 1.0, 1.0)

    @property
    def volts_per_rad(self) -> float:
        """Slope of the pot (V/rad)."""
        return POT_SUPPLY / math.radians(self.travel_deg)

    def volts(self, theta: np.ndarray, rng: np.random.Generator | None) -> np.ndarray:
        """Wiper voltages of the angles ``theta`` (rad), noisy and quantised."""
        v = POT_SUPPLY / 2 + np.asarray(self.sign) * self.volts_per_rad * np.asarray(theta, dtype=float)
        if rng is not None and self.noise_volts > 0.0:
            v = v + rng.normal(0.0, self.noise_volts, size=v.shape)
        v = np.clip(v, 0.0, POT_SUPPLY)
        if self.bits > 0:
            lsb = POT_SUPPLY / (2**self.bits)
            v = np.minimum(np.round(v / lsb), 2**self.bits - 1) * lsb
        return np.asarray(v, dtype=float)

    def calibration(self) -> dict[str, dict[str, float | list[float]]]:
        """Return the exact calibration of these pots (gain rad/V, offset rad, travel V) per joint."""
        out: dict[str, dict[str, float | list[float]]] = {}
        from arm_description.interfaces import JOINT_NAMES

        for name, s in zip(JOINT_NAMES, self.sign):
            gain = s / self.volts_per_rad
            out[name] = {"gain": gain, "offset": -gain * POT_SUPPLY / 2, "travel": [0.02, 4.98]}
        return out


@dataclass
class DriverModel:
    """Motor driver: input delay (whole samples), dead zone (u units), saturation at +-V_s.

    The driver's output lag is not here: the physics plant gives it to MuJoCo as the actuator's
    first-order filter dynamics (exact within each 1 ms step).
    """

    supply_voltage: float
    dead_zone: Sequence[float] = (0.0, 0.0, 0.0, 0.0)
    delay: Sequence[int] = (0, 0, 0, 0)
    _queues: list[deque[float]] = field(default_factory=list, init=False, repr=False)

    def __post_init__(self) -> None:
        """Validate and build the delay lines."""
        for key, vals in (("dead_zone", self.dead_zone), ("input_delay", self.delay)):
            if len(vals) != N_JOINTS or any((not math.isfinite(float(v))) or float(v) < 0 for v in vals):
                raise BackendConfigError(f"{key}: need {N_JOINTS} finite values >= 0, got {list(vals)}")
        if any(float(d) >= 100.0 for d in self.dead_zone):
            raise BackendConfigError(f"dead_zone: must be < 100, got {list(self.dead_zone)}")
        self.reset()

    def reset(self) -> None:
        """Empty the delay lines (as after power-up: zero inputs queued)."""
        self._queues = [deque([0.0] * int(d), maxlen=int(d) + 1) for d in self.delay]

    def push(self, u: np.ndarray) -> np.ndarray:
        """Enter this sample's u; return the target volts after delay, dead zone and saturation."""
        out = np.zeros(N_JOINTS)
        for j in range(N_JOINTS):
            q = self._queues[j]
            q.append(float(u[j]))
            uj = q.popleft()
            dz = float(self.dead_zone[j])
            mag = max(0.0, abs(uj) - dz) / (100.0 - dz)
            out[j] = math.copysign(min(mag, 1.0) * self.supply_voltage, uj) if mag > 0 else 0.0
        return out

    def stop(self) -> None:
        """Neutral now: the delay lines are flushed (nothing queued reaches the motors)."""
        self.reset()


class SimBackend(Backend):
    """Base of the simulated backends: pots + ZOH stepping by one sample in :meth:`write`.

    ``last_u`` is the input the outputs hold now: what :meth:`write` applied, zero after
    :meth:`neutral` (each subclass's ``neutral`` is wrapped to record that, so a plant cannot
    forget it and the bridge's shutdown line reports what the outputs really are).
    """

    simulated = True

    def __init_subclass__(cls, **kwargs: Any) -> None:
        """Wrap a subclass's own ``neutral`` so that it also sets ``last_u`` to zero."""
        super().__init_subclass__(**kwargs)
        own = cls.__dict__.get("neutral")
        if own is None or getattr(own, "_records_neutral", False):
            return

        @functools.wraps(own)
        def neutral(self: SimBackend) -> None:
            own(self)
            self.last_u = np.zeros(N_JOINTS)  # only once the outputs really went neutral

        neutral._records_neutral = True  # type: ignore[attr-defined]
        cls.neutral = neutral  # type: ignore[method-assign,assignment]

    def __init__(self, sample_time: float, pot: PotModel, seed: int) -> None:
        """Set the sample period, pot model and random seed."""
        if not (math.isfinite(sample_time) and sample_time > 0):
            raise BackendConfigError(f"sample_time: must be > 0, got {sample_time!r}")
        self.sample_time = float(sample_time)
        self.pot = pot
        self.seed = int(seed)
        self.rng = np.random.default_rng(self.seed)
        self.k = 0
        self.last_u = np.zeros(N_JOINTS)
        self.is_open = False

    def open(self) -> None:
        """Nothing to open; outputs neutral."""
        self.is_open = True
        self.neutral()

    def close(self) -> None:
        """Set the outputs neutral."""
        self.neutral()
        self.is_open = False

    def sim_time(self) -> float:
        """Return the simulated time of the current sample (s)."""
        return self.k * self.sample_time

    def theta(self) -> np.ndarray:
        """Return the true DH joint angles (rad); implemented by the plant."""
        raise NotImplementedError

    def read(self) -> np.ndarray:
        """Pot volts of the current state (noisy, 12-bit)."""
        return self.pot.volts(self.theta(), self.rng)

    def write(self, u: Vector) -> None:
        """Hold u for one sample period and advance the plant to the next sample."""
        arr = check_u(u)
        self.last_u = arr
        self._step(arr)
        self.k += 1

    def _step(self, u: np.ndarray) -> None:
        raise NotImplementedError
