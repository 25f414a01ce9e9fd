"""Trajectory planning for the arm.

The paper's move (section 6, docs/DESIGN.md section 4): the end effector goes from (0.3, 0.02, 0) m
with pitch Θ = -87.5° to (0, 0.73, 0.35) m with Θ = -4° in 3.2 s, sampled at 25 Hz
(t = 0, 0.04, ..., 3.2: 81 samples). :func:`plan_paper_move` plans it as a joint-space quintic
between the elbow-up inverse-kinematics solutions of both poses.

Planners (all return a :class:`Trajectory` of DH angles θ of eq. (1), rad, rad/s, rad/s²):

* :func:`plan_joint` / :func:`plan_joint_quintic`: θ(t) = θ0 + s(t/T) (θ1 - θ0) with a time
  law s (:data:`~arm_description.timelaw.LAWS`: ``cubic``, ``quintic``, ``septic``), zero
  velocity at both ends (and zero acceleration for quintic/septic).
* :func:`plan_pose_move`: between two poses (position + pitch), either in joint space
  (``space='joint'``) or along the straight task-space line (``space='task'``), where the
  position and the pitch follow the same time law and every sample (plus
  :data:`TASK_SUBSTEPS` - 1 points between samples) is solved by IK on the requested elbow
  branch and checked for reach, branch continuity (no jump, no flip) and limits.

Joint limits (position and speed, ``ArmParams.limits``) and reachability are checked before any
sample is produced: a violation raises :class:`PlanError` (a ValueError) naming the joint, the
time and the amount.

The time laws are :mod:`arm_description.timelaw`; the planned-trajectory file (which the FEM offline
tool reads) is :mod:`arm_description.trajectory_file`.

This module knows nothing of ROS.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from . import kinematics as kin
from .kinematics import FloatArray, UnreachableError
from .params import JOINT_NAMES, ArmParams, load_arm
from .timelaw import LAWS, TimeLaw

#: Number of sub-intervals per sample interval at which a task-space line is checked.
TASK_SUBSTEPS = 8
SPACES: tuple[str, ...] = ("joint", "task")
#: Timestep rounding tolerance: duration / dt must be within this of an integer.
_WHOLE_SAMPLES_TOL = 1e-6


class PlanError(ValueError):
    """A move cannot be planned; the message names the joint, the time and the amount.

    Attributes (None when they do not apply): ``joint`` (name), ``time`` (s from the start),
    ``amount`` (how far beyond the limit: rad, rad/s, or m for reach), ``kind``
    (``'position'``, ``'velocity'``, ``'reach'``, ``'singular'``, ``'branch'``, ``'input'``).
    """

    def __init__(self, message: str, *, kind: str = "input", joint: str | None = None,
                 time: float | None = None, amount: float | None = None) -> None:
        super().__init__(message)
        self.kind = kind
        self.joint = joint
        self.time = time
        self.amount = amount


def _law(name: str) -> TimeLaw:
    try:
        return LAWS[name]
    except KeyError:
        raise PlanError(f"law: must be one of {sorted(LAWS)}, got {name!r}") from None


# ----------------------------------------------------------------------------- the trajectory


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A sampled joint trajectory: DH angles θ (rad), rates (rad/s), accelerations (rad/s²).

    ``t`` [N] is the time from the start (s, strictly increasing); ``q``, ``qd``, ``qdd`` are
    [N, 4] in the order of ``joint_names``. Arrays are stored as read-only float64 copies.
    ``meta`` holds free-form provenance (space, law, elbow, poses) written to the file header.
    """

    t: FloatArray
    q: FloatArray
    qd: FloatArray
    qdd: FloatArray
    joint_names: tuple[str, ...] = JOINT_NAMES
    meta: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        """Validate shapes and values, and freeze the arrays."""
        t = np.array(self.t, dtype=np.float64)
        if t.ndim != 1 or t.size < 1:
            raise ValueError(f"Trajectory.t: must be a 1-D array with at least one sample, "
                             f"got shape {t.shape}")
        n = t.size
        names = tuple(self.joint_names)
        if len(names) != 4:
            raise ValueError(f"Trajectory.joint_names: expected 4 names, got {names!r}")
        if not np.all(np.isfinite(t)):
            raise ValueError("Trajectory.t: every time must be finite")
        if n > 1 and not np.all(np.diff(t) > 0.0):
            k = int(np.argmin(np.diff(t)))
            raise ValueError(f"Trajectory.t: must increase strictly, "
                             f"t[{k}]={t[k]!r} >= t[{k + 1}]={t[k + 1]!r}")
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "joint_names", names)
        t.setflags(write=False)
        for name in ("q", "qd", "qdd"):
            arr = np.array(getattr(self, name), dtype=np.float64)
            if arr.shape != (n, 4):
                raise ValueError(f"Trajectory.{name}: expected shape ({n}, 4), got {arr.shape}")
            if not np.all(np.isfinite(arr)):
                k = int(np.argwhere(~np.isfinite(arr))[0][0])
                raise ValueError(f"Trajectory.{name}: non-finite value at sample {k}")
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        object.__setattr__(self, "meta", dict(self.meta))

    def __len__(self) -> int:
        """Return the number of samples."""
        return int(self.t.size)

    @property
    def n_samples(self) -> int:
        """Return the number of samples N."""
        return int(self.t.size)

    @property
    def duration(self) -> float:
        """Time from the first to the last sample (s)."""
        return float(self.t[-1] - self.t[0])

    @property
    def dt(self) -> float:
        """Sample interval (s): the median spacing (0.0 for a single sample)."""
        return float(np.median(np.diff(self.t))) if self.t.size > 1 else 0.0

    def motor(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Motor (absolute link) angles, rates and accelerations q, q̇, q̈ [N, 4] (docs/DESIGN.md §2)."""
        return kin.motor_angles(self.q), kin.motor_angles(self.qd), kin.motor_angles(self.qdd)

    def tool_path(self, arm: ArmParams) -> tuple[FloatArray, FloatArray]:
        """End-effector positions [N, 3] (m) and pitches [N] (rad) along the trajectory."""
        return kin.fk_batch(self.q, arm)

    def sample(self, k: int) -> tuple[float, FloatArray, FloatArray, FloatArray]:
        """Sample ``k`` as (t, θ, θ̇, θ̈)."""
        return float(self.t[k]), self.q[k].copy(), self.qd[k].copy(), self.qdd[k].copy()


# ----------------------------------------------------------------------------- checks


def _sample_count(duration: float, dt: float) -> int:
    for name, v in (("duration", duration), ("dt", dt)):
        if isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v) or v <= 0:
            raise PlanError(f"{name}: must be a finite number > 0 (s), got {v!r}")
    duration, dt = float(duration), float(dt)
    ratio = duration / dt
    steps = round(ratio)
    if steps < 1:
        raise PlanError(f"duration ({duration!r} s) must be at least one sample interval dt ({dt!r} s)")
    if abs(ratio - steps) > _WHOLE_SAMPLES_TOL * max(1.0, ratio):
        raise PlanError(
            f"duration ({duration!r} s) must be a whole number of sample intervals dt ({dt!r} s); "
            f"duration/dt = {ratio:.9g}"
        )
    return int(steps) + 1


def _theta_arg(name: str, value: ArrayLike) -> FloatArray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != (4,) or not np.all(np.isfinite(arr)):
        raise PlanError(f"{name}: expected 4 finite joint angles (rad), got {np.asarray(value).tolist()!r}")
    return arr


def _check_position(theta: FloatArray, arm: ArmParams, what: str, time: float) -> None:
    err = kin.limit_violation(theta, arm)
    if err is not None:
        raise PlanError(f"{what} (t = {time:g} s): {err}", kind="position", joint=err.joint,
                        time=time, amount=err.excess)


def _check_peak_speed(delta: FloatArray, duration: float, law: TimeLaw, arm: ArmParams) -> None:
    for name, dq, lim in zip(arm.joint_names, delta, arm.limits):
        peak = abs(float(dq)) * law.peak_ds / duration
        if peak > lim.velocity:
            need = abs(float(dq)) * law.peak_ds / lim.velocity
            raise PlanError(
                f"joint {name!r}: the {law.name} move needs {math.degrees(peak):.4f} deg/s at "
                f"t = {duration / 2:g} s, {math.degrees(peak - lim.velocity):.4f} deg/s above its "
                f"velocity limit {math.degrees(lim.velocity):g} deg/s; use a duration of at least "
                f"{need:.4g} s",
                kind="velocity", joint=name, time=duration / 2, amount=peak - lim.velocity,
            )


def check_trajectory(traj: Trajectory, arm: ArmParams) -> None:
    """Raise :class:`PlanError` at the first sample of ``traj`` breaking a position or speed limit."""
    lower = np.array([lim.lower for lim in arm.limits])
    upper = np.array([lim.upper for lim in arm.limits])
    vel = np.array([lim.velocity for lim in arm.limits])
    bad_pos = np.flatnonzero(np.any((traj.q < lower) | (traj.q > upper), axis=1))
    bad_vel = np.flatnonzero(np.any(np.abs(traj.qd) > vel, axis=1))
    kp = int(bad_pos[0]) if bad_pos.size else traj.n_samples
    kv = int(bad_vel[0]) if bad_vel.size else traj.n_samples
    t0 = float(traj.t[0])
    if kp < traj.n_samples and kp <= kv:
        _check_position(traj.q[kp], arm, f"sample {kp}", float(traj.t[kp]) - t0)
    if kv < traj.n_samples:
        j = int(np.argmax(np.abs(traj.qd[kv]) - vel))
        name, lim = arm.joint_names[j], arm.limits[j]
        v = abs(float(traj.qd[kv, j]))
        tk = float(traj.t[kv]) - t0
        raise PlanError(
            f"sample {kv} (t = {tk:g} s): joint {name!r} moves at {math.degrees(v):.4f} deg/s, "
            f"{math.degrees(v - lim.velocity):.4f} deg/s above its velocity limit "
            f"{math.degrees(lim.velocity):g} deg/s",
            kind="velocity", joint=name, time=tk, amount=v - lim.velocity,
        )


# ----------------------------------------------------------------------------- joint-space planning


def plan_joint(start_theta: ArrayLike, goal_theta: ArrayLike, duration: float, dt: float,
               arm: ArmParams | None = None, law: str = "quintic",
               meta: Mapping[str, Any] | None = None) -> Trajectory:
    """Plan θ(t) = θ0 + s(t/T)(θ1 - θ0) sampled every ``dt`` (N = round(T/dt) + 1 samples).

    Limits of ``arm`` (default: the shipped arm file) are checked first: both end points
    against the position limits (the law is monotone, so every sample lies between them) and
    the peak speed |Δθ| max(s')/T against the velocity limits.
    """
    arm = load_arm() if arm is None else arm
    tl = _law(law)
    n = _sample_count(duration, dt)
    th0 = _theta_arg("start_theta", start_theta)
    th1 = _theta_arg("goal_theta", goal_theta)
    _check_position(th0, arm, "start", 0.0)
    _check_position(th1, arm, "goal", float(duration))
    delta = th1 - th0
    _check_peak_speed(delta, float(duration), tl, arm)
    tau = np.arange(n, dtype=np.float64) / (n - 1)
    s, sd, sdd = tl.s(tau), tl.ds(tau) / duration, tl.dds(tau) / duration**2
    q = th0 + s[:, None] * delta
    q[-1] = th1  # exact end point
    qd = sd[:, None] * delta
    qdd = sdd[:, None] * delta
    info: dict[str, Any] = {"space": "joint", "law": tl.name}
    info.update(meta or {})
    return Trajectory(t=np.arange(n, dtype=np.float64) * dt, q=q, qd=qd, qdd=qdd,
                      joint_names=arm.joint_names, meta=info)


def plan_joint_quintic(start_theta: ArrayLike, goal_theta: ArrayLike, duration: float, dt: float,
                       arm: ArmParams | None = None) -> Trajectory:
    """Joint-space quintic (zero velocity and acceleration at both ends); see :func:`plan_joint`."""
    return plan_joint(start_theta, goal_theta, duration, dt, arm=arm, law="quintic")


# ----------------------------------------------------------------------------- pose moves


@dataclass(frozen=True)
class Pose:
    """End-effector target: position (m, world frame, Y up) and pitch Θ = θ2+θ3+θ4 (rad)."""

    xyz: tuple[float, float, float]
    pitch: float

    @property
    def pitch_deg(self) -> float:
        """Pitch in degrees."""
        return math.degrees(self.pitch)


#: The paper's start pose (section 6): (0.3, 0.02, 0) m, Θ = -87.5°.
PAPER_START = Pose((0.3, 0.02, 0.0), math.radians(-87.5))
#: The paper's goal pose (section 6): (0, 0.73, 0.35) m, Θ = -4°.
PAPER_GOAL = Pose((0.0, 0.73, 0.35), math.radians(-4.0))
#: Duration of the paper's move (s).
PAPER_DURATION = 3.2


def _pose_ik(xyz: ArrayLike, pitch: float, arm: ArmParams, elbow: str, what: str, time: float,
             slew_hint: float = 0.0, check: bool = True) -> FloatArray:
    try:
        theta = kin.ik(xyz, pitch, arm, elbow, slew_hint=slew_hint, enforce_limits=False)
    except UnreachableError as exc:
        raise PlanError(f"{what} (t = {time:g} s): {exc}", kind="reach", time=time,
                        amount=exc.distance_out_of_reach) from exc
    except ValueError as exc:
        raise PlanError(f"{what}: {exc}") from exc
    if check:
        _check_position(theta, arm, f"{what}, elbow {elbow}", time)
    return theta


def _plan_task_line(p0: FloatArray, pitch0: float, p1: FloatArray, pitch1: float, duration: float,
                    dt: float, n: int, arm: ArmParams, elbow: str, tl: TimeLaw) -> Trajectory:
    """Straight-line task-space move; IK and feasibility at every sample and sub-sample.

    Checks, in time order, at each of the (n - 1) * TASK_SUBSTEPS + 1 points: reach; a joint
    change between neighbouring points faster than its speed limit (a branch flip, a slew
    across its axis, a pass near a singularity, or just too fast); position limits. The first
    violation in time is reported. Then θ' and θ'' at the samples from the task Jacobian, and
    their speed limits.
    """
    th_start = _pose_ik(p0, pitch0, arm, elbow, "start", 0.0)
    dp = p1 - p0
    dpitch = pitch1 - pitch0
    m = (n - 1) * TASK_SUBSTEPS + 1
    tau = np.arange(m, dtype=np.float64) / (m - 1)
    times = tau * duration
    s = tl.s(tau)
    pts = p0 + s[:, None] * dp
    pitches = pitch0 + s * dpitch
    raw, out = kin.ik_batch(pts, pitches, arm, elbow, slew_hint=float(th_start[0]))
    # On the slew axis θ1 is free: keep the previous value (forward fill).
    on_axis = np.hypot(pts[:, 0], pts[:, 2]) < kin.SLEW_SINGULAR_RADIUS
    if np.any(on_axis[1:]):
        idx = np.where(on_axis, 0, np.arange(m))
        np.maximum.accumulate(idx, out=idx)
        raw[:, 0] = np.where(on_axis, raw[idx, 0], raw[:, 0])
    bad_reach = np.flatnonzero(out > 0.0)
    first_reach = int(bad_reach[0]) if bad_reach.size else m
    # Continuity: each angle nearest its predecessor (no 2π jumps), then rates between points.
    valid = raw[:first_reach]
    cont = np.empty_like(valid)
    if valid.shape[0]:
        cont[0] = th_start
        cont[1:] = th_start + np.cumsum(kin.wrap_angle(np.diff(valid, axis=0)), axis=0)
    h = duration / (m - 1)
    vel = np.array([lim.velocity for lim in arm.limits])
    rates = np.abs(np.diff(cont, axis=0)) / h
    jump_i, jump_j = np.nonzero(rates > vel)
    first_jump = int(jump_i[0]) + 1 if jump_i.size else m
    lower = np.array([lim.lower for lim in arm.limits])
    upper = np.array([lim.upper for lim in arm.limits])
    pos_bad = np.flatnonzero(np.any((cont < lower) | (cont > upper), axis=1))
    first_pos = int(pos_bad[0]) if pos_bad.size else m
    first = min(first_reach, first_jump, first_pos)
    if first < m:
        ti = float(times[first])
        if first == first_reach:
            _pose_ik(pts[first], float(pitches[first]), arm, elbow, f"straight line at s = {s[first]:.6g}",
                     ti, check=False)
            raise AssertionError("ik_batch and ik disagree on reach")  # pragma: no cover
        if first == first_jump:
            j = int(jump_j[0])
            name, lim = arm.joint_names[j], arm.limits[j]
            step = abs(float(cont[first, j] - cont[first - 1, j]))
            rate = step / h
            raise PlanError(
                f"straight line, elbow {elbow}: joint {name!r} would move {math.degrees(step):.4f} deg "
                f"between t = {float(times[first - 1]):.6g} s and t = {ti:.6g} s ({math.degrees(rate):.4f} "
                f"deg/s, {math.degrees(rate - lim.velocity):.4f} deg/s above its velocity limit "
                f"{math.degrees(lim.velocity):g} deg/s; a branch flip, a singularity or too short a "
                "duration)",
                kind="branch" if rate > 10.0 * lim.velocity else "velocity",
                joint=name, time=ti, amount=rate - lim.velocity,
            )
        _check_position(cont[first], arm, f"straight line at s = {s[first]:.6g}, elbow {elbow}", ti)
        raise AssertionError("position check disagrees")  # pragma: no cover
    q = np.ascontiguousarray(cont[::TASK_SUBSTEPS])
    tau_k = tau[::TASK_SUBSTEPS]
    sd = tl.ds(tau_k) / duration
    sdd = tl.dds(tau_k) / duration**2
    xd = np.concatenate([sd[:, None] * dp, (sd * dpitch)[:, None]], axis=1)
    xdd = np.concatenate([sdd[:, None] * dp, (sdd * dpitch)[:, None]], axis=1)
    J = kin.task_jacobian_batch(q, arm)
    cond = np.linalg.cond(J)
    sing = np.flatnonzero(~np.isfinite(cond) | (cond > 1e8))
    if sing.size:
        k = int(sing[0])
        tk = float(tau_k[k] * duration)
        raise PlanError(f"straight line: the arm is singular at t = {tk:g} s "
                        f"(task Jacobian condition number {float(cond[k]):.3g})", kind="singular", time=tk)
    qd = np.asarray(np.linalg.solve(J, xd[:, :, None])[:, :, 0], dtype=np.float64)
    bias = kin.task_acceleration_batch(q, qd, np.zeros_like(q), arm)  # J' θ'
    qdd = np.asarray(np.linalg.solve(J, (xdd - bias)[:, :, None])[:, :, 0], dtype=np.float64)
    traj = Trajectory(t=np.arange(n, dtype=np.float64) * dt, q=q, qd=qd, qdd=qdd,
                      joint_names=arm.joint_names)
    check_trajectory(traj, arm)
    return traj


def plan_pose_move(start_xyz: ArrayLike, start_pitch: float, goal_xyz: ArrayLike, goal_pitch: float,
                   duration: float, dt: float, arm: ArmParams, elbow: str = "up",
                   law: str = "quintic", space: str = "joint") -> Trajectory:
    """Plan a move between two end-effector poses (positions in m, pitches in rad).

    ``space='joint'``: IK of both poses on the ``elbow`` branch, then :func:`plan_joint`.
    ``space='task'``: the position moves along the straight segment and the pitch linearly,
    both with the time law ``law``; IK at every sample and at :data:`TASK_SUBSTEPS` - 1 points
    between samples on the same elbow branch, refusing unreachable points, branch flips or
    jumps (a joint faster than its speed limit between sub-samples), singular points and limit
    violations. Velocities and accelerations come from the task Jacobian:
    θ̇ = J⁻¹ ẋ, θ̈ = J⁻¹ (ẍ - J̇ θ̇).
    """
    if elbow not in kin.ELBOW_CHOICES:
        raise PlanError(f"elbow: must be one of {list(kin.ELBOW_CHOICES)}, got {elbow!r}")
    if space not in SPACES:
        raise PlanError(f"space: must be one of {list(SPACES)}, got {space!r}")
    tl = _law(law)
    n = _sample_count(duration, dt)
    p0 = np.asarray(start_xyz, dtype=np.float64)
    p1 = np.asarray(goal_xyz, dtype=np.float64)
    for name, p in (("start_xyz", p0), ("goal_xyz", p1)):
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise PlanError(f"{name}: expected 3 finite coordinates (m), got {p.tolist()!r}")
    for name, v in (("start_pitch", start_pitch), ("goal_pitch", goal_pitch)):
        if not math.isfinite(float(v)):
            raise PlanError(f"{name}: must be finite (rad), got {v!r}")
    meta: dict[str, Any] = {
        "space": space, "law": tl.name, "elbow": elbow,
        "start_pose": _pose_text(p0, float(start_pitch)), "goal_pose": _pose_text(p1, float(goal_pitch)),
    }
    if space == "joint":
        th0 = _pose_ik(p0, float(start_pitch), arm, elbow, "start", 0.0)
        th1 = _pose_ik(p1, float(goal_pitch), arm, elbow, "goal", float(duration), slew_hint=float(th0[0]))
        return plan_joint(th0, th1, duration, dt, arm=arm, law=tl.name, meta=meta)
    traj = _plan_task_line(p0, float(start_pitch), p1, float(goal_pitch), float(duration), float(dt),
                           n, arm, elbow, tl)
    return Trajectory(t=traj.t, q=traj.q, qd=traj.qd, qdd=traj.qdd, joint_names=traj.joint_names,
                      meta=meta)


def _pose_text(p: FloatArray, pitch: float) -> str:
    return f"xyz=({float(p[0])!r}, {float(p[1])!r}, {float(p[2])!r}) m, pitch={math.degrees(pitch)!r} deg"


def plan_paper_move(arm: ArmParams | None = None, space: str = "joint", law: str = "quintic",
                    elbow: str = "up") -> Trajectory:
    """Plan the paper's move (section 6): PAPER_START -> PAPER_GOAL in 3.2 s at ``arm.sample_time``.

    With the defaults (joint-space quintic, elbow up) this is the 81-sample reference of
    docs/DESIGN.md section 4: θ1 0 -> -90°, θ2 -5.79 -> 76.69°, θ3 -62.46 -> -32.94°,
    θ4 -19.25 -> -47.74°.
    """
    arm = load_arm() if arm is None else arm
    return plan_pose_move(PAPER_START.xyz, PAPER_START.pitch, PAPER_GOAL.xyz, PAPER_GOAL.pitch,
                          PAPER_DURATION, arm.sample_time, arm, elbow=elbow, law=law, space=space)
