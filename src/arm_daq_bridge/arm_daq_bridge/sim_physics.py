"""Simulated arm, physics plant: a MuJoCo model built from the arm description.

Rigid bodies from :mod:`arm_description` (section 6 of the paper: masses, COMs, inertias,
payload point mass at the end effector), Y up, gravity (0, -g, 0). The hinge joints are the DH
angles theta of eq. (1). The motors drive the *absolute* link angles

    q = T theta = [th1, th2, th2+th3, th2+th3+th4]     (DESIGN.md section 2: belts from the base)

so every motor-side term is put on q, through four MuJoCo fixed tendons ``q_i = sum_j T_ij th_j``:

* tendon armature J_m r^2 (the q'' coefficient of eq. 19) -> M += T^T diag(J_m r^2) T,
* tendon damping (B_m + K_b K_m / R) r^2 (the q' coefficient of eq. 19) -> f = -T^T diag(b) T th',
* a motor actuator on each tendon with gear (K_m / R) r whose ctrl is the armature voltage
  V = u / 100 V_s (eq. 18-19 solved for the torque),
* tendon frictionloss: Coulomb friction of the gearbox (tight ``solreffriction`` so it does
  not creep) and the holding brake (below).

Gravity holding at u = 0: the rig's high-ratio gearboxes hold the arm when the drive is off.
This is modelled as a brake: while the driver output is zero (|u| inside the dead zone) the
tendon frictionloss is raised to ``hold_torque`` (default: the motor's stall torque
(K_m/R) r V_s, larger than any gravity torque of the arm); while driving, only the Coulomb
friction acts and gravity loads the motor fully (as the FE model of the paper assumes).

Driver non-idealities (:class:`~arm_daq_bridge.simcommon.DriverModel`): input delay, dead
zone, saturation; the driver's output lag is the actuator's ``filterexact`` dynamics (so one
``mj_step(model, data, 40)`` call advances a whole sample); pots
(:class:`~arm_daq_bridge.simcommon.PotModel`): noise and
12-bit quantisation. Physics steps of 1 ms inside each 40 ms sample. All seeded.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import mujoco
import numpy as np

from arm_description.params import ArmParams, Link

from .backend import BackendConfigError, Vector
from .simcommon import N_JOINTS, DriverModel, PotModel, SimBackend, initial_pose

#: q = T theta (motor-side absolute angles from DH angles).
TRANSMISSION = np.array(
    [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 1.0, 1.0, 0.0], [0.0, 1.0, 1.0, 1.0]]
)

#: Mechanical end stops lie this far beyond the soft limits of arm.yaml (deg).
END_STOP_EXTRA_DEG = 8.0


@dataclass(frozen=True)
class PhysicsConfig:
    """Knobs of the physics plant; defaults are the tuned values documented in docs/DAQ.md."""

    physics_dt: float = 0.001
    #: Coulomb friction at the motor side, N m (tendon frictionloss while driving)
    coulomb: tuple[float, ...] = (0.2, 0.3, 0.02, 0.02)
    #: driver dead zone in u units
    dead_zone: tuple[float, ...] = (1.0, 1.0, 0.3, 0.5)
    #: driver output lag (s); tuned to Table 2's dominant time constants
    driver_tau: tuple[float, ...] = (0.15, 0.0, 0.0, 0.05)
    #: input delay in whole samples (the shoulder's Table 2 model has u_{k-4})
    input_delay: tuple[int, ...] = (0, 2, 0, 0)
    #: brake torque while the drive is off, N m; None -> stall torque (K_m/R) r V_s
    hold_torque: tuple[float, ...] | None = None
    solref_friction: tuple[float, float] = (0.002, 1.0)
    #: near-hard friction constraint: the braked arm creeps < 0.001 deg/s under gravity
    solimp_friction: tuple[float, float, float] = (0.9999, 0.99999, 0.001)
    pot: PotModel = field(default_factory=PotModel)


def build_mjcf(arm: ArmParams, cfg: PhysicsConfig | None = None) -> str:
    """Return the MJCF text of the arm with motor tendons and actuators."""
    cfg = cfg or PhysicsConfig()
    slew, shoulder, elbow, wrist = arm.links
    names = arm.joint_names
    lim = arm.limits
    extra = math.radians(END_STOP_EXTRA_DEG)

    def rng(j: int) -> str:
        return f'range="{lim[j].lower - extra!r} {lim[j].upper + extra!r}" limited="true"'

    def inertial(pos: tuple[float, float, float], mass: float, i: tuple[float, float, float]) -> str:
        return (f'<inertial pos="{pos[0]!r} {pos[1]!r} {pos[2]!r}" mass="{mass!r}" '
                f'diaginertia="{i[0]!r} {i[1]!r} {i[2]!r}"/>')

    def link_in(lk: Link) -> str:
        return inertial((lk.com, 0.0, 0.0), lk.mass, (lk.inertia.x, lk.inertia.y, lk.inertia.z))

    payload = ""
    if arm.payload_mass > 0:
        payload = (f'<body name="payload" pos="{arm.a4!r} 0 0">'
                   f'{inertial((0, 0, 0), arm.payload_mass, (1e-9, 1e-9, 1e-9))}</body>')
    sr = f'{cfg.solref_friction[0]!r} {cfg.solref_friction[1]!r}'
    si = " ".join(repr(float(x)) for x in cfg.solimp_friction)
    tendons = []
    actuators = []
    for i, name in enumerate(names):
        m = arm.motors[i]
        parts = "".join(f'<joint joint="{names[j]}" coef="{float(TRANSMISSION[i, j])!r}"/>'
                        for j in range(N_JOINTS) if TRANSMISSION[i, j] != 0.0)
        tendons.append(
            f'<fixed name="q_{name}" armature="{m.armature!r}" damping="{m.damping!r}" '
            f'frictionloss="{cfg.coulomb[i]!r}" solreffriction="{sr}" solimpfriction="{si}">{parts}</fixed>')
        vs = arm.supply_voltage
        tau = float(cfg.driver_tau[i])
        if tau > 0.0:  # the driver's output lag as MuJoCo actuator dynamics (exact first-order filter)
            actuators.append(f'<general name="motor_{name}" tendon="q_{name}" gear="{m.gain!r}" '
                             f'dyntype="filterexact" dynprm="{tau!r}" ctrllimited="true" '
                             f'ctrlrange="{-vs!r} {vs!r}"/>')
        else:
            actuators.append(f'<motor name="motor_{name}" tendon="q_{name}" gear="{m.gain!r}" '
                             f'ctrllimited="true" ctrlrange="{-vs!r} {vs!r}"/>')
    return f"""<mujoco model="armlab_arm">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{cfg.physics_dt!r}" gravity="0 {-arm.gravity!r} 0" integrator="implicitfast"/>
  <worldbody>
    <body name="slew_link">
      <joint name="{names[0]}" type="hinge" axis="0 1 0" {rng(0)}/>
      {inertial((0.0, arm.slew_com_height, 0.0), slew.mass, (slew.inertia.x, slew.inertia.y, slew.inertia.z))}
      <body name="shoulder_link" pos="0 {arm.d!r} 0">
        <joint name="{names[1]}" type="hinge" axis="0 0 1" {rng(1)}/>
        {link_in(shoulder)}
        <body name="elbow_link" pos="{arm.a2!r} 0 0">
          <joint name="{names[2]}" type="hinge" axis="0 0 1" {rng(2)}/>
          {link_in(elbow)}
          <body name="wrist_link" pos="{arm.a3!r} 0 0">
            <joint name="{names[3]}" type="hinge" axis="0 0 1" {rng(3)}/>
            {link_in(wrist)}
            {payload}
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <tendon>
    {chr(10).join('    ' + t for t in tendons).strip()}
  </tendon>
  <actuator>
    {chr(10).join('    ' + a for a in actuators).strip()}
  </actuator>
</mujoco>
"""


class PhysicsSim(SimBackend):
    """The ``sim`` backend with plant ``physics``: MuJoCo arm + driver + pots."""

    name = "sim/physics"

    def __init__(self, arm: ArmParams, initial_theta: Vector, seed: int = 0,
                 cfg: PhysicsConfig | None = None) -> None:
        """Build the model; ``initial_theta`` are DH angles in rad."""
        self.cfg = cfg or PhysicsConfig()
        super().__init__(arm.sample_time, self.cfg.pot, seed)
        for key in ("coulomb", "dead_zone", "driver_tau", "input_delay"):
            vals = getattr(self.cfg, key)
            if len(vals) != N_JOINTS:
                raise BackendConfigError(f"{key}: need {N_JOINTS} values, got {list(vals)}")
        if any(c < 0 or not math.isfinite(c) for c in self.cfg.coulomb):
            raise BackendConfigError(f"coulomb: must be finite and >= 0, got {list(self.cfg.coulomb)}")
        n_sub = self.sample_time / self.cfg.physics_dt
        if not (self.cfg.physics_dt > 0 and abs(n_sub - round(n_sub)) < 1e-9 and round(n_sub) >= 1):
            raise BackendConfigError(
                f"physics_dt: must divide the sample time {self.sample_time} s, got {self.cfg.physics_dt}")
        self.n_sub = round(n_sub)
        self.arm = arm
        self.xml = build_mjcf(arm, self.cfg)
        self.model = mujoco.MjModel.from_xml_string(self.xml)
        self.data = mujoco.MjData(self.model)
        if any(t < 0 or not math.isfinite(t) for t in self.cfg.driver_tau):
            raise BackendConfigError(f"driver_tau: must be finite and >= 0, got {list(self.cfg.driver_tau)}")
        # delay, dead zone and saturation here; the output lag is the actuators' filter dynamics
        self.driver = DriverModel(arm.supply_voltage, self.cfg.dead_zone, self.cfg.input_delay)
        stall = [m.gain * arm.supply_voltage for m in arm.motors]
        self.hold = np.asarray(self.cfg.hold_torque if self.cfg.hold_torque is not None else stall, float)
        self.coulomb = np.asarray(self.cfg.coulomb, float)
        self.theta0 = initial_pose(initial_theta)
        self.reset_state()

    def reset_state(self) -> None:
        """Back to the initial pose, at rest, time 0, seed re-applied."""
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:] = self.theta0
        mujoco.mj_forward(self.model, self.data)
        self.driver.reset()
        self.rng = np.random.default_rng(self.seed)
        self.k = 0
        self._brake(np.zeros(N_JOINTS))

    def _brake(self, target_volts: np.ndarray) -> None:
        engaged = target_volts == 0.0
        self.model.tendon_frictionloss[:] = np.where(engaged, self.hold, self.coulomb)

    def theta(self) -> np.ndarray:
        """Return the true DH angles (rad)."""
        return np.array(self.data.qpos, dtype=float)

    def theta_dot(self) -> np.ndarray:
        """Return the true DH angle rates (rad/s)."""
        return np.array(self.data.qvel, dtype=float)

    def _step(self, u: np.ndarray) -> None:
        target = self.driver.push(u)
        self._brake(target)
        self.data.ctrl[:] = target
        mujoco.mj_step(self.model, self.data, self.n_sub)

    def neutral(self) -> None:
        """Driver input zero now (its output filter decays); the brake engages."""
        self.driver.stop()
        self.data.ctrl[:] = 0.0
        self._brake(np.zeros(N_JOINTS))
