"""Simulated arm, physics plant: the MuJoCo model of :mod:`arm_daq_bridge.sim_physics_mjcf` stepped.

The model (rigid bodies of section 6 of the paper, motor terms of eq. 18-19 on the absolute angles
q = T theta, the holding brake, compliant and backlashed transmissions) is described and written
by :mod:`arm_daq_bridge.sim_physics_mjcf`; :class:`PhysicsSim` is the ``sim`` backend that runs
it: 1 ms physics steps inside each 40 ms sample, the driver's delay, dead zone and saturation
(:class:`~arm_daq_bridge.simcommon.DriverModel`), the brake switched by the driver output (after
the rig's lags), the explicit motor-link coupling of compliant joints, and the pots
(:class:`~arm_daq_bridge.simcommon.PotModel`). All seeded.

The start state is the static equilibrium (the links at ``initial_theta``, each spring holding its
share of gravity, the brakes on). With every stiffness infinite, no viscous friction, no lag and no
offset (the nominal rig) the MJCF and the stepping are exactly the tendon model of
:mod:`arm_daq_bridge.sim_physics_mjcf`.

Speed (``PhysicsSim(stepping=...)``): the per-step Python loop (``reference``) costs about three
times the nominal plant. By default the brake switches of a sample are scheduled ahead (the
driver output is constant over a sample) and the steps between them run in one compiled loop
(:mod:`arm_daq_bridge.sim_physics_kernel`: the coupling, then MuJoCo's C ``mj_step``), with the
same results to round-off (tests pin every stepping to ``reference``). Only plants that need
whole 1 ms steps load numba.
"""

from __future__ import annotations

import math

import mujoco  # without an OpenGL backend unless MUJOCO_GL is set (the package's __init__)
import numpy as np

from arm_description.params import ArmParams

from .backend import BackendConfigError, Vector
from .rig import Rig
from .sim_physics_mjcf import TRANSMISSION, TRANSMISSION_ROWS, PhysicsConfig, build_mjcf
from .simcommon import N_JOINTS, DriverModel, SimBackend, initial_pose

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
    """Compile (or load from the cache) the plant's kernels with the default rig; return the seconds.

    The plant the bridge builds for ``rig:=default`` (seed 1, the paper's start pose), stepped once.
    """
    import time

    from arm_description.params import load_arm

    from .rig import DEFAULT_RIG_SEED, load_rig

    t0 = time.perf_counter()
    rig = load_rig("default", DEFAULT_RIG_SEED, load_arm())
    sim = PhysicsSim(rig.arm, np.radians([0.0, -5.79, -62.46, -19.25]), cfg=PhysicsConfig.from_rig(rig),
                     rig=rig)
    sim.open()
    sim.write(np.full(N_JOINTS, 10.0))
    sim.read()
    sim.close()
    return time.perf_counter() - t0


if __name__ == "__main__":  # pragma: no cover - run by make build
    print(f"armlab: physics plant kernels ready ({warm_up():.1f} s)")
