"""Reference sample -> (T_q, V, u, saturated): the FEM feedforward shared by the node and fem_offline.

:class:`FemFeedforward` holds the FE model (:mod:`.dynamics`) and the motor constants
(:mod:`.motor`) of one configuration (arm file, payload, K_m choice, V_s). ``sample`` computes one
reference sample on plain floats (the node calls it for every /arm/reference message);
``batch`` computes a whole trajectory vectorised (fem_offline). Both return the same numbers
(tested). The chain is eq. (13)-(14) for τ, T_q = [τ1, τ2-τ3, τ3-τ4, τ4] (docs/DESIGN.md §2),
q̇ = [θ̇1, θ̇2, θ̇2+θ̇3, θ̇2+θ̇3+θ̇4] (and q̈ alike), eq. (19) for V and u = clip(100 V/V_s, ±100).

No ROS here.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from arm_description.interfaces import U_LIMIT
from arm_description.kinematics import motor_angles, motor_torques
from arm_description.messages import MessageError
from arm_description.params import ArmParams, load_arm

from . import dynamics, motor
from .element import FloatArray

NDArrayBool = NDArray[np.bool_]


#: A reference sample cannot be used; the message says why (NaN, wrong size, ...): the shared
#: message error of :mod:`arm_description.messages` (one error type for every message).
ReferenceError = MessageError


class FeedforwardSample(NamedTuple):
    """Outputs for one reference sample (joint order slew, shoulder, elbow, wrist)."""

    tau: tuple[float, ...]         # DH-conjugate joint torques, N m
    torque_q: tuple[float, ...]    # motor-side torques T_q, N m
    voltage: tuple[float, ...]     # eq. (19), V
    u: tuple[float, ...]           # normalised input, clipped to ±100
    saturated: tuple[bool, ...]    # |100 V / V_s| > 100


@dataclass(frozen=True)
class FeedforwardBatch:
    """Outputs for N samples, arrays [N, 4]."""

    tau: FloatArray
    torque_q: FloatArray
    voltage: FloatArray
    u: FloatArray
    saturated: NDArrayBool

    def saturation_report(self, joint_names: Sequence[str]) -> dict[str, int]:
        """Return the number of saturated samples per joint."""
        return {name: int(n) for name, n in zip(joint_names, self.saturated.sum(axis=0))}


class FemFeedforward:
    """The FEM feedforward of one configuration (see the module docstring)."""

    def __init__(self, arm: ArmParams | None = None, *, payload_mass: float | None = None,
                 supply_voltage: float | None = None, torque_constant: str | None = None,
                 include_H: bool = False) -> None:
        """Configure from ``arm`` (default: the shipped arm file) with optional overrides."""
        arm = load_arm() if arm is None else arm
        if payload_mass is not None:
            arm = arm.with_payload(payload_mass)
        self.motors = motor.MotorConstants.from_arm(arm, torque_constant, supply_voltage)
        self.arm = arm.with_torque_constant(self.motors.torque_constant).with_supply_voltage(
            self.motors.supply_voltage)
        self.model = dynamics.FemModel.from_arm(self.arm)
        self.include_H = include_H
        self.joint_names = self.arm.joint_names

    def describe(self) -> dict[str, Any]:
        """Which constants are in use (K_m choice and values, V_s, payload, arm file)."""
        out = self.motors.describe()
        out["payload_mass"] = self.arm.payload_mass
        out["arm_file"] = self.arm.source
        out["include_H"] = self.include_H
        return out

    def describe_text(self) -> str:
        """One-line summary of :meth:`describe`."""
        km = ", ".join(f"{k}={v:g}" for k, v in self.motors.describe()["K_m"].items())
        return (f"K_m={self.motors.torque_constant} ({km} N m/A), V_s={self.motors.supply_voltage:g} V, "
                f"payload={self.arm.payload_mass:g} kg, arm file {self.arm.source}")

    def sample(self, theta: Sequence[float], theta_d: Sequence[float],
               theta_dd: Sequence[float]) -> FeedforwardSample:
        """Compute the outputs for one reference sample: 4 positions, rates, accelerations (rad).

        Raises :class:`ReferenceError` for a wrong length or a non-finite value.
        """
        th, w, al = list(theta), list(theta_d), list(theta_dd)
        if len(th) != 4 or len(w) != 4 or len(al) != 4 or not math.isfinite(sum(th) + sum(w) + sum(al)):
            self._explain(th, w, al)
        t1, t2, t3, t4 = dynamics.inverse_dynamics_floats(th, w, al, self.model, self.include_H)
        tq = (t1, t2 - t3, t3 - t4, t4)
        qd = (w[0], w[1], w[1] + w[2], w[1] + w[2] + w[3])
        qdd = (al[0], al[1], al[1] + al[2], al[1] + al[2] + al[3])
        m = self.motors
        a, d, g = m.armature, m.damping, m.gain
        volts = ((a[0] * qdd[0] + d[0] * qd[0] + tq[0]) / g[0], (a[1] * qdd[1] + d[1] * qd[1] + tq[1]) / g[1],
                 (a[2] * qdd[2] + d[2] * qd[2] + tq[2]) / g[2], (a[3] * qdd[3] + d[3] * qd[3] + tq[3]) / g[3])
        k = U_LIMIT / m.supply_voltage
        raw = (k * volts[0], k * volts[1], k * volts[2], k * volts[3])
        u = tuple(U_LIMIT if x > U_LIMIT else (-U_LIMIT if x < -U_LIMIT else x) for x in raw)
        sat = (abs(raw[0]) > U_LIMIT, abs(raw[1]) > U_LIMIT, abs(raw[2]) > U_LIMIT, abs(raw[3]) > U_LIMIT)
        return FeedforwardSample((t1, t2, t3, t4), tq, volts, u, sat)

    def _explain(self, th: list[float], w: list[float], al: list[float]) -> None:
        """Raise the precise :class:`ReferenceError` for a sample that failed the quick check."""
        for name, vals in (("positions", th), ("velocities", w), ("accelerations", al)):
            if len(vals) != 4:
                raise ReferenceError(f"{name}: expected 4 values (one per joint), got {len(vals)}")
            for j, x in enumerate(vals):
                if not math.isfinite(x):
                    raise ReferenceError(f"{name}[{self.joint_names[j]}]: must be finite, got {x!r}")
        raise ReferenceError(f"values too large (their sum overflows): positions {th}, velocities {w}, "
                             f"accelerations {al}")

    def batch(self, theta: ArrayLike, theta_d: ArrayLike, theta_dd: ArrayLike) -> FeedforwardBatch:
        """N samples ([N, 4] each) -> outputs, vectorised."""
        th = np.atleast_2d(np.asarray(theta, dtype=np.float64))
        w = np.atleast_2d(np.asarray(theta_d, dtype=np.float64))
        al = np.atleast_2d(np.asarray(theta_dd, dtype=np.float64))
        for name, arr in (("positions", th), ("velocities", w), ("accelerations", al)):
            if arr.ndim != 2 or arr.shape[1] != 4:
                raise ReferenceError(f"{name}: expected shape [N, 4], got {arr.shape}")
            if not np.all(np.isfinite(arr)):
                k, j = (int(x) for x in np.argwhere(~np.isfinite(arr))[0])
                raise ReferenceError(f"{name}[{k}, {self.joint_names[j]}]: must be finite, got {arr[k, j]!r}")
        if not th.shape == w.shape == al.shape:
            raise ReferenceError(f"positions, velocities, accelerations: shapes differ: {th.shape}, "
                                 f"{w.shape}, {al.shape}")
        tau = dynamics.inverse_dynamics_batch(th, w, al, self.model, include_H=self.include_H)
        tq = motor_torques(tau)
        volts = motor.voltages(motor_angles(w), motor_angles(al), tq, self.motors)
        u, sat = motor.normalised_input(volts, self.motors)
        return FeedforwardBatch(tau=tau, torque_q=tq, voltage=volts, u=u, saturated=sat)
