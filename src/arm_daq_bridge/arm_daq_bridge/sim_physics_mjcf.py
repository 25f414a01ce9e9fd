"""Simulated arm, physics plant: the MuJoCo model (MJCF) built from the arm description.

Rigid bodies from :mod:`arm_description` (section 6 of the paper: masses, COMs, inertias,
payload point mass at the end effector), Y up, gravity (0, -g, 0). The hinge joints are the DH
angles theta of eq. (1). The motors drive the *absolute* link angles

    q = T theta = [th1, th2, th2+th3, th2+th3+th4]     (docs/DESIGN.md section 2: belts from the base)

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

The rig (:mod:`arm_daq_bridge.rig`): the arm may be a rig's true arm (masses, COMs, inertias,
payload mass and ``payload_offset``, motor constants), with extra ``viscous`` friction on the motor
side and brake lags (``brake_engage``/``brake_release``, resolved to the 1 ms step). A joint with a
finite ``stiffness`` is **compliant**: its motor is a body of its own (a hinge phi_i in link units
carrying J_m r², the motor damping, the friction and the brake, driven by the actuator) coupled to
the absolute link angle q_i = (T theta)_i by a spring-damper with a dead band of ``backlash``:

    L = phi - q,  e = L - clip(L, -b/2, b/2),  f = k e + c L' (while e != 0),

f acts on phi as -f and on theta as T^T f (with backlash, f only pushes: contact). The coupling is
applied explicitly every 1 ms step by the plant (stable: the stiffest pair, the slew, has omega dt
~ 0.2).

:func:`build_mjcf` writes that model from an :class:`~arm_description.params.ArmParams` and a
:class:`PhysicsConfig` (the plant's knobs, or a rig's); :class:`~arm_daq_bridge.sim_physics.PhysicsSim`
steps it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from arm_description.params import ArmParams, Link

from .rig import (
    NOMINAL_COULOMB,
    NOMINAL_DEAD_ZONE,
    NOMINAL_DRIVER_TAU,
    NOMINAL_INPUT_DELAY,
    Rig,
)
from .simcommon import N_JOINTS, PotModel

#: q = T theta (motor-side absolute angles from DH angles).
TRANSMISSION = np.array(
    [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 1.0, 1.0, 0.0], [0.0, 1.0, 1.0, 1.0]]
)

#: the DH joints j entering each absolute angle q_i (the rows of TRANSMISSION; every coefficient is 1)
TRANSMISSION_ROWS: tuple[tuple[int, ...], ...] = tuple(
    tuple(int(j) for j in np.flatnonzero(row)) for row in TRANSMISSION)

#: Mechanical end stops lie this far beyond the soft limits of arm.yaml (deg).
END_STOP_EXTRA_DEG = 8.0


@dataclass(frozen=True)
class PhysicsConfig:
    """Knobs of the physics plant; defaults are the tuned values documented in docs/DAQ.md."""

    physics_dt: float = 0.001
    #: Coulomb friction at the motor side, N m (tendon frictionloss while driving)
    coulomb: tuple[float, ...] = NOMINAL_COULOMB
    #: driver dead zone in u units
    dead_zone: tuple[float, ...] = NOMINAL_DEAD_ZONE
    #: driver output lag (s); tuned to Table 2's dominant time constants
    driver_tau: tuple[float, ...] = NOMINAL_DRIVER_TAU
    #: input delay in whole samples (the shoulder's Table 2 model has u_{k-4})
    input_delay: tuple[int, ...] = NOMINAL_INPUT_DELAY
    #: brake torque while the drive is off, N m; None -> stall torque (K_m/R) r V_s
    hold_torque: tuple[float, ...] | None = None
    solref_friction: tuple[float, float] = (0.002, 1.0)
    #: near-hard friction constraint: the braked arm creeps < 0.001 deg/s under gravity
    solimp_friction: tuple[float, float, float] = (0.9999, 0.99999, 0.001)
    pot: PotModel = field(default_factory=PotModel)
    # --- the rig's transmission (defaults: the nominal, rigid plant) ---
    #: viscous friction of gearbox and belt beyond B_m, N m s/rad at the joint (motor side)
    viscous: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0)
    #: motor-to-link stiffness, N m/rad at the joint; inf = rigid (the motor term sits on a tendon)
    stiffness: tuple[float, ...] = (math.inf,) * 4
    #: damping across that spring, N m s/rad
    coupling_damping: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0)
    #: backlash, total dead band between motor and link, rad (needs a finite stiffness)
    backlash: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0)
    #: s from a zero driver output until the brake holds / from a non-zero one until it lets go
    brake_engage: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0)
    brake_release: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0)
    #: payload point mass this far beyond a4 along the wrist, m
    payload_offset: float = 0.0

    @classmethod
    def from_rig(cls, rig: Rig, physics_dt: float = 0.001) -> PhysicsConfig:
        """Return the plant knobs of a concrete rig (its arm goes to :class:`PhysicsSim` separately)."""
        return cls(physics_dt=physics_dt, coulomb=rig.coulomb, dead_zone=rig.dead_zone,
                   driver_tau=rig.driver_tau, input_delay=rig.input_delay,
                   pot=PotModel(noise_volts=rig.pot_noise_volts, bits=rig.pot_bits),
                   viscous=rig.viscous, stiffness=rig.stiffness, coupling_damping=rig.damping,
                   backlash=rig.backlash, brake_engage=rig.brake_engage, brake_release=rig.brake_release,
                   payload_offset=rig.payload_offset)

    def compliant(self) -> tuple[bool, ...]:
        """Per joint: True when the motor is a body of its own behind a spring (finite stiffness)."""
        return tuple(math.isfinite(k) for k in self.stiffness)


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
        px = arm.a4 + cfg.payload_offset if cfg.payload_offset else arm.a4
        payload = (f'<body name="payload" pos="{px!r} 0 0">'
                   f'{inertial((0, 0, 0), arm.payload_mass, (1e-9, 1e-9, 1e-9))}</body>')
    sr = f'{cfg.solref_friction[0]!r} {cfg.solref_friction[1]!r}'
    si = " ".join(repr(float(x)) for x in cfg.solimp_friction)
    tendons = []
    actuators = []
    rotors = []
    compliant = cfg.compliant()
    for i, name in enumerate(names):
        m = arm.motors[i]
        damping = m.damping + cfg.viscous[i] if cfg.viscous[i] else m.damping
        if compliant[i]:  # the motor is a body of its own (world-fixed, like the rig's base motors)
            rotors.append(
                f'<body name="rotor_{name}"><joint name="m_{name}" type="hinge" axis="0 0 1" '
                f'armature="{m.armature!r}" damping="{damping!r}" frictionloss="{cfg.coulomb[i]!r}" '
                f'solreffriction="{sr}" solimpfriction="{si}"/>'
                f'<inertial pos="0 0 0" mass="1e-6" diaginertia="1e-9 1e-9 1e-9"/></body>')
            target = f'joint="m_{name}"'
        else:
            parts = "".join(f'<joint joint="{names[j]}" coef="{float(TRANSMISSION[i, j])!r}"/>'
                            for j in range(N_JOINTS) if TRANSMISSION[i, j] != 0.0)
            tendons.append(
                f'<fixed name="q_{name}" armature="{m.armature!r}" damping="{damping!r}" '
                f'frictionloss="{cfg.coulomb[i]!r}" solreffriction="{sr}" '
                f'solimpfriction="{si}">{parts}</fixed>')
            target = f'tendon="q_{name}"'
        vs = arm.supply_voltage
        tau = float(cfg.driver_tau[i])
        if tau > 0.0:  # the driver's output lag as MuJoCo actuator dynamics (exact first-order filter)
            actuators.append(f'<general name="motor_{name}" {target} gear="{m.gain!r}" '
                             f'dyntype="filterexact" dynprm="{tau!r}" ctrllimited="true" '
                             f'ctrlrange="{-vs!r} {vs!r}"/>')
        else:
            actuators.append(f'<motor name="motor_{name}" {target} gear="{m.gain!r}" '
                             f'ctrllimited="true" ctrlrange="{-vs!r} {vs!r}"/>')
    rotor_xml = "".join("\n    " + r for r in rotors)
    tendon_xml = f"""
  <tendon>
    {chr(10).join('    ' + t for t in tendons).strip()}
  </tendon>""" if tendons else ""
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
    </body>{rotor_xml}
  </worldbody>{tendon_xml}
  <actuator>
    {chr(10).join('    ' + a for a in actuators).strip()}
  </actuator>
</mujoco>
"""
