"""Simulated arm, physics plant: a MuJoCo model built from the arm description.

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
applied explicitly every 1 ms step (stable: the stiffest pair, the slew, has omega dt ~ 0.2). The
start state is the static equilibrium (the links at ``initial_theta``, each spring holding its
share of gravity, the brakes on). With every stiffness infinite, no viscous friction, no lag and no
offset (the nominal rig) the MJCF and the stepping are exactly the tendon model above.

Speed (``PhysicsSim(stepping=...)``): the per-step Python loop (``reference``) costs about three
times the nominal plant. By default the brake switches of a sample are scheduled ahead (the
driver output is constant over a sample) and the steps between them run in one compiled loop
(:mod:`arm_daq_bridge.sim_physics_kernel`: the coupling, then MuJoCo's C ``mj_step``), with the
same results to round-off (tests pin every stepping to ``reference``). Only plants that need
whole 1 ms steps load numba.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import mujoco
import numpy as np

from arm_description.params import ArmParams, Link

from .backend import BackendConfigError, Vector
from .rig import (
    NOMINAL_COULOMB,
    NOMINAL_DEAD_ZONE,
    NOMINAL_DRIVER_TAU,
    NOMINAL_INPUT_DELAY,
    Rig,
)
from .simcommon import N_JOINTS, DriverModel, PotModel, SimBackend, initial_pose

#: q = T theta (motor-side absolute angles from DH angles).
TRANSMISSION = np.array(
    [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 1.0, 1.0, 0.0], [0.0, 1.0, 1.0, 1.0]]
)

#: the DH joints j entering each absolute angle q_i (the rows of TRANSMISSION; every coefficient is 1)
TRANSMISSION_ROWS: tuple[tuple[int, ...], ...] = tuple(
    tuple(int(j) for j in np.flatnonzero(row)) for row in TRANSMISSION)

#: Mechanical end stops lie this far beyond the soft limits of arm.yaml (deg).
END_STOP_EXTRA_DEG = 8.0


#: the ways of running the 1 ms steps of a compliant or lagged rig (see :class:`PhysicsSim`)
STEPPINGS = ("auto", "native", "kernel", "python", "reference")


def _check_stepping(stepping: str) -> str:
    if stepping not in STEPPINGS:
        raise BackendConfigError(f"stepping: must be one of {list(STEPPINGS)}, got {stepping!r}")
    return stepping


def resolve_stepping(stepping: str) -> str:
    """Return the concrete stepping for ``stepping`` (``auto``: the fastest one available).

    Imports :mod:`arm_daq_bridge.sim_physics_kernel` (and numba): only plants that need whole
    1 ms steps call this, so the nominal plant's processes do not load numba.
    """
    _check_stepping(stepping)
    from . import sim_physics_kernel

    if stepping == "auto":
        if sim_physics_kernel.native_step():
            return "native"
        return "kernel" if sim_physics_kernel.available() else "python"
    if stepping == "native" and not sim_physics_kernel.native_step():
        raise BackendConfigError("stepping: 'native' needs numba and MuJoCo's C library, not found here")
    if stepping == "kernel" and not sim_physics_kernel.available():
        raise BackendConfigError("stepping: 'kernel' needs numba, which cannot be imported here")
    return stepping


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


class PhysicsSim(SimBackend):
    """The ``sim`` backend with plant ``physics``: MuJoCo arm + driver + pots."""

    name = "sim/physics"

    def __init__(self, arm: ArmParams, initial_theta: Vector, seed: int = 0,
                 cfg: PhysicsConfig | None = None, rig: Rig | None = None, stepping: str = "auto") -> None:
        """Build the model; ``initial_theta`` are DH angles in rad; ``rig`` is recorded (describe).

        ``stepping``: how a compliant or lagged rig runs its 1 ms steps (:data:`STEPPINGS`; every
        one gives the same trajectories to round-off): ``reference`` is the plain per-step Python
        loop (:meth:`_step_reference`, the executable specification); the others schedule the
        brake switches of a sample ahead (:meth:`_brake_schedule`) and compute the coupling in
        Python (``python``), compiled with MuJoCo stepped from Python (``kernel``), or compiled
        with MuJoCo stepped from the compiled loop (``native``); ``auto`` is the fastest available.
        """
        self.cfg = cfg or PhysicsConfig()
        self.rig = rig
        requested = _check_stepping(stepping)
        super().__init__(arm.sample_time, self.cfg.pot, seed)
        for key in ("coulomb", "dead_zone", "driver_tau", "input_delay", "viscous", "stiffness",
                    "coupling_damping", "backlash", "brake_engage", "brake_release"):
            vals = getattr(self.cfg, key)
            if len(vals) != N_JOINTS:
                raise BackendConfigError(f"{key}: need {N_JOINTS} values, got {list(vals)}")
        if any(c < 0 or not math.isfinite(c) for c in self.cfg.coulomb):
            raise BackendConfigError(f"coulomb: must be finite and >= 0, got {list(self.cfg.coulomb)}")
        for key in ("viscous", "coupling_damping", "backlash", "brake_engage", "brake_release"):
            if any(v < 0 or not math.isfinite(v) for v in getattr(self.cfg, key)):
                raise BackendConfigError(
                    f"{key}: must be finite and >= 0, got {list(getattr(self.cfg, key))}")
        if any(not k > 0 for k in self.cfg.stiffness):
            raise BackendConfigError(f"stiffness: must be > 0 (inf = rigid), got {list(self.cfg.stiffness)}")
        if any(b > 0 and not math.isfinite(k) for b, k in zip(self.cfg.backlash, self.cfg.stiffness)):
            raise BackendConfigError(
                "backlash: needs a finite stiffness on the same joint, got "
                f"backlash {list(self.cfg.backlash)}, stiffness {list(self.cfg.stiffness)}")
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
        self._index()
        self.stepping = requested
        self.theta0 = initial_pose(initial_theta)
        self.reset_state()

    def _index(self) -> None:
        """Addresses of the link hinges, the motor hinges (compliant joints) and the tendons (rigid)."""
        m = self.model
        names = self.arm.joint_names

        def jid(n: str) -> int:
            return int(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n))

        self.th_q = np.array([m.jnt_qposadr[jid(n)] for n in names])
        self.th_v = np.array([m.jnt_dofadr[jid(n)] for n in names])
        comp = self.cfg.compliant()
        self.c_idx = np.array([i for i in range(N_JOINTS) if comp[i]], dtype=int)
        self.r_idx = np.array([i for i in range(N_JOINTS) if not comp[i]], dtype=int)
        self.m_q = np.array([m.jnt_qposadr[jid(f"m_{names[i]}")] for i in self.c_idx], dtype=int)
        self.m_v = np.array([m.jnt_dofadr[jid(f"m_{names[i]}")] for i in self.c_idx], dtype=int)
        self.tendon_ids = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_TENDON, f"q_{names[i]}")
                                    for i in self.r_idx], dtype=int)
        self.T_c = TRANSMISSION[self.c_idx]
        self.k_c = np.asarray(self.cfg.stiffness, float)[self.c_idx]
        self.d_c = np.asarray(self.cfg.coupling_damping, float)[self.c_idx]
        self.h_c = np.asarray(self.cfg.backlash, float)[self.c_idx] / 2.0
        self.lag_on = [float(v) for v in self.cfg.brake_engage]
        self.lag_off = [float(v) for v in self.cfg.brake_release]
        self._thq, self._thv = [int(a) for a in self.th_q], [int(a) for a in self.th_v]
        self._ci = [int(i) for i in self.c_idx]
        self._mq, self._mv = [int(a) for a in self.m_q], [int(a) for a in self.m_v]
        self._k, self._c, self._h = self.k_c.tolist(), self.d_c.tolist(), self.h_c.tolist()
        # whole 1 ms steps are needed for the coupling force and for brake lags
        self.fine = bool(len(self.c_idx) or max(self.lag_on) > 0 or max(self.lag_off) > 0)
        # the fast path: the kernel's arguments, and views of MuJoCo's buffers (valid as long as data)
        self._links = np.array([self.th_q, self.th_v], dtype=np.int64)
        self._rows = (TRANSMISSION != 0.0).astype(np.int64)
        self._comp = np.array([[i, a, v] for i, a, v in zip(self.c_idx, self.m_q, self.m_v)],
                              dtype=np.int64).reshape(-1, 3)
        self._par = np.array([self.k_c, self.d_c, self.h_c], dtype=float).T.reshape(-1, 3).copy()
        self._qpos, self._qvel, self._qfrc = self.data.qpos, self.data.qvel, self.data.qfrc_applied
        self._addr = (int(getattr(m, "_address", 0)), int(getattr(self.data, "_address", 0)))

    @property
    def stepping(self) -> str:
        """How the 1 ms steps of a compliant or lagged rig run (``__init__``; settable)."""
        return self._stepping

    @stepping.setter
    def stepping(self, value: str) -> None:
        self._stepping = resolve_stepping(value) if self.fine else _check_stepping(value)
        if self.fine and self._stepping in ("native", "kernel"):
            self._warm_up()

    def _warm_up(self) -> None:
        """Load the compiled kernel now (numba's first call: ~1 s), not in the first sample."""
        from . import sim_physics_kernel as kernel

        self._kernel = kernel
        qfrc = np.zeros_like(self._qfrc)
        kernel.couple(self._qpos.copy(), self._qvel.copy(), qfrc, self._links, self._rows, self._comp,
                      self._par)
        if self.stepping == "native":  # zero steps: the data is not touched
            kernel.couple_and_step(self._addr[0], self._addr[1], 0, self._qpos, self._qvel, qfrc,
                                   self._links, self._rows, self._comp, self._par)

    def reset_state(self) -> None:
        """Back to the initial pose, at rest, time 0, seed re-applied (compliant: static equilibrium)."""
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[self.th_q] = self.theta0
        mujoco.mj_forward(self.model, self.data)
        if len(self.c_idx):
            # each compliant spring holds its share of gravity: T^T f = qfrc_bias on theta at rest
            f = np.linalg.solve(TRANSMISSION.T, np.asarray(self.data.qfrc_bias[self.th_v], float))[self.c_idx]
            stretch = f / self.k_c + np.sign(f) * self.h_c
            self.data.qpos[self.m_q] = TRANSMISSION[self.c_idx] @ self.theta0 + stretch
            mujoco.mj_forward(self.model, self.data)
        self.driver.reset()
        self.rng = np.random.default_rng(self.seed)
        self.k = 0
        self.braked = [True] * N_JOINTS
        self.brake_timer = [0.0] * N_JOINTS
        self._set_friction(self.braked)

    def _set_friction(self, engaged: np.ndarray | list[bool]) -> None:
        fric = np.where(np.asarray(engaged, dtype=bool), self.hold, self.coulomb)
        if len(self.r_idx):
            self.model.tendon_frictionloss[self.tendon_ids] = fric[self.r_idx]
        if len(self.c_idx):
            self.model.dof_frictionloss[self.m_v] = fric[self.c_idx]

    def _brake(self, target_volts: np.ndarray) -> None:
        engaged = target_volts == 0.0
        self.braked = [bool(b) for b in engaged]
        self._set_friction(engaged)

    def _brake_lagged(self, want: list[bool]) -> None:
        """One physics step of the brakes: each changes state after its engage/release lag."""
        dt = self.cfg.physics_dt
        switched = False
        for i in range(N_JOINTS):
            if want[i] == self.braked[i]:
                self.brake_timer[i] = 0.0
                continue
            self.brake_timer[i] += dt
            if self.brake_timer[i] >= (self.lag_on[i] if want[i] else self.lag_off[i]) - 1e-12:
                self.braked[i] = want[i]
                self.brake_timer[i] = 0.0
                switched = True
        if switched:
            self._set_friction(self.braked)

    def _couple(self) -> None:
        """Apply the spring-damper-with-dead-band forces between motors and links (one 1 ms step).

        Plain floats (4 joints): numpy's per-call overhead would dominate the 1 ms step's cost.
        """
        qp = self.data.qpos.tolist()
        qv = self.data.qvel.tolist()
        th = [qp[a] for a in self._thq]
        thd = [qv[a] for a in self._thv]
        f_th = [0.0, 0.0, 0.0, 0.0]
        frc = [0.0] * len(qv)
        for n, i in enumerate(self._ci):
            row = TRANSMISSION_ROWS[i]
            q = sum(th[j] for j in row)
            qd = sum(thd[j] for j in row)
            stretch = qp[self._mq[n]] - q
            h = self._h[n]
            if stretch > h:
                e = stretch - h
            elif stretch < -h:
                e = stretch + h
            else:
                continue
            f = self._k[n] * e + self._c[n] * (qv[self._mv[n]] - qd)
            if h > 0.0:  # with a dead band the teeth only push
                f = max(f, 0.0) if e > 0.0 else min(f, 0.0)
            frc[self._mv[n]] = -f
            for j in row:
                f_th[j] += f
        for j in range(N_JOINTS):
            frc[self._thv[j]] += f_th[j]
        self.data.qfrc_applied[:] = frc

    def theta(self) -> np.ndarray:
        """Return the true DH angles (rad)."""
        return np.array(self.data.qpos[self.th_q], dtype=float)

    def theta_dot(self) -> np.ndarray:
        """Return the true DH angle rates (rad/s)."""
        return np.array(self.data.qvel[self.th_v], dtype=float)

    def motor_angles(self) -> np.ndarray:
        """Return the motor angles in link units (rad): phi for compliant joints, q = T theta otherwise."""
        out = TRANSMISSION @ self.theta()
        out[self.c_idx] = self.data.qpos[self.m_q]
        return np.asarray(out, dtype=float)

    def _step(self, u: np.ndarray) -> None:
        target = self.driver.push(u)
        self.data.ctrl[:] = target
        if not self.fine:
            self._brake(target)
            mujoco.mj_step(self.model, self.data, self.n_sub)
            return
        want = [bool(v == 0.0) for v in target]
        if self.stepping == "reference":
            self._step_reference(want)
        else:
            self._step_fast(want)

    def _step_reference(self, want: list[bool]) -> None:
        """One sample of a fine rig, step by step in Python: brakes, coupling, one MuJoCo step."""
        for _ in range(self.n_sub):
            self._brake_lagged(want)
            if len(self.c_idx):
                self._couple()
            mujoco.mj_step(self.model, self.data)

    def _brake_schedule(self, want: list[bool]) -> dict[int, list[int]]:
        """Return the steps of this sample at which brakes switch (step -> joints); advance the timers.

        The brakes depend on the driver output only, which is constant over a sample, so the
        per-step timers of :meth:`_brake_lagged` are run ahead for the whole sample (the same
        additions and comparisons, so the same switching steps); a brake switches at most once.
        """
        dt = self.cfg.physics_dt
        events: dict[int, list[int]] = {}
        for i in range(N_JOINTS):
            if want[i] == self.braked[i]:
                self.brake_timer[i] = 0.0
                continue
            limit = (self.lag_on[i] if want[i] else self.lag_off[i]) - 1e-12
            t = self.brake_timer[i]
            for s in range(self.n_sub):
                t += dt
                if t >= limit:
                    events.setdefault(s, []).append(i)
                    t = 0.0
                    break
            self.brake_timer[i] = t
        return events

    def _step_fast(self, want: list[bool]) -> None:
        """One sample of a fine rig: :meth:`_step_reference` with the brake switches scheduled ahead.

        Between two switches the steps run as one stretch: a rigid rig (lags only) in one
        multi-step ``mj_step``; a compliant one with the coupling of ``self.stepping``
        (:mod:`arm_daq_bridge.sim_physics_kernel` compiled, or the Python :meth:`_couple`).

        """
        events = self._brake_schedule(want)
        model, data, step = self.model, self.data, mujoco.mj_step
        coupled = bool(len(self.c_idx))
        mode = self.stepping
        qpos, qvel, qfrc = self._qpos, self._qvel, self._qfrc
        links, rows, comp, par = self._links, self._rows, self._comp, self._par
        start = 0
        for stop in (*sorted(events), self.n_sub):
            n = stop - start
            if n and not coupled:
                step(model, data, n)
            elif n and mode == "native":
                self._kernel.couple_and_step(self._addr[0], self._addr[1], n, qpos, qvel, qfrc,
                                             links, rows, comp, par)
            elif n and mode == "kernel":
                couple = self._kernel.couple
                for _ in range(n):
                    couple(qpos, qvel, qfrc, links, rows, comp, par)
                    step(model, data)
            else:
                for _ in range(n):
                    self._couple()
                    step(model, data)
            if stop < self.n_sub:
                for i in events[stop]:
                    self.braked[i] = want[i]
                self._set_friction(self.braked)
            start = stop

    def neutral(self) -> None:
        """Driver input zero now (its output filter decays); the brake engages (after its lag)."""
        self.driver.stop()
        self.data.ctrl[:] = 0.0
        if not self.fine:
            self._brake(np.zeros(N_JOINTS))


def warm_up() -> float:
    """Compile (or load from the cache) the plant's kernels with the default rig; return the seconds."""
    import time

    from .factory import Settings, make_bridge

    t0 = time.perf_counter()
    bridge = make_bridge(Settings(rig="default"))
    bridge.backend.open()
    bridge.backend.write(np.full(4, 10.0))
    bridge.backend.read()
    bridge.backend.close()
    return time.perf_counter() - t0


if __name__ == "__main__":  # pragma: no cover - run by make build
    print(f"armlab: physics plant kernels ready ({warm_up():.1f} s)")
