"""Step-response comparison of a simulated plant with Table 2's linear models (no ROS).

One procedure is applied to both plants, sampled at 25 Hz like the rig:

* the tested joint j steps to +U (and, separately, -U) from rest; the other joints hold
  (u = 0) in the "arm up" pose theta = (0, 90, 0, 0) deg, where gravity is symmetric;
* each run starts at ``mid -+ travel/2`` so the +U and -U runs mirror each other about ``mid``
  (gravity and Table 2's non-integrating shoulder pole then cancel in the average);
* steady speed per unit input K = (v(+U) - v(-U)) / (2 U), v = mean slope over
  [0.8 s, 1.2 s] after the step (deg/s per unit u);
* dominant lag T63 = time after the step at which the sampled speed first reaches 63 % of
  its steady value (speed of the interval (k-1, k] placed at (k - 1/2) T, linear interpolation).
  It contains any dead time: the shoulder's Table 2 model has a 4-sample delay and no lag.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from arm_description.params import ArmParams

from .sim_table2 import Table2Sim
from .simcommon import PotModel, SimBackend

HOLD_POSE_DEG = (0.0, 90.0, 0.0, 0.0)
WINDOW = (0.8, 1.2)


@dataclass(frozen=True)
class StepMetrics:
    """Steady speed per unit input (deg/s/u) and 63 % rise time (s) of one joint."""

    gain: float
    t63: float


def _run(make: Callable[[np.ndarray], SimBackend], joint: int, u_step: float, start_deg: float,
         n: int) -> np.ndarray:
    theta0 = np.radians(HOLD_POSE_DEG)
    theta0[joint] = math.radians(start_deg)
    plant = make(theta0)
    plant.open()
    u = np.zeros(4)
    u[joint] = u_step
    ys = [math.degrees(float(plant.theta()[joint]))]
    for _ in range(n):
        plant.write(u)
        ys.append(math.degrees(float(plant.theta()[joint])))
    return np.asarray(ys)


def _t63(v: np.ndarray, steady: float, dt: float) -> float:
    target = 0.63 * steady
    for k in range(len(v)):
        if (v[k] - target) * math.copysign(1.0, steady) >= 0:
            t_k = (k + 0.5) * dt
            if k == 0:
                return t_k
            v0, v1 = v[k - 1], v[k]
            frac = (target - v0) / (v1 - v0) if v1 != v0 else 1.0
            return (k - 0.5) * dt + frac * dt
    return math.inf


def step_metrics(make: Callable[[np.ndarray], SimBackend], joint: int, u_step: float, travel: float,
                 dt: float = 0.04) -> StepMetrics:
    """Measure K and T63 of ``joint`` on the plant built by ``make(theta0)``."""
    n = round(WINDOW[1] / dt)
    mid = HOLD_POSE_DEG[joint]
    up = _run(make, joint, u_step, mid - travel / 2, n)
    down = _run(make, joint, -u_step, mid + travel / 2, n)
    i0, i1 = round(WINDOW[0] / dt), n
    v_up = (up[i1] - up[i0]) / ((i1 - i0) * dt)
    v_down = (down[i1] - down[i0]) / ((i1 - i0) * dt)
    gain = (v_up - v_down) / (2 * u_step)
    vel = (np.diff(up) - np.diff(down)) / (2 * dt)  # symmetric part of the speed
    return StepMetrics(gain=gain, t63=_t63(vel, vel[i0:i1].mean(), dt))


def table2_maker(arm: ArmParams) -> Callable[[np.ndarray], SimBackend]:
    """Plant factory for Table 2's linear models, noise-free."""
    pot = PotModel(noise_volts=0.0, bits=0)
    return lambda th: Table2Sim(arm, th, model="linear", pot=pot)


def expected_travel(arm: ArmParams, joint: int, u_step: float) -> float:
    """Distance (deg) Table 2's linear model covers in the test; sets the mirrored start angles."""
    m = step_metrics(table2_maker(arm), joint, u_step, travel=0.0)
    return abs(m.gain * u_step) * WINDOW[1]


def compare(arm: ArmParams, make: Callable[[np.ndarray], SimBackend], u_step: float = 30.0
            ) -> dict[str, tuple[StepMetrics, StepMetrics]]:
    """Per joint: (simulated metrics, Table 2 metrics)."""
    out = {}
    for j, name in enumerate(arm.joint_names):
        travel = expected_travel(arm, j, u_step)
        ref = step_metrics(table2_maker(arm), j, u_step, travel)
        out[name] = (step_metrics(make, j, u_step, travel), ref)
    return out
