"""The arm's frame tree in ROS conventions (REP 103) and the transforms of every link.

The paper's world frame (eq. (1), docs/DESIGN.md section 4) has Y up. REP 103 wants ``base_link``
with Z up, X forward. The installed URDF (:func:`arm_description.urdf.generate_urdf` with
``rep103=True``) therefore has the root ``base_link`` (Z up) and, through the fixed joint
``paper_world_mount``, the paper's frame as the named frame ``paper_world`` (Y up), rotated
by +90 deg about X: a point p given in ``paper_world`` is ``R_REP103 @ p`` in ``base_link``
(paper +Y -> +Z, paper +Z -> -Y, X unchanged). The kinematic chain of eq. (1) hangs off
``paper_world`` exactly as in the paper:

====================  ========  ==============  ==============  ===================  ==========
joint                 type      parent          child           origin (m)           axis
====================  ========  ==============  ==============  ===================  ==========
paper_world_mount     fixed     base_link       paper_world     0, rpy (pi/2, 0, 0)  --
slew                  revolute  paper_world     slew_link       (0, 0, 0)            +Y (θ1)
shoulder              revolute  slew_link       shoulder_link   (0, d, 0)            +Z (θ2)
elbow                 revolute  shoulder_link   elbow_link      (a2, 0, 0)           +Z (θ3)
wrist                 revolute  elbow_link      wrist_link      (a3, 0, 0)           +Z (θ4)
payload_mount         fixed     wrist_link      payload         (a4, 0, 0)           --
tool0_mount           fixed     payload         tool0           (0, 0, 0)            --
====================  ========  ==============  ==============  ===================  ==========

The joint variables are the DH angles θ of eq. (1) (what ``/joint_states`` carries), so the
composition ``base_link -> tool0`` equals ``R_REP103`` times eq. (1)'s T_0^4.

:func:`link_transforms` gives the moving transforms (what robot_state_publisher would put on
``/tf``) and :func:`static_transforms` the fixed ones (``/tf_static``), both as
:class:`Transform` records with quaternions (x, y, z, w). This module knows nothing of ROS.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .interfaces import JOINT_NAMES
from .params import ArmParams

FloatArray = NDArray[np.float64]

ROOT_FRAME = "base_link"
PAPER_FRAME = "paper_world"
TOOL_FRAME = "tool0"
#: roll of the fixed joint base_link -> paper_world (rad): +90 deg about X.
PAPER_FRAME_ROLL = math.pi / 2.0
#: rotation of paper_world in base_link (REP 103 Z up from the paper's Y up).
R_REP103: FloatArray = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]], dtype=np.float64)


@dataclass(frozen=True)
class JointSpec:
    """One joint of the URDF: ``origin`` (xyz in m, rpy in rad) in the parent, ``axis`` in the child."""

    name: str
    kind: str  # "revolute" or "fixed"
    parent: str
    child: str
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    axis: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Transform:
    """A parent -> child transform: the child's origin and orientation (x, y, z, w) in the parent."""

    parent: str
    child: str
    translation: tuple[float, float, float]
    rotation: tuple[float, float, float, float]

    def matrix(self) -> FloatArray:
        """Return the 4x4 homogeneous matrix of this transform."""
        out = np.eye(4, dtype=np.float64)
        out[:3, :3] = quaternion_matrix(self.rotation)
        out[:3, 3] = self.translation
        return out


def joint_tree(arm: ArmParams) -> tuple[JointSpec, ...]:
    """Return the joints of the REP 103 tree (table in the module docstring), root first."""
    return (
        JointSpec("paper_world_mount", "fixed", ROOT_FRAME, PAPER_FRAME, (0.0, 0.0, 0.0),
                  (PAPER_FRAME_ROLL, 0.0, 0.0)),
        JointSpec("slew", "revolute", PAPER_FRAME, "slew_link", (0.0, 0.0, 0.0), axis=(0.0, 1.0, 0.0)),
        JointSpec("shoulder", "revolute", "slew_link", "shoulder_link", (0.0, arm.d, 0.0),
                  axis=(0.0, 0.0, 1.0)),
        JointSpec("elbow", "revolute", "shoulder_link", "elbow_link", (arm.a2, 0.0, 0.0),
                  axis=(0.0, 0.0, 1.0)),
        JointSpec("wrist", "revolute", "elbow_link", "wrist_link", (arm.a3, 0.0, 0.0),
                  axis=(0.0, 0.0, 1.0)),
        JointSpec("payload_mount", "fixed", "wrist_link", "payload", (arm.a4, 0.0, 0.0)),
        JointSpec("tool0_mount", "fixed", "payload", TOOL_FRAME, (0.0, 0.0, 0.0)),
    )


def frame_names(arm: ArmParams) -> tuple[str, ...]:
    """Return every frame of the tree, root first."""
    return (ROOT_FRAME, *(j.child for j in joint_tree(arm)))


# ----------------------------------------------------------------------------- quaternions


def quaternion_from_rpy(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """Quaternion (x, y, z, w) of URDF's rpy: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr = math.cos(roll / 2.0), math.sin(roll / 2.0)
    cp, sp = math.cos(pitch / 2.0), math.sin(pitch / 2.0)
    cy, sy = math.cos(yaw / 2.0), math.sin(yaw / 2.0)
    return (sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy, cr * cp * cy + sr * sp * sy)


def quaternion_about_axis(axis: Sequence[float], angle: float) -> tuple[float, float, float, float]:
    """Quaternion (x, y, z, w) of a rotation by ``angle`` (rad) about the unit ``axis``."""
    s, c = math.sin(angle / 2.0), math.cos(angle / 2.0)
    return (float(axis[0]) * s, float(axis[1]) * s, float(axis[2]) * s, c)


def quaternion_multiply(a: Sequence[float], b: Sequence[float]) -> tuple[float, float, float, float]:
    """Hamilton product a * b of quaternions (x, y, z, w)."""
    ax, ay, az, aw = (float(v) for v in a)
    bx, by, bz, bw = (float(v) for v in b)
    return (aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz)


def quaternion_matrix(q: Sequence[float]) -> FloatArray:
    """Rotation matrix of the unit quaternion (x, y, z, w)."""
    x, y, z, w = (float(v) for v in q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ], dtype=np.float64)


# ----------------------------------------------------------------------------- transforms


def _joint_transform(j: JointSpec, angle: float) -> Transform:
    rot = quaternion_from_rpy(*j.rpy)
    if j.kind == "revolute":
        rot = quaternion_multiply(rot, quaternion_about_axis(j.axis, angle))
    return Transform(j.parent, j.child, j.xyz, rot)


def static_transforms(arm: ArmParams) -> list[Transform]:
    """Return the transforms of the fixed joints (constant; ``/tf_static``)."""
    return [_joint_transform(j, 0.0) for j in joint_tree(arm) if j.kind == "fixed"]


def link_transforms(theta: ArrayLike, arm: ArmParams,
                    names: Sequence[str] = JOINT_NAMES) -> list[Transform]:
    """Return the transforms of the four revolute joints at the DH angles ``theta`` (eq. (1)).

    ``theta`` holds one angle (rad) per name of ``names`` (a JointState's order, any
    permutation of slew, shoulder, elbow, wrist). Raises ``ValueError`` naming the problem for a
    missing joint, a length mismatch or a non-finite angle.
    """
    values = np.asarray(theta, dtype=np.float64).reshape(-1)
    if len(values) != len(names):
        raise ValueError(f"theta: {len(values)} angles for {len(names)} joint names")
    by_name = dict(zip(names, values.tolist()))
    missing = [n for n in JOINT_NAMES if n not in by_name]
    if missing:
        raise ValueError(f"joint names: {', '.join(missing)} missing (got {list(names)})")
    bad = [n for n in JOINT_NAMES if not math.isfinite(by_name[n])]
    if bad:
        raise ValueError(f"theta: non-finite angle of {', '.join(bad)}")
    return [_joint_transform(j, by_name[j.name]) for j in joint_tree(arm) if j.kind == "revolute"]


def chain_matrix(transforms: Sequence[Transform], child: str, root: str = ROOT_FRAME) -> FloatArray:
    """Compose ``transforms`` (a tree) from ``root`` down to ``child``: the 4x4 pose of child in root."""
    by_child = {t.child: t for t in transforms}
    out = np.eye(4, dtype=np.float64)
    frame = child
    while frame != root:
        t = by_child.get(frame)
        if t is None:
            raise ValueError(f"frame {frame!r} has no parent transform on the way to {root!r}")
        out = t.matrix() @ out
        frame = t.parent
    return out
