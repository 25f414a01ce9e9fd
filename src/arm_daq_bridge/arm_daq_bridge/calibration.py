"""Potentiometer calibration: per-joint gain, offset and travel, YAML file and fitting (no ROS).

Model per joint: ``theta = gain * v + offset`` with v the ratiometric wiper voltage (V,
referred to the 5 V pot supply), gain in rad/V, offset in rad. ``travel`` = [v_min, v_max] is
the usable electrical travel: a reading outside it means the wiper is at a rail (open wiper,
broken wire, pot past its end) and the bridge latches an e-stop.

File format (``armlab-calibration/1``)::

    format: armlab-calibration/1
    joints:
      slew: {gain: 1.2217, offset: -3.0543, travel: [0.02, 4.98]}
      ...

Fitting: :func:`fit_joint` takes recorded (volts, known angle) pairs; two points give the exact
line, more points a least-squares line (with its rms residual reported).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from arm_description.interfaces import JOINT_NAMES

from .backend import BackendConfigError, Vector, read_yaml

FORMAT = "armlab-calibration/1"


@dataclass(frozen=True)
class JointCalibration:
    """One pot: theta = gain * v + offset, valid for v in travel."""

    gain: float
    offset: float
    travel: tuple[float, float]

    def angle(self, volts: float) -> float:
        """Angle (rad) of a wiper voltage."""
        return self.gain * volts + self.offset

    def volts(self, angle: float) -> float:
        """Wiper voltage of an angle (rad)."""
        return (angle - self.offset) / self.gain

    def at_rail(self, volts: float) -> bool:
        """Return True if the reading lies outside the usable travel (or is not finite)."""
        return not (math.isfinite(volts) and self.travel[0] <= volts <= self.travel[1])


@dataclass(frozen=True)
class Calibration:
    """The four joints' calibrations, joint order."""

    joints: tuple[JointCalibration, ...]

    def angles(self, volts: Vector) -> np.ndarray:
        """Angles (rad) of four readings."""
        return np.array([c.angle(float(v)) for c, v in zip(self.joints, volts)])

    def rails(self, volts: Vector) -> list[int]:
        """Return the indices of the joints whose reading is at a rail."""
        return [i for i, (c, v) in enumerate(zip(self.joints, volts)) if c.at_rail(float(v))]

    def to_dict(self) -> dict[str, Any]:
        """YAML-ready mapping."""
        return {"format": FORMAT, "joints": {
            n: {"gain": c.gain, "offset": c.offset, "travel": [c.travel[0], c.travel[1]]}
            for n, c in zip(JOINT_NAMES, self.joints)}}


def _num(path: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
        raise BackendConfigError(f"{path}: must be a finite number, got {v!r}")
    return float(v)


def parse_calibration(data: Any, source: str = "<dict>") -> Calibration:
    """Validate a parsed calibration document."""
    if not isinstance(data, Mapping):
        raise BackendConfigError(f"{source}: must be a mapping, got {type(data).__name__}")
    if data.get("format", FORMAT) != FORMAT:
        raise BackendConfigError(f"{source}: format: expected {FORMAT!r}, got {data.get('format')!r}")
    joints = data.get("joints")
    if not isinstance(joints, Mapping):
        raise BackendConfigError(f"{source}: joints: missing or not a mapping")
    unknown = sorted(set(map(str, joints)) - set(JOINT_NAMES))
    if unknown:
        raise BackendConfigError(
            f"{source}: joints: unknown joint(s) {unknown}, expected {list(JOINT_NAMES)}")
    out = []
    for name in JOINT_NAMES:
        if name not in joints or not isinstance(joints[name], Mapping):
            raise BackendConfigError(f"{source}: joints.{name}: missing")
        node = joints[name]
        p = f"{source}: joints.{name}"
        for key in ("gain", "offset", "travel"):
            if key not in node:
                raise BackendConfigError(f"{p}.{key}: missing")
        gain = _num(f"{p}.gain", node["gain"])
        if gain == 0.0:
            raise BackendConfigError(f"{p}.gain: must be non-zero, got 0")
        tr = node["travel"]
        if not isinstance(tr, (list, tuple)) or len(tr) != 2:
            raise BackendConfigError(f"{p}.travel: must be [v_min, v_max], got {tr!r}")
        lo, hi = _num(f"{p}.travel[0]", tr[0]), _num(f"{p}.travel[1]", tr[1])
        if not lo < hi:
            raise BackendConfigError(f"{p}.travel: v_min must be < v_max, got {tr!r}")
        out.append(JointCalibration(gain, _num(f"{p}.offset", node["offset"]), (lo, hi)))
    return Calibration(tuple(out))


def load_calibration(path: str | Path) -> Calibration:
    """Read and validate a calibration file."""
    p = Path(path)
    data = read_yaml(p, "calibration file")
    return parse_calibration(data, str(p))


def save_calibration(cal: Calibration, path: str | Path) -> None:
    """Write a calibration file (atomically: temp file then rename)."""
    p = Path(path)
    tmp = p.with_name(p.name + ".tmp")
    tmp.write_text("# armlab potentiometer calibration: theta [rad] = gain [rad/V] * v [V] + offset [rad]\n"
                   + yaml.safe_dump(cal.to_dict(), sort_keys=False), encoding="utf-8")
    tmp.replace(p)


@dataclass(frozen=True)
class Fit:
    """Result of fitting one joint: the calibration and the rms residual (rad)."""

    calibration: JointCalibration
    rms: float
    points: int


def fit_joint(volts: Sequence[float], angles: Sequence[float], travel: tuple[float, float] = (0.02, 4.98)
              ) -> Fit:
    """Fit theta = gain v + offset: exact through two points, least squares for more."""
    v = np.asarray(volts, dtype=float)
    a = np.asarray(angles, dtype=float)
    if v.shape != a.shape or v.ndim != 1:
        raise BackendConfigError(f"need equally many volts and angles, got {v.shape} and {a.shape}")
    if len(v) < 2:
        raise BackendConfigError(f"need at least two poses, got {len(v)}")
    if not (np.all(np.isfinite(v)) and np.all(np.isfinite(a))):
        raise BackendConfigError("volts and angles must be finite")
    if np.ptp(v) < 0.05:
        raise BackendConfigError(f"the poses span only {np.ptp(v):.3f} V; move the joint further apart")
    A = np.column_stack([v, np.ones_like(v)])
    (gain, offset), *_ = np.linalg.lstsq(A, a, rcond=None)
    rms = float(np.sqrt(np.mean((A @ np.array([gain, offset]) - a) ** 2)))
    cal = JointCalibration(float(gain), float(offset), (float(travel[0]), float(travel[1])))
    return Fit(cal, rms, len(v))
