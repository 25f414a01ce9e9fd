"""Simulated arm, the paper's measured plant (plant ``table2``): Table 2's models driven by u.

Sayed, Abdelhamid & Shaban (2018), Table 2, with y_k the joint angle in degrees and u_k the
normalized input (section 5); sample time 0.04 s. Inside this module angles are degrees (the
paper's units); the backend interface is in rad (pot volts, like the real rig).

Linear TF models (Table 2, "Linear"):

* slew      y_k = 1.808 y_{k-1} - 0.808 y_{k-2} + 0.0107 u_{k-1}                  R_T^2 0.83
* shoulder  y_k = 0.995 y_{k-1} + 0.0335 u_{k-4}                                    R_T^2 0.64
* elbow     y_k = 1.6042 y_{k-1} - 0.6046 y_{k-2} + 0.0209 u_{k-1}                R_T^2 0.81
* wrist     y_k = 1.7726 y_{k-1} - 0.7735 y_{k-2} + 0.0365 u_{k-1}                R_T^2 0.82

Nonlinear SDP models (Table 2, "Nonlinear"), coded literally in :func:`sdp_step`.

If the DBM engineer's ``arm_dbm_model/config/table2.yaml`` (docs/DESIGN.md section 2 format) is
installed, the linear parts are read from it and checked against the coefficients above.
The plant clamps y at the mechanical end stops (the soft limits of arm.yaml plus 8 deg).

How the models are applied (docs/DAQ.md, "Simulated arm, Table 2 plant"):

* brake: the rig's self-locking gearboxes hold a joint whose drive output is zero. When every
  input that enters a joint's equation this sample is zero (e.g. u_{k-4} for the shoulder), the
  joint holds its angle and its output history is reset to it (at rest), like the physics plant's
  brake. Only shoulder, elbow and wrist need it: their models are not integrators at u = 0.
* deviation form: while driven, Table 2's equations act on the deviation x = y - y_op from the
  angle y_op at which the joint was released (the identification data were deviations about an
  operating level), state-dependent parameters included: x_k = f_Table2(x_{k-1}, ..., u_{k-1}, ...),
  y_k = y_op + x_k. Read as absolute angles the shoulder would relax towards 0 deg while driven.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from arm_description.params import ArmParams
from arm_description.yamlload import safe_yaml

from .backend import BackendConfigError, Vector
from .sim_physics_mjcf import END_STOP_EXTRA_DEG
from .simcommon import N_JOINTS, PotModel, SimBackend, initial_pose


@dataclass(frozen=True)
class LinearTF:
    """y_k = -a1 y_{k-1} - ... - an y_{k-n} + b1 u_{k-d} + ... + bm u_{k-d-m+1} (docs/DESIGN.md section 2)."""

    a: tuple[float, ...]
    b: tuple[float, ...]
    delay: int


#: Table 2, linear models, in the docs/DESIGN.md sign convention (a as in A(z) = 1 + a1 z^-1 + ...).
TABLE2_LINEAR: dict[str, LinearTF] = {
    "slew": LinearTF(a=(-1.808, 0.808), b=(0.0107,), delay=1),
    "shoulder": LinearTF(a=(-0.995,), b=(0.0335,), delay=4),
    "elbow": LinearTF(a=(-1.6042, 0.6046), b=(0.0209,), delay=1),
    "wrist": LinearTF(a=(-1.7726, 0.7735), b=(0.0365,), delay=1),
}

HISTORY = 6  # samples of y and u kept (shoulder needs u_{k-4})

#: Input taps of the SDP models (index i into the history u[i] = u_{k-1-i}): the drive output.
SDP_INPUT_TAPS: dict[str, tuple[int, ...]] = {"slew": (0,), "shoulder": (3,), "elbow": (1,), "wrist": (0,)}


def linear_input_taps(tf: LinearTF) -> tuple[int, ...]:
    """History indices of the inputs u_{k-d}, ..., u_{k-d-m+1} that enter ``tf``."""
    return tuple(range(tf.delay - 1, tf.delay - 1 + len(tf.b)))


def linear_step(tf: LinearTF, y: Sequence[float], u: Sequence[float]) -> float:
    """Next y from histories ``y[i] = y_{k-1-i}`` and ``u[i] = u_{k-1-i}`` (degrees, normalized)."""
    out = -sum(a * y[i] for i, a in enumerate(tf.a))
    out += sum(b * u[tf.delay - 1 + j] for j, b in enumerate(tf.b))
    return float(out)


def sdp_step(joint: str, y: Sequence[float], u: Sequence[float]) -> float:
    """Next y of Table 2's nonlinear SDP model; histories as in :func:`linear_step`."""
    y1, y2 = y[0], y[1]
    if joint == "slew":
        u1 = u[0]
        return (-(2.9e-7 * u1**2 - 1.81) * y1 - (1.9e-6 * u1 + 0.81) * y2
                + (-5.18e-7 * u1**2 + 0.0152) * u1)
    if joint == "shoulder":
        return -(3.653e-4 * y1 - 0.97) * y1 + 0.0386 * u[3]
    if joint == "elbow":
        u2 = u[1]
        return (-(2.0366e-5 * u2 - 1.72) * y1 - (-9.08e-7 * y1**2 + 0.73) * y2
                + (1.88e-7 * u2**2 + 0.0144) * u2)
    if joint == "wrist":
        u1 = u[0]
        return (-(1.779e-6 * u1**2 - 1.775) * y1 + (1.717e-6 * u1**2 - 0.7776) * y2
                + (7.163e-5 * u1 + 0.0485) * u1)
    raise BackendConfigError(f"unknown joint {joint!r}")


def load_linear_file(path: str) -> dict[str, LinearTF]:
    """Read the linear parts of a DBM model file (docs/DESIGN.md section 2 format)."""
    import yaml

    try:
        with open(path, encoding="utf-8") as fh:
            data = safe_yaml(fh.read())
    except (OSError, yaml.YAMLError) as exc:
        raise BackendConfigError(f"table2 model file {path}: {exc}") from None
    out: dict[str, LinearTF] = {}
    try:
        for name in TABLE2_LINEAR:
            lin = data["joints"][name]["linear"]
            n, m, d = (int(v) for v in lin["structure"])
            a = tuple(float(v) for v in lin["a"])
            b = tuple(float(v) for v in lin["b"])
            if len(a) != n or len(b) != m or d < 1:
                raise BackendConfigError(f"{path}: joints.{name}.linear: structure {lin['structure']} "
                                         f"disagrees with a/b lengths")
            out[name] = LinearTF(a=a, b=b, delay=d)
    except (KeyError, TypeError, ValueError) as exc:
        raise BackendConfigError(f"{path}: bad linear model entry: {exc!r}") from None
    return out


def find_table2_file() -> str | None:
    """Path of the shipped ``arm_dbm_model/config/table2.yaml`` if installed, else None."""
    try:
        from importlib import resources

        p = resources.files("arm_dbm_model") / "config" / "table2.yaml"
        return str(p) if p.is_file() else None
    except (ModuleNotFoundError, TypeError, FileNotFoundError):
        return None


class Table2Sim(SimBackend):
    """The ``sim`` backend with plant ``table2``: the paper's identified models."""

    name = "sim/table2"

    def __init__(self, arm: ArmParams, initial_theta: Vector, seed: int = 0,
                 model: str = "sdp", pot: PotModel | None = None,
                 linear: dict[str, LinearTF] | None = None) -> None:
        """``model`` is ``sdp`` (Table 2 nonlinear, default) or ``linear``."""
        super().__init__(arm.sample_time, pot or PotModel(), seed)
        if model not in ("sdp", "linear"):
            raise BackendConfigError(f"table2_model: must be 'sdp' or 'linear', got {model!r}")
        if abs(arm.sample_time - 0.04) > 1e-12:
            raise BackendConfigError(
                f"sample_time: Table 2's models are identified at 0.04 s, got {arm.sample_time}")
        self.model = model
        self.names = arm.joint_names
        self.linear = linear or TABLE2_LINEAR
        extra = END_STOP_EXTRA_DEG
        self.lo = np.array([math.degrees(lim.lower) - extra for lim in arm.limits])
        self.hi = np.array([math.degrees(lim.upper) + extra for lim in arm.limits])
        self.theta0 = initial_pose(initial_theta)
        self.reset_state()

    def reset_state(self) -> None:
        """Back to the initial pose at rest."""
        y0 = np.degrees(self.theta0)
        self.y = np.tile(y0[:, None], (1, HISTORY))  # y[j, i] = y_{k-i}
        self.u = np.zeros((N_JOINTS, HISTORY))  # u[j, i] = u_{k-1-i}
        self.op = y0.copy()  # operating point: the angle at which each joint was released
        self.rng = np.random.default_rng(self.seed)
        self.k = 0

    def theta(self) -> np.ndarray:
        """Return the current angles (rad)."""
        return np.asarray(np.radians(self.y[:, 0]), dtype=float)

    def _step(self, u: np.ndarray) -> None:
        self.u = np.roll(self.u, 1, axis=1)
        self.u[:, 0] = u
        new = np.zeros(N_JOINTS)
        held = np.zeros(N_JOINTS, dtype=bool)
        for j, name in enumerate(self.names):
            if not np.any(self.u[j, list(self.input_taps(name))]):
                held[j] = True  # drive output zero: the self-locking gearbox holds the joint
                new[j] = self.y[j, 0]
                continue
            x = self.y[j] - self.op[j]  # deviation from the operating point where it was released
            if self.model == "sdp":
                new[j] = self.op[j] + sdp_step(name, x, self.u[j])
            else:
                new[j] = self.op[j] + linear_step(self.linear[name], x, self.u[j])
        self.y = np.roll(self.y, 1, axis=1)
        for j in range(N_JOINTS):
            if held[j]:
                self.y[j, :] = new[j]  # at rest at the held angle
                self.op[j] = new[j]
            elif not math.isfinite(new[j]) or new[j] < self.lo[j] or new[j] > self.hi[j]:
                stop = self.lo[j] if (not math.isfinite(new[j]) or new[j] < self.lo[j]) else self.hi[j]
                self.y[j, :] = stop  # at the end stop, at rest
                self.op[j] = stop
            else:
                self.y[j, 0] = new[j]

    def input_taps(self, joint: str) -> tuple[int, ...]:
        """History indices (``u[i] = u_{k-1-i}``) of the inputs that enter ``joint``'s equation."""
        if self.model == "sdp":
            return SDP_INPUT_TAPS[joint]
        return linear_input_taps(self.linear[joint])

    def neutral(self) -> None:
        """Set u = 0 now: inputs still queued in the delays are dropped, so every joint holds."""
        self.last_u = np.zeros(N_JOINTS)
        self.u = np.zeros((N_JOINTS, HISTORY))
