"""URDF of the arm, generated from :class:`~arm_description.params.ArmParams`.

Frames follow docs/DESIGN.md section 4 and eq. (1): the world (``base_link``) has Y up; the slew
joint turns about +Y; the shoulder sits at (0, d, 0); the shoulder, elbow and wrist axes are the
link frames' z axes, which are [sin th1, 0, cos th1] in the world. Each link frame has x along
the link, so link i's COM is at (a_ci, 0, 0) and its inertia is diag(I_x, I_y, I_z) about the
COM. The payload is a point mass in a fixed child ``payload`` at (a4, 0, 0) of the wrist link;
``tool0`` is the end-effector frame of eq. (1).

URDF has no gravity direction: engines loading this file must set gravity to (0, -g, 0).

``generate_urdf(arm, rep103=True)`` is the ROS form, installed as
``share/arm_description/urdf/armlab_arm.urdf`` (:data:`INSTALLED_URDF`; setup.py regenerates it at
build time): REP 103 ``base_link`` with Z up (gravity (0, 0, -g)) as the root, the paper's Y-up
frame as the named frame ``paper_world`` below it (fixed joint ``paper_world_mount``, +90 deg
about X; :mod:`arm_description.frames`), simple visuals, and the same chain from ``paper_world``
on. The default (``rep103=False``) is the paper's Y-up model the dynamics checks load.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path

from .frames import PAPER_FRAME, PAPER_FRAME_ROLL, ROOT_FRAME
from .params import ArmParams, JointLimit, Link

#: where the ROS form is installed, relative to the package's share directory
INSTALLED_URDF = "urdf/armlab_arm.urdf"


def _inertial(mass: float, xyz: tuple[float, float, float], ixx: float, iyy: float, izz: float) -> str:
    return (
        "    <inertial>\n"
        f'      <origin xyz="{xyz[0]!r} {xyz[1]!r} {xyz[2]!r}" rpy="0 0 0"/>\n'
        f'      <mass value="{mass!r}"/>\n'
        f'      <inertia ixx="{ixx!r}" ixy="0" ixz="0" iyy="{iyy!r}" iyz="0" izz="{izz!r}"/>\n'
        "    </inertial>\n"
    )


def _link(name: str, inertial: str, length: float = 0.0) -> str:
    visual = ""
    if length > 0.0:
        visual = (
            "    <visual>\n"
            f'      <origin xyz="{length / 2!r} 0 0" rpy="0 1.5707963267948966 0"/>\n'
            f'      <geometry><cylinder radius="0.015" length="{length!r}"/></geometry>\n'
            "    </visual>\n"
        )
    return f'  <link name="{name}">\n{inertial}{visual}  </link>\n'


def _joint(name: str, parent: str, child: str, xyz: tuple[float, float, float],
           axis: tuple[int, int, int], limit: JointLimit, effort: float) -> str:
    return (
        f'  <joint name="{name}" type="revolute">\n'
        f'    <parent link="{parent}"/>\n'
        f'    <child link="{child}"/>\n'
        f'    <origin xyz="{xyz[0]!r} {xyz[1]!r} {xyz[2]!r}" rpy="0 0 0"/>\n'
        f'    <axis xyz="{axis[0]} {axis[1]} {axis[2]}"/>\n'
        f'    <limit lower="{limit.lower!r}" upper="{limit.upper!r}" '
        f'velocity="{limit.velocity!r}" effort="{effort!r}"/>\n'
        "  </joint>\n"
    )


def link_names() -> tuple[str, ...]:
    """Names of the four moving links in joint order."""
    return ("slew_link", "shoulder_link", "elbow_link", "wrist_link")


def _column_visual(height: float) -> str:
    return (
        "    <visual>\n"
        f'      <origin xyz="0 {height / 2!r} 0" rpy="{PAPER_FRAME_ROLL!r} 0 0"/>\n'
        f'      <geometry><cylinder radius="0.03" length="{height!r}"/></geometry>\n'
        "    </visual>\n"
    )


def generate_urdf(arm: ArmParams, *, rep103: bool = False) -> str:
    """Return the URDF XML text of ``arm`` (masses, COMs, inertias, payload, axes).

    ``rep103=True``: the installed ROS form (root ``base_link`` Z up, the paper's frame as
    ``paper_world``; module docstring). Otherwise the paper's Y-up model rooted at ``base_link``.
    """
    slew, shoulder, elbow, wrist = arm.links
    names = link_names()
    lim = arm.limits
    # Rough stall torque at the joint for the URDF effort field: gain * V_s.
    effort = [m.gain * arm.supply_voltage for m in arm.motors]

    def link_inertial(link: Link) -> str:
        return _inertial(link.mass, (link.com, 0.0, 0.0), link.inertia.x, link.inertia.y, link.inertia.z)

    slew_inertial = _inertial(slew.mass, (0.0, arm.slew_com_height, 0.0),
                              slew.inertia.x, slew.inertia.y, slew.inertia.z)
    if rep103:
        head = [
            "<!-- REP 103: base_link has Z up, gravity (0, 0, -g); the paper's Y-up world frame is "
            f"{PAPER_FRAME} (+90 deg about X). -->\n",
            '<robot name="armlab_arm">\n',
            f'  <link name="{ROOT_FRAME}"/>\n',
            f'  <link name="{PAPER_FRAME}"/>\n',
            '  <joint name="paper_world_mount" type="fixed">\n'
            f'    <parent link="{ROOT_FRAME}"/>\n    <child link="{PAPER_FRAME}"/>\n'
            f'    <origin xyz="0 0 0" rpy="{PAPER_FRAME_ROLL!r} 0 0"/>\n  </joint>\n',
            _link(names[0], slew_inertial + _column_visual(arm.d)),
        ]
        slew_parent = PAPER_FRAME
    else:
        head = [
            "<!-- World frame: Y up; gravity is (0, -g, 0). -->\n",
            '<robot name="armlab_arm">\n',
            '  <link name="base_link"/>\n',
            _link(names[0], slew_inertial),
        ]
        slew_parent = "base_link"
    parts = [
        '<?xml version="1.0"?>\n',
        "<!-- Generated by arm_description.urdf from config/arm.yaml; do not edit by hand. -->\n",
        *head,
        _joint("slew", slew_parent, names[0], (0.0, 0.0, 0.0), (0, 1, 0), lim[0], effort[0]),
        _link(names[1], link_inertial(shoulder), arm.a2),
        _joint("shoulder", names[0], names[1], (0.0, arm.d, 0.0), (0, 0, 1), lim[1], effort[1]),
        _link(names[2], link_inertial(elbow), arm.a3),
        _joint("elbow", names[1], names[2], (arm.a2, 0.0, 0.0), (0, 0, 1), lim[2], effort[2]),
        _link(names[3], link_inertial(wrist), arm.a4),
        _joint("wrist", names[2], names[3], (arm.a3, 0.0, 0.0), (0, 0, 1), lim[3], effort[3]),
        _link("payload", _inertial(arm.payload_mass, (0.0, 0.0, 0.0), 0.0, 0.0, 0.0)),
        '  <joint name="payload_mount" type="fixed">\n'
        f'    <parent link="{names[3]}"/>\n    <child link="payload"/>\n'
        f'    <origin xyz="{arm.a4!r} 0 0" rpy="0 0 0"/>\n  </joint>\n',
        '  <link name="tool0"/>\n',
        '  <joint name="tool0_mount" type="fixed">\n'
        '    <parent link="payload"/>\n    <child link="tool0"/>\n'
        '    <origin xyz="0 0 0" rpy="0 0 0"/>\n  </joint>\n',
        "</robot>\n",
    ]
    return "".join(parts)


def installed_urdf_path(env: Mapping[str, str] | None = None) -> Path | None:
    """``<prefix>/share/arm_description/`` + :data:`INSTALLED_URDF` of the first ament prefix that has it."""
    env = os.environ if env is None else env
    for prefix in env.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if prefix:
            cand = Path(prefix) / "share" / "arm_description" / INSTALLED_URDF
            if cand.is_file():
                return cand
    return None


def robot_description(path: str | os.PathLike[str] | None = None,
                      env: Mapping[str, str] | None = None) -> tuple[str, str]:
    """Return ``(urdf_text, where_from)``: ``path`` if given, else the installed URDF, else generated.

    Raises ``ValueError`` naming the file when ``path`` cannot be read or is not a URDF.
    """
    if path is not None and str(path):
        p = Path(path)
        try:
            text = p.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise ValueError(f"urdf_file {p}: cannot be read ({exc})") from None
        if "<robot" not in text:
            raise ValueError(f"urdf_file {p}: not a URDF (no <robot> element)")
        return text, str(p)
    found = installed_urdf_path(env)
    if found is not None:
        return found.read_text(encoding="utf-8"), str(found)
    from .params import load_arm

    return generate_urdf(load_arm(), rep103=True), "generated from config/arm.yaml (not installed)"
