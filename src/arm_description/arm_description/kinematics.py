"""Kinematics of the four-joint arm: eq. (1) of Sayed et al. (2018), its Jacobian and inverse.

Conventions (docs/DESIGN.md section 4):

* ``theta`` = (θ1, θ2, θ3, θ4) are the DH joint angles of eq. (1) in rad, joint order
  slew, shoulder, elbow, wrist. World frame: Y up, table at Y = 0; the slew turns about +Y;
  the shoulder sits at (0, d, 0); the shoulder, elbow and wrist axes are [sin θ1, 0, cos θ1].
* The pitch Θ = θ2 + θ3 + θ4 is the angle of the last link to the horizontal in the arm plane.
* With r = a2 C2 + a3 C23 + a4 C234, eq. (1) gives the end effector at
  x = r C1, y = d + a2 S2 + a3 S23 + a4 S234, z = -r S1.
* The motors drive the absolute link angles q = [θ1, θ2, θ2+θ3, θ2+θ3+θ4] (belt drives), so the
  motor-side torques are T_q = [τ1, τ2-τ3, τ3-τ4, τ4] with τ conjugate to θ (docs/DESIGN.md section 2).

Inverse kinematics (:func:`ik`) solves position + pitch in closed form: slew θ1 = atan2(-z, x),
then the planar 3R problem for the wrist point. ``elbow='up'`` is the branch θ3 <= 0: the elbow
lies counter-clockwise of the directed line shoulder -> wrist in the arm plane, i.e. *above* that
line whenever the wrist is in front of the shoulder (the paper's configurations). ``'down'`` is
θ3 >= 0. IK always reaches *in front* of the slew axis (r = sqrt(x² + z²) >= 0); a
configuration of FK that reaches back over the axis (r < 0) is the front configuration with
slew θ1 + π, pitch π - Θ and the other elbow branch. Slew singularity: when the target lies
on the slew axis (x = z = 0 within :data:`SLEW_SINGULAR_RADIUS`) θ1 is undetermined;
:func:`ik` then keeps θ1 = ``slew_hint`` (default 0; pass the current slew angle to avoid a
needless slew move) and solves the arm plane with the end effector at r = 0.

This module knows nothing of ROS.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .params import ArmParams

FloatArray = NDArray[np.float64]
ELBOW_CHOICES: tuple[str, ...] = ("up", "down")

#: Radius (m) from the slew axis below which θ1 is taken from ``slew_hint`` in :func:`ik`.
SLEW_SINGULAR_RADIUS = 1e-9
#: Tolerance (m) on the reach boundary: a target this close outside it is still accepted
#: (the elbow is then straight or fully folded).
REACH_TOLERANCE = 1e-9


class KinematicsError(ValueError):
    """Base class of the kinematic errors (a ValueError: bad input, not a bug)."""


class UnreachableError(KinematicsError):
    """No joint angles place the end effector at the target with the requested pitch.

    ``distance_out_of_reach`` (m, > 0) is how far the wrist point (the target minus a4 along
    the requested pitch) lies outside the annulus a2 +- a3 around the shoulder, measured in
    the arm plane: moving the target by that distance, in that plane and with the same pitch,
    makes it reachable. ``too_far`` tells whether it is beyond the outer or inside the inner
    radius.
    """

    def __init__(self, message: str, distance_out_of_reach: float, too_far: bool) -> None:
        super().__init__(message)
        self.distance_out_of_reach = distance_out_of_reach
        self.too_far = too_far


class JointLimitError(KinematicsError):
    """A joint angle lies outside its limits; names the joint and by how much (rad)."""

    def __init__(self, message: str, joint: str, value: float, lower: float, upper: float) -> None:
        super().__init__(message)
        self.joint = joint
        self.value = value
        self.lower = lower
        self.upper = upper
        self.excess = (lower - value) if value < lower else (value - upper)


# ----------------------------------------------------------------------------- helpers


def _theta4(theta: ArrayLike) -> FloatArray:
    arr = np.asarray(theta, dtype=np.float64)
    if arr.shape != (4,):
        raise ValueError(f"theta: expected 4 joint angles, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"theta: joint angles must be finite, got {arr.tolist()}")
    return arr


def _last4(name: str, value: ArrayLike) -> FloatArray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim == 0 or arr.shape[-1] != 4:
        raise ValueError(f"{name}: expected a last dimension of 4 (one value per joint), "
                         f"got shape {arr.shape}")
    return arr


def wrap_angle(angle: ArrayLike) -> FloatArray:
    """Wrap angles (rad) into [-pi, pi)."""
    a = np.asarray(angle, dtype=np.float64)
    out: FloatArray = (a + math.pi) % (2.0 * math.pi) - math.pi
    return out


# ----------------------------------------------------------------------------- forward kinematics


def fk_transform(theta: ArrayLike, arm: ArmParams) -> FloatArray:
    """Homogeneous transform T_0^4 of the end effector in the world frame, exactly eq. (1)."""
    t1, t2, t3, t4 = _theta4(theta)
    c1, s1 = math.cos(t1), math.sin(t1)
    c2, s2 = math.cos(t2), math.sin(t2)
    c23, s23 = math.cos(t2 + t3), math.sin(t2 + t3)
    c234, s234 = math.cos(t2 + t3 + t4), math.sin(t2 + t3 + t4)
    r = arm.a2 * c2 + arm.a3 * c23 + arm.a4 * c234
    y = arm.a2 * s2 + arm.a3 * s23 + arm.a4 * s234 + arm.d
    return np.array(
        [
            [c1 * c234, -c1 * s234, s1, r * c1],
            [s234, c234, 0.0, y],
            [-s1 * c234, s1 * s234, c1, -r * s1],
            [0.0, 0.0, 0.0, 1.0],
        ],
        dtype=np.float64,
    )


def fk(theta: ArrayLike, arm: ArmParams) -> tuple[FloatArray, float]:
    """End-effector position (m, world frame) and pitch Θ = θ2+θ3+θ4 (rad) per eq. (1)."""
    th = _theta4(theta)
    T = fk_transform(th, arm)
    return T[:3, 3].copy(), float(th[1] + th[2] + th[3])


def fk_batch(theta: ArrayLike, arm: ArmParams) -> tuple[FloatArray, FloatArray]:
    """Vectorised :func:`fk` over ``theta`` of shape [N, 4]: positions [N, 3] and pitches [N]."""
    th = _last4("theta", theta).reshape(-1, 4)
    t1 = th[:, 0]
    p2 = th[:, 1]
    p3 = p2 + th[:, 2]
    p4 = p3 + th[:, 3]
    r = arm.a2 * np.cos(p2) + arm.a3 * np.cos(p3) + arm.a4 * np.cos(p4)
    y = arm.d + arm.a2 * np.sin(p2) + arm.a3 * np.sin(p3) + arm.a4 * np.sin(p4)
    xyz = np.stack([r * np.cos(t1), y, -r * np.sin(t1)], axis=1)
    return xyz, p4


def joint_positions(theta: ArrayLike, arm: ArmParams) -> FloatArray:
    """World positions [5, 3] of the base (slew origin), shoulder, elbow, wrist and tool (m).

    These are the nodes 0..4 of the finite-element model: node 0 on the table at the slew
    axis, node 1 the shoulder at (0, d, 0), nodes 2..4 the elbow, wrist and end effector.
    """
    t1, t2, t3, t4 = _theta4(theta)
    c1, s1 = math.cos(t1), math.sin(t1)
    out = np.zeros((5, 3), dtype=np.float64)
    out[1] = (0.0, arm.d, 0.0)
    r = 0.0
    y = arm.d
    phi = 0.0
    for k, (a, dth) in enumerate(((arm.a2, t2), (arm.a3, t3), (arm.a4, t4)), start=2):
        phi += dth
        r += a * math.cos(phi)
        y += a * math.sin(phi)
        out[k] = (r * c1, y, -r * s1)
    return out


def joint_axes(theta: ArrayLike) -> FloatArray:
    """Return the unit axes [4, 3] of the four joints in the world frame (slew +Y, others [S1, 0, C1])."""
    t1 = float(_theta4(theta)[0])
    z = (math.sin(t1), 0.0, math.cos(t1))
    return np.array([(0.0, 1.0, 0.0), z, z, z], dtype=np.float64)


def jacobian(theta: ArrayLike, arm: ArmParams) -> FloatArray:
    """Geometric Jacobian [6, 4] of the tool frame in the world frame: rows [linear; angular].

    Column i is [z_i x (p_tool - p_i); z_i] with z_i the joint axis and p_i a point on it
    (origin for the slew, the shoulder/elbow/wrist for the others). This is pinocchio's
    ``LOCAL_WORLD_ALIGNED`` frame Jacobian of ``tool0``.
    """
    th = _theta4(theta)
    pts = joint_positions(th, arm)
    s1, c1 = math.sin(float(th[0])), math.cos(float(th[0]))
    px, _, pz = pts[4]
    J = np.zeros((6, 4), dtype=np.float64)
    J[:, 0] = (pz, 0.0, -px, 0.0, 1.0, 0.0)  # +Y x p
    for i in range(1, 4):
        dx, dy, dz = pts[4] - pts[i]
        # [S1, 0, C1] x (dx, dy, dz), written out (np.cross is slow on 3-vectors).
        J[:, i] = (-c1 * dy, c1 * dx - s1 * dz, s1 * dy, s1, 0.0, c1)
    return J


def task_jacobian(theta: ArrayLike, arm: ArmParams) -> FloatArray:
    """Jacobian [4, 4] of the task vector (x, y, z, Θ) with respect to θ."""
    J = np.empty((4, 4), dtype=np.float64)
    J[:3] = jacobian(theta, arm)[:3]
    J[3] = (0.0, 1.0, 1.0, 1.0)
    return J


def task_acceleration(theta: ArrayLike, theta_dot: ArrayLike, theta_ddot: ArrayLike,
                      arm: ArmParams) -> FloatArray:
    """Second time derivative of the task vector (x, y, z, Θ) for given joint motion.

    Differentiates eq. (1) twice analytically; with ``theta_ddot = 0`` it is J̇ θ̇, the
    term needed to turn task-space accelerations into joint accelerations.
    """
    th = _theta4(theta)
    w = _theta4(theta_dot)
    al = _theta4(theta_ddot)
    t1 = th[0]
    c1, s1 = math.cos(t1), math.sin(t1)
    r = rd = rdd = 0.0
    yd = ydd = 0.0
    phi = phid = phidd = 0.0
    for a, k in ((arm.a2, 1), (arm.a3, 2), (arm.a4, 3)):
        phi += th[k]
        phid += w[k]
        phidd += al[k]
        c, s = math.cos(phi), math.sin(phi)
        r += a * c
        rd += -a * s * phid
        rdd += -a * (c * phid**2 + s * phidd)
        yd += a * c * phid
        ydd += a * (-s * phid**2 + c * phidd)
    w1, a1 = w[0], al[0]
    xdd = rdd * c1 - 2.0 * rd * s1 * w1 - r * c1 * w1**2 - r * s1 * a1
    zdd = -rdd * s1 - 2.0 * rd * c1 * w1 + r * s1 * w1**2 - r * c1 * a1
    return np.array([xdd, ydd, zdd, phidd], dtype=np.float64)


# ----------------------------------------------------------------------------- vectorised forms


def joint_positions_batch(theta: ArrayLike, arm: ArmParams) -> FloatArray:
    """Vectorised :func:`joint_positions` over ``theta`` [N, 4]: positions [N, 5, 3] (m)."""
    th = _last4("theta", theta).reshape(-1, 4)
    n = th.shape[0]
    c1, s1 = np.cos(th[:, 0]), np.sin(th[:, 0])
    out = np.zeros((n, 5, 3), dtype=np.float64)
    out[:, 1, 1] = arm.d
    r = np.zeros(n)
    y = np.full(n, arm.d)
    phi = np.zeros(n)
    for k, a in ((2, arm.a2), (3, arm.a3), (4, arm.a4)):
        phi = phi + th[:, k - 1]
        r = r + a * np.cos(phi)
        y = y + a * np.sin(phi)
        out[:, k, 0] = r * c1
        out[:, k, 1] = y
        out[:, k, 2] = -r * s1
    return out


def jacobian_batch(theta: ArrayLike, arm: ArmParams) -> FloatArray:
    """Vectorised :func:`jacobian` over ``theta`` [N, 4]: Jacobians [N, 6, 4]."""
    th = _last4("theta", theta).reshape(-1, 4)
    n = th.shape[0]
    pts = joint_positions_batch(th, arm)
    axes = np.zeros((n, 4, 3), dtype=np.float64)
    axes[:, 0, 1] = 1.0
    axes[:, 1:, 0] = np.sin(th[:, 0])[:, None]
    axes[:, 1:, 2] = np.cos(th[:, 0])[:, None]
    lever = pts[:, 4:5, :] - pts[:, :4, :]
    J = np.empty((n, 6, 4), dtype=np.float64)
    J[:, :3, :] = np.cross(axes, lever).transpose(0, 2, 1)
    J[:, 3:, :] = axes.transpose(0, 2, 1)
    return J


def task_jacobian_batch(theta: ArrayLike, arm: ArmParams) -> FloatArray:
    """Vectorised :func:`task_jacobian` over ``theta`` [N, 4]: [N, 4, 4]."""
    J6 = jacobian_batch(theta, arm)
    J = np.empty((J6.shape[0], 4, 4), dtype=np.float64)
    J[:, :3] = J6[:, :3]
    J[:, 3] = (0.0, 1.0, 1.0, 1.0)
    return J


def task_acceleration_batch(theta: ArrayLike, theta_dot: ArrayLike, theta_ddot: ArrayLike,
                            arm: ArmParams) -> FloatArray:
    """Vectorised :func:`task_acceleration` over [N, 4] arrays: [N, 4] (x'', y'', z'', Θ'')."""
    th = _last4("theta", theta).reshape(-1, 4)
    w = _last4("theta_dot", theta_dot).reshape(-1, 4)
    al = _last4("theta_ddot", theta_ddot).reshape(-1, 4)
    c1, s1 = np.cos(th[:, 0]), np.sin(th[:, 0])
    n = th.shape[0]
    r, rd, rdd, ydd = np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n)
    phi, phid, phidd = np.zeros(n), np.zeros(n), np.zeros(n)
    for a, k in ((arm.a2, 1), (arm.a3, 2), (arm.a4, 3)):
        phi = phi + th[:, k]
        phid = phid + w[:, k]
        phidd = phidd + al[:, k]
        c, s = np.cos(phi), np.sin(phi)
        r = r + a * c
        rd = rd - a * s * phid
        rdd = rdd - a * (c * phid**2 + s * phidd)
        ydd = ydd + a * (-s * phid**2 + c * phidd)
    w1, a1 = w[:, 0], al[:, 0]
    xdd = rdd * c1 - 2.0 * rd * s1 * w1 - r * c1 * w1**2 - r * s1 * a1
    zdd = -rdd * s1 - 2.0 * rd * c1 * w1 + r * s1 * w1**2 - r * c1 * a1
    return np.stack([xdd, ydd, zdd, phidd], axis=1)


def ik_batch(xyz: ArrayLike, pitch: ArrayLike, arm: ArmParams, elbow: str = "up",
             slew_hint: float = 0.0) -> tuple[FloatArray, FloatArray]:
    """Vectorised :func:`ik` without limit checks: (θ [N, 4], out_of_reach [N]).

    ``out_of_reach`` is 0 where the target is reachable and the distance (m) of
    :class:`UnreachableError` where it is not; those rows of θ are NaN. Targets on the slew
    axis get θ1 = ``slew_hint``.
    """
    if elbow not in ELBOW_CHOICES:
        raise ValueError(f"elbow: must be one of {list(ELBOW_CHOICES)}, got {elbow!r}")
    p = np.asarray(xyz, dtype=np.float64).reshape(-1, 3)
    pit = np.broadcast_to(np.asarray(pitch, dtype=np.float64), (p.shape[0],))
    if not (np.all(np.isfinite(p)) and np.all(np.isfinite(pit))):
        raise ValueError("xyz, pitch: every target must be finite")
    x, y, z = p[:, 0], p[:, 1], p[:, 2]
    r = np.hypot(x, z)
    t1 = np.where(r < SLEW_SINGULAR_RADIUS, float(slew_hint), np.arctan2(-z, x))
    wr = r - arm.a4 * np.cos(pit)
    wy = y - arm.d - arm.a4 * np.sin(pit)
    rho = np.hypot(wr, wy)
    outer = arm.a2 + arm.a3
    inner = abs(arm.a2 - arm.a3)
    out_of_reach = np.where(rho > outer + REACH_TOLERANCE, rho - outer,
                            np.where(rho < inner - REACH_TOLERANCE, inner - rho, 0.0))
    c3 = np.clip((rho**2 - arm.a2**2 - arm.a3**2) / (2.0 * arm.a2 * arm.a3), -1.0, 1.0)
    s3 = np.sqrt(np.maximum(0.0, 1.0 - c3 * c3))
    if elbow == "up":
        s3 = -s3
    t3 = np.arctan2(s3, c3)
    t2 = np.arctan2(wy, wr) - np.arctan2(arm.a3 * s3, arm.a2 + arm.a3 * c3)
    t4 = pit - t2 - t3
    theta = wrap_angle(np.stack([t1, t2, t3, t4], axis=1))
    theta[out_of_reach > 0.0] = np.nan
    return theta, out_of_reach


# ----------------------------------------------------------------------------- limits


def limit_violation(theta: ArrayLike, arm: ArmParams) -> JointLimitError | None:
    """Return a :class:`JointLimitError` for the worst joint outside its limits, or None."""
    th = _theta4(theta)
    worst: JointLimitError | None = None
    for name, value, lim in zip(arm.joint_names, th, arm.limits):
        v = float(value)
        if v < lim.lower or v > lim.upper:
            side = "below its lower" if v < lim.lower else "above its upper"
            bound = lim.lower if v < lim.lower else lim.upper
            excess = abs(v - bound)
            err = JointLimitError(
                f"joint {name!r}: {math.degrees(v):.4f} deg is {math.degrees(excess):.4f} deg {side} "
                f"limit ({math.degrees(lim.lower):g} .. {math.degrees(lim.upper):g} deg)",
                joint=name, value=v, lower=lim.lower, upper=lim.upper,
            )
            if worst is None or err.excess > worst.excess:
                worst = err
    return worst


def check_limits(theta: ArrayLike, arm: ArmParams, context: str = "") -> None:
    """Raise :class:`JointLimitError` (naming the joint and the excess) unless θ is within limits."""
    err = limit_violation(theta, arm)
    if err is not None:
        if context:
            raise JointLimitError(f"{context}: {err}", err.joint, err.value, err.lower, err.upper)
        raise err


# ----------------------------------------------------------------------------- inverse kinematics


def ik(xyz: ArrayLike, pitch: float, arm: ArmParams, elbow: str = "up", *,
       slew_hint: float = 0.0, enforce_limits: bool = True) -> FloatArray:
    """Joint angles θ (rad) placing the end effector at ``xyz`` with pitch Θ = ``pitch`` (rad).

    Closed form: θ1 = atan2(-z, x) (or ``slew_hint`` on the slew axis, see the module
    docstring); in the arm plane the wrist point w = (r - a4 cos Θ, y - d - a4 sin Θ) gives
    cos θ3 = (|w|^2 - a2^2 - a3^2) / (2 a2 a3); θ3 <= 0 for ``elbow='up'``, >= 0 for ``'down'``;
    θ2 = atan2(w_y, w_r) - atan2(a3 sin θ3, a2 + a3 cos θ3); θ4 = Θ - θ2 - θ3. Angles are
    wrapped into [-pi, pi).

    Raises :class:`UnreachableError` (with ``distance_out_of_reach``) when the wrist point lies
    outside the annulus |a2 - a3| .. a2 + a3, and :class:`JointLimitError` when the solution
    breaks a joint limit (unless ``enforce_limits`` is False).
    """
    if elbow not in ELBOW_CHOICES:
        raise ValueError(f"elbow: must be one of {list(ELBOW_CHOICES)}, got {elbow!r}")
    p = np.asarray(xyz, dtype=np.float64)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise ValueError(f"xyz: expected 3 finite coordinates (m), got {np.asarray(xyz).tolist()!r}")
    pitch = float(pitch)
    if not math.isfinite(pitch):
        raise ValueError(f"pitch: must be finite, got {pitch!r}")
    x, y, z = (float(v) for v in p)
    r = math.hypot(x, z)
    t1 = float(slew_hint) if r < SLEW_SINGULAR_RADIUS else math.atan2(-z, x)
    wr = r - arm.a4 * math.cos(pitch)
    wy = y - arm.d - arm.a4 * math.sin(pitch)
    rho = math.hypot(wr, wy)
    outer = arm.a2 + arm.a3
    inner = abs(arm.a2 - arm.a3)
    target = (f"target ({x:g}, {y:g}, {z:g}) m with pitch {math.degrees(pitch):g} deg")
    if rho > outer + REACH_TOLERANCE:
        dist = rho - outer
        raise UnreachableError(
            f"{target} is out of reach by {dist:.6g} m: its wrist point is {rho:.6g} m from the "
            f"shoulder, the arm reaches at most a2 + a3 = {outer:.6g} m",
            distance_out_of_reach=dist, too_far=True,
        )
    if rho < inner - REACH_TOLERANCE:
        dist = inner - rho
        raise UnreachableError(
            f"{target} is out of reach by {dist:.6g} m: its wrist point is {rho:.6g} m from the "
            f"shoulder, closer than |a2 - a3| = {inner:.6g} m",
            distance_out_of_reach=dist, too_far=False,
        )
    c3 = (rho**2 - arm.a2**2 - arm.a3**2) / (2.0 * arm.a2 * arm.a3)
    c3 = min(1.0, max(-1.0, c3))
    s3 = math.sqrt(max(0.0, 1.0 - c3 * c3))
    if elbow == "up":
        s3 = -s3
    t3 = math.atan2(s3, c3)
    t2 = math.atan2(wy, wr) - math.atan2(arm.a3 * s3, arm.a2 + arm.a3 * c3)
    t4 = pitch - t2 - t3
    theta = wrap_angle(np.array([t1, t2, t3, t4], dtype=np.float64))
    if enforce_limits:
        check_limits(theta, arm, context=f"{target}, elbow {elbow}")
    return theta


def elbow_of(theta: ArrayLike) -> str:
    """Elbow branch of a configuration: ``'up'`` if θ3 <= 0 else ``'down'`` (see :func:`ik`)."""
    return "up" if float(_theta4(theta)[2]) <= 0.0 else "down"


# ----------------------------------------------------------------------------- motor coordinates


def motor_angles(theta: ArrayLike) -> FloatArray:
    """Absolute link angles q = [θ1, θ2, θ2+θ3, θ2+θ3+θ4] driven by the motors (docs/DESIGN.md §2).

    Linear, so it maps rates and accelerations too; vectorised over [..., 4].
    """
    th = _last4("theta", theta)
    q = th.copy()
    q[..., 2] = th[..., 1] + th[..., 2]
    q[..., 3] = th[..., 1] + th[..., 2] + th[..., 3]
    return q


def motor_rates(theta_dot: ArrayLike) -> FloatArray:
    """Rates q̇ (or q̈) of the motor angles for DH rates θ̇ (or θ̈); same map as :func:`motor_angles`."""
    return motor_angles(theta_dot)


def theta_from_motor_angles(q: ArrayLike) -> FloatArray:
    """Inverse of :func:`motor_angles`: θ = [q1, q2, q3-q2, q4-q3]; vectorised over [..., 4]."""
    qq = _last4("q", q)
    th = qq.copy()
    th[..., 2] = qq[..., 2] - qq[..., 1]
    th[..., 3] = qq[..., 3] - qq[..., 2]
    return th


def motor_torques(tau: ArrayLike) -> FloatArray:
    """Motor-side torques T_q = [τ1, τ2-τ3, τ3-τ4, τ4] from τ conjugate to θ (docs/DESIGN.md §2).

    By virtual work, τ = Gᵀ T_q with G = ∂q/∂θ, hence T_q = G⁻ᵀ τ. Vectorised over [..., 4].
    """
    t = _last4("tau", tau)
    out = t.copy()
    out[..., 1] = t[..., 1] - t[..., 2]
    out[..., 2] = t[..., 2] - t[..., 3]
    return out


def joint_torques_from_motor(torque_q: ArrayLike) -> FloatArray:
    """Inverse of :func:`motor_torques`: τ = [T1, T2+T3+T4, T3+T4, T4]; vectorised over [..., 4]."""
    tq = _last4("torque_q", torque_q)
    out = tq.copy()
    out[..., 1] = tq[..., 1] + tq[..., 2] + tq[..., 3]
    out[..., 2] = tq[..., 2] + tq[..., 3]
    return out


def degrees(values: Sequence[float] | FloatArray) -> list[float]:
    """Convert angles (rad) to a list of degrees, for messages and JSON."""
    return [math.degrees(float(v)) for v in values]
