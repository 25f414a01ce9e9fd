"""The backend interface of the DAQ bridge and its error types (no ROS here).

A backend owns the I/O of one sample: :meth:`Backend.read` returns the raw potentiometer
voltages of the four joints (ratiometric, referred to the nominal 5 V pot supply of the paper's
rig, section 2), :meth:`Backend.write` applies the normalized motor inputs u in [-100, 100] for
the coming sample interval, :meth:`Backend.neutral` drives every output to its neutral level.

Simulated backends advance their plant by one sample period inside :meth:`Backend.write`
(the input written at t_k is held during [t_k, t_k+1), a zero-order hold), so a
read -> write cycle is exactly one sample of the arm.

Errors are specific: :class:`BackendUnavailable` (a driver, library or device is missing; the
message names what to install or connect), :class:`BackendIOError` (a read or write failed
while running), :class:`BackendConfigError` (a malformed channel map or parameter).
"""

from __future__ import annotations

import os
from abc import ABC, abstractmethod
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from arm_description.yamlload import safe_yaml

#: Four values in joint order: a sequence or a numpy array.
Vector = Sequence[float] | np.ndarray

#: Nominal potentiometer supply (V), section 2 of the paper.
POT_SUPPLY = 5.0


class BackendError(RuntimeError):
    """Base class of every backend error."""


class BackendUnavailable(BackendError):
    """A driver, vendor library or device is missing; the message says what to install or connect."""


class BackendIOError(BackendError):
    """A read or write failed on an opened backend."""


class BackendConfigError(BackendError, ValueError):
    """A channel map, calibration or backend parameter is malformed (the message names the key)."""


class Backend(ABC):
    """One sample's I/O: read pot volts, write u, go neutral."""

    #: short name reported in /arm/status
    name: str = "backend"
    #: True when time is simulated (lockstep possible)
    simulated: bool = False

    @abstractmethod
    def open(self) -> None:
        """Open the device(s) and set every output neutral; raise BackendUnavailable if impossible."""

    @abstractmethod
    def read(self) -> np.ndarray:
        """Return the four pot voltages (V, ratiometric to the 5 V supply), joint order."""

    @abstractmethod
    def write(self, u: Vector) -> None:
        """Apply normalized inputs u (four values in [-100, 100]) for the next sample interval."""

    @abstractmethod
    def neutral(self) -> None:
        """Drive every output to its neutral level (motors stopped) without advancing time."""

    @abstractmethod
    def close(self) -> None:
        """Set outputs neutral and release the device(s); safe to call twice."""

    def describe(self) -> str:
        """One line for logs and /arm/status."""
        return self.name

    def sim_time(self) -> float | None:
        """Return the simulated time (s) for simulated backends, None for hardware."""
        return None


def check_u(u: Vector, n: int = 4) -> np.ndarray:
    """Return u as a float array after checking its length and range (raises ValueError)."""
    arr = np.asarray(u, dtype=float)
    if arr.shape != (n,):
        raise ValueError(f"expected {n} inputs, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)) or np.any(np.abs(arr) > 100.0):
        raise ValueError(f"inputs must be finite and within [-100, 100], got {arr.tolist()}")
    return arr


def read_yaml(path: str | os.PathLike[str], what: str) -> Any:
    """Parse the YAML file ``path``; :class:`BackendConfigError` naming ``what`` if it cannot be read."""
    import yaml

    p = Path(path)
    try:
        return safe_yaml(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise BackendConfigError(f"{what} not found: {p}") from None
    except (OSError, yaml.YAMLError) as exc:
        raise BackendConfigError(f"{what} {p}: {exc}") from None
