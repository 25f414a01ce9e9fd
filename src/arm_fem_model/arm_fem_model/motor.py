"""Motor model of eq. (18)-(19) with Table 1, and the normalised input u.

Eq. (19), per joint, with q the absolute (motor-driven) link angle and T_q the motor-side torque::

    V = (R / (K_m r)) [J_m r² q̈ + (B_m + K_b K_m / R) r² q̇ + T_q]
      = (armature q̈ + damping q̇ + T_q) / gain,      u = clip(100 V / V_s, -100, 100)

J_m of Table 1 is in g cm² (1e-7 kg m², converted in arm_description.params). Table 1 is
inconsistent (docs/DESIGN.md §4): in SI units K_m must equal K_b, the printed K_m is 17.7x (shoulder,
elbow) and 2.24x (slew, wrist) smaller. Both are available (:class:`MotorConstants` records which
one is used, and V_s); saturation of u is reported per joint, never hidden.

Pure Python/numpy, no ROS.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from arm_description.interfaces import U_LIMIT
from arm_description.params import TORQUE_CONSTANT_CHOICES, ArmParams, ParameterError

from .element import FloatArray


@dataclass(frozen=True)
class MotorConstants:
    """The per-joint coefficients of eq. (19) for one choice of K_m and V_s."""

    joint_names: tuple[str, ...]
    torque_constant: str          # 'printed' | 'corrected'
    K_m: tuple[float, ...]        # N m / A, as used
    supply_voltage: float         # V_s, V
    armature: tuple[float, ...]   # J_m r², kg m²
    damping: tuple[float, ...]    # (B_m + K_b K_m / R) r², N m s / rad
    gain: tuple[float, ...]       # (K_m / R) r, N m / V

    @classmethod
    def from_arm(cls, arm: ArmParams, torque_constant: str | None = None,
                 supply_voltage: float | None = None) -> MotorConstants:
        """Constants of ``arm`` with an optional override of the K_m choice and of V_s."""
        if torque_constant is not None:
            if torque_constant not in TORQUE_CONSTANT_CHOICES:
                raise ParameterError(f"torque_constant: must be one of {list(TORQUE_CONSTANT_CHOICES)}, "
                                     f"got {torque_constant!r}")
            arm = arm.with_torque_constant(torque_constant)
        if supply_voltage is not None:
            arm = arm.with_supply_voltage(supply_voltage)
        return cls(
            joint_names=arm.joint_names, torque_constant=arm.torque_constant,
            K_m=tuple(m.K_m for m in arm.motors), supply_voltage=arm.supply_voltage,
            armature=tuple(m.armature for m in arm.motors),
            damping=tuple(m.damping for m in arm.motors),
            gain=tuple(m.gain for m in arm.motors),
        )

    def describe(self) -> dict[str, Any]:
        """Return the constants in use, for logs and output metadata."""
        return {
            "torque_constant": self.torque_constant,
            "K_m": dict(zip(self.joint_names, self.K_m)),
            "supply_voltage": self.supply_voltage,
        }


def voltages(q_d: ArrayLike, q_dd: ArrayLike, torque_q: ArrayLike, motors: MotorConstants) -> FloatArray:
    """Motor voltages V (eq. 19) for motor-angle rates q̇, q̈ and motor-side torques T_q; [..., 4]."""
    qd = np.asarray(q_d, dtype=np.float64)
    qdd = np.asarray(q_dd, dtype=np.float64)
    tq = np.asarray(torque_q, dtype=np.float64)
    arm_ = np.asarray(motors.armature)
    damp = np.asarray(motors.damping)
    gain = np.asarray(motors.gain)
    out: FloatArray = (arm_ * qdd + damp * qd + tq) / gain
    return out


def normalised_input(volts: ArrayLike, motors: MotorConstants) -> tuple[FloatArray, NDArray[np.bool_]]:
    """Return u = clip(100 V / V_s, ±100) and the boolean saturation flags (|100 V / V_s| > 100)."""
    raw = U_LIMIT * np.asarray(volts, dtype=np.float64) / motors.supply_voltage
    sat: NDArray[np.bool_] = np.abs(raw) > U_LIMIT
    u: FloatArray = np.clip(raw, -U_LIMIT, U_LIMIT)
    return u, sat


def voltages_floats(qd: list[float], qdd: list[float], tq: list[float],
                    motors: MotorConstants) -> list[float]:
    """Eq. (19) on plain floats, one sample (the node's hot path)."""
    return [(motors.armature[j] * qdd[j] + motors.damping[j] * qd[j] + tq[j]) / motors.gain[j]
            for j in range(4)]
