"""Typed, validated parameters of the arm (one YAML file, ``config/arm.yaml``).

Every number of the paper lives in that file: the link data of section 6, Table 1 as printed
plus the corrected torque constants (K_m = K_b, docs/DESIGN.md section 4), the supply voltage V_s,
the sample time, joint names, limits and the DH table of section 3 / eq. (1).

:func:`load_arm` reads the file into frozen dataclasses. A missing, mistyped, non-finite or
physically impossible value raises :class:`ParameterError` whose message names the key path
and the offending value, e.g. ``links.elbow.mass: must be > 0, got -1.29``.

This module knows nothing of ROS.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

from .yamlload import safe_yaml

JOINT_NAMES: tuple[str, ...] = ("slew", "shoulder", "elbow", "wrist")
FORMAT = "armlab-arm/1"
TORQUE_CONSTANT_CHOICES = ("printed", "corrected")


class ParameterError(ValueError):
    """A parameter file is malformed; the message names the key and the value."""


@dataclass(frozen=True)
class Inertia:
    """Principal inertias about the COM in the link frame (kg m^2)."""

    x: float
    y: float
    z: float


@dataclass(frozen=True)
class Link:
    """One link's inertial data (section 6)."""

    name: str
    mass: float
    com: float  # distance of the COM along the link from its proximal joint, m
    inertia: Inertia


@dataclass(frozen=True)
class JointLimit:
    """Position limits (rad) and speed limit (rad/s) of one DH joint angle."""

    lower: float
    upper: float
    velocity: float


@dataclass(frozen=True)
class Motor:
    """One geared DC motor, Table 1; ``K_m`` is the constant in use (printed or corrected)."""

    J_m: float  # rotor inertia, kg m^2 (Table 1 prints g cm^2)
    B_m: float  # viscous damping, N m s/rad
    R: float  # armature resistance, ohm
    K_m: float  # torque constant in use, N m/A
    K_m_printed: float  # as Table 1 prints it
    K_b: float  # back-emf constant, V s/rad
    r: float  # gear ratio motor speed / joint speed

    @property
    def armature(self) -> float:
        """Reflected rotor inertia J_m r^2 (kg m^2), the q'' coefficient of eq. (19)."""
        return self.J_m * self.r**2

    @property
    def damping(self) -> float:
        """Reflected damping r^2 (B_m + K_b K_m / R) (N m s/rad), the q' coefficient of eq. (19)."""
        return (self.B_m + self.K_b * self.K_m / self.R) * self.r**2

    @property
    def gain(self) -> float:
        """Torque per volt at the joint (K_m / R) r (N m/V), the denominator of eq. (19)."""
        return self.K_m / self.R * self.r


@dataclass(frozen=True)
class DHRow:
    """One row of the DH table (alpha in rad)."""

    joint: str
    alpha: float
    a: float
    d: float


@dataclass(frozen=True)
class ArmParams:
    """All parameters of the arm. Lists are in joint order (slew, shoulder, elbow, wrist)."""

    joint_names: tuple[str, ...]
    sample_time: float
    gravity: float
    d: float
    a2: float
    a3: float
    a4: float
    base_rotation_x: float
    dh: tuple[DHRow, ...]
    links: tuple[Link, ...]
    slew_com_height: float
    payload_mass: float
    limits: tuple[JointLimit, ...]
    torque_constant: str  # "printed" or "corrected"
    supply_voltage: float
    motors: tuple[Motor, ...]
    source: str = "<dict>"

    @property
    def link_lengths(self) -> tuple[float, float, float]:
        """(a2, a3, a4) in m."""
        return (self.a2, self.a3, self.a4)

    def with_torque_constant(self, choice: str) -> ArmParams:
        """Return a copy using the ``printed`` or ``corrected`` K_m (K_m = K_b)."""
        if choice not in TORQUE_CONSTANT_CHOICES:
            raise ParameterError(
                f"motors.torque_constant: must be one of {TORQUE_CONSTANT_CHOICES}, got {choice!r}"
            )
        motors = tuple(
            replace(m, K_m=(m.K_m_printed if choice == "printed" else m.K_b)) for m in self.motors
        )
        return replace(self, torque_constant=choice, motors=motors)

    def with_supply_voltage(self, volts: float) -> ArmParams:
        """Return a copy with another supply voltage V_s."""
        return replace(self, supply_voltage=_positive("motors.supply_voltage", volts))

    def with_payload(self, mass: float) -> ArmParams:
        """Return a copy with another payload mass (kg, >= 0)."""
        return replace(self, payload_mass=_nonnegative("payload.mass", mass))


# ----------------------------------------------------------------------------- validation helpers


def _get(node: Any, key: str, path: str) -> Any:
    if not isinstance(node, Mapping):
        raise ParameterError(f"{path or '<top>'}: must be a mapping, got {node!r}")
    if key not in node:
        full = f"{path}.{key}" if path else key
        raise ParameterError(f"{full}: missing")
    return node[key]


def _number(path: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f"{path}: must be a number, got {value!r}")
    out = float(value)
    if not math.isfinite(out):
        raise ParameterError(f"{path}: must be finite, got {value!r}")
    return out


def _positive(path: str, value: Any) -> float:
    out = _number(path, value)
    if out <= 0.0:
        raise ParameterError(f"{path}: must be > 0, got {value!r}")
    return out


def _nonnegative(path: str, value: Any) -> float:
    out = _number(path, value)
    if out < 0.0:
        raise ParameterError(f"{path}: must be >= 0, got {value!r}")
    return out


def _field(node: Any, key: str, path: str, kind: str = "number") -> float:
    full = f"{path}.{key}" if path else key
    value = _get(node, key, path)
    if kind == "positive":
        return _positive(full, value)
    if kind == "nonnegative":
        return _nonnegative(full, value)
    return _number(full, value)


def _per_joint(node: Any, path: str, names: tuple[str, ...]) -> list[tuple[str, Any]]:
    if not isinstance(node, Mapping):
        raise ParameterError(f"{path}: must be a mapping of joint name to values, got {node!r}")
    unknown = sorted(set(map(str, node)) - set(names))
    if unknown:
        raise ParameterError(f"{path}: unknown joint(s) {unknown}, expected {list(names)}")
    return [(name, _get(node, name, path)) for name in names]


# ----------------------------------------------------------------------------- parsing


def parse_arm(data: Any, source: str = "<dict>") -> ArmParams:
    """Validate a parsed YAML document and build :class:`ArmParams`."""
    if not isinstance(data, Mapping):
        raise ParameterError(f"<top>: the arm file must be a mapping, got {type(data).__name__}")
    fmt = data.get("format", FORMAT)
    if fmt != FORMAT:
        raise ParameterError(f"format: expected {FORMAT!r}, got {fmt!r}")

    names_raw = _get(data, "joint_names", "")
    if not isinstance(names_raw, list) or tuple(names_raw) != JOINT_NAMES:
        raise ParameterError(f"joint_names: must be {list(JOINT_NAMES)}, got {names_raw!r}")
    names = JOINT_NAMES

    sample_time = _field(data, "sample_time", "", "positive")
    gravity = _field(data, "gravity", "", "nonnegative")

    geo = _get(data, "geometry", "")
    d = _field(geo, "d", "geometry", "positive")
    a2 = _field(geo, "a2", "geometry", "positive")
    a3 = _field(geo, "a3", "geometry", "positive")
    a4 = _field(geo, "a4", "geometry", "positive")

    dh_node = _get(data, "dh", "")
    base_rot = math.radians(_field(dh_node, "base_rotation_x_deg", "dh"))
    rows_raw = _get(dh_node, "rows", "dh")
    if not isinstance(rows_raw, list) or len(rows_raw) != len(names):
        raise ParameterError(f"dh.rows: must be a list of {len(names)} rows, got {rows_raw!r}")
    rows = []
    for i, (row, name) in enumerate(zip(rows_raw, names)):
        p = f"dh.rows[{i}]"
        joint = _get(row, "joint", p)
        if joint != name:
            raise ParameterError(f"{p}.joint: expected {name!r}, got {joint!r}")
        rows.append(
            DHRow(
                joint=name,
                alpha=math.radians(_field(row, "alpha_deg", p)),
                a=_field(row, "a", p, "nonnegative"),
                d=_field(row, "d", p, "nonnegative"),
            )
        )
    # The DH table must agree with the geometry block (one source of truth, checked).
    expect = [(math.pi / 2, 0.0, d), (0.0, a2, 0.0), (0.0, a3, 0.0), (0.0, a4, 0.0)]
    for i, (row, (alpha, a, dd)) in enumerate(zip(rows, expect)):
        if abs(row.alpha - alpha) > 1e-12 or abs(row.a - a) > 1e-12 or abs(row.d - dd) > 1e-12:
            raise ParameterError(
                f"dh.rows[{i}]: (alpha_deg, a, d) = ({math.degrees(row.alpha):g}, {row.a:g}, "
                f"{row.d:g}) disagrees with geometry (expected ({math.degrees(alpha):g}, {a:g}, {dd:g}))"
            )

    links = []
    lengths = {"slew": d, "shoulder": a2, "elbow": a3, "wrist": a4}
    slew_com_height = d / 2
    for name, node in _per_joint(_get(data, "links", ""), "links", names):
        p = f"links.{name}"
        mass = _field(node, "mass", p, "positive")
        com = _field(node, "com", p, "nonnegative")
        if name != "slew" and com > lengths[name]:
            raise ParameterError(
                f"{p}.com: must lie on the link (0..{lengths[name]:g} m), got {node['com']!r}"
            )
        inode = _get(node, "inertia", p)
        ix = _field(inode, "x", f"{p}.inertia", "positive")
        iy = _field(inode, "y", f"{p}.inertia", "positive")
        iz = _field(inode, "z", f"{p}.inertia", "positive")
        # Principal moments of a physical body obey the triangle inequality.
        for a_, b_, c_, label in ((ix, iy, iz, "x"), (iy, iz, ix, "y"), (iz, ix, iy, "z")):
            if a_ > b_ + c_ * (1 + 1e-9):
                raise ParameterError(
                    f"{p}.inertia.{label}: {a_!r} exceeds the sum of the other two "
                    f"({b_!r} + {c_!r}); no physical body has these moments"
                )
        if name == "slew" and "com_height" in node:
            slew_com_height = _field(node, "com_height", p, "nonnegative")
        links.append(Link(name=name, mass=mass, com=com, inertia=Inertia(ix, iy, iz)))

    payload_mass = _field(_get(data, "payload", ""), "mass", "payload", "nonnegative")

    limits = []
    for name, node in _per_joint(_get(data, "limits", ""), "limits", names):
        p = f"limits.{name}"
        lo = _field(node, "lower_deg", p)
        hi = _field(node, "upper_deg", p)
        if not lo < hi:
            raise ParameterError(f"{p}: lower_deg ({lo:g}) must be < upper_deg ({hi:g})")
        if lo < -360.0 or hi > 360.0:
            raise ParameterError(f"{p}: limits must lie within +-360 deg, got [{lo:g}, {hi:g}]")
        vel = _field(node, "velocity_deg_s", p, "positive")
        limits.append(JointLimit(math.radians(lo), math.radians(hi), math.radians(vel)))

    mnode = _get(data, "motors", "")
    choice = _get(mnode, "torque_constant", "motors")
    if choice not in TORQUE_CONSTANT_CHOICES:
        raise ParameterError(
            f"motors.torque_constant: must be one of {list(TORQUE_CONSTANT_CHOICES)}, got {choice!r}"
        )
    vs = _field(mnode, "supply_voltage", "motors", "positive")
    motors = []
    for name, node in _per_joint(_get(mnode, "joints", "motors"), "motors.joints", names):
        p = f"motors.joints.{name}"
        kmp = _field(node, "K_m_printed", p, "positive")
        kb = _field(node, "K_b", p, "positive")
        motors.append(
            Motor(
                J_m=_field(node, "J_m_gcm2", p, "positive") * 1e-7,
                B_m=_field(node, "B_m", p, "nonnegative"),
                R=_field(node, "R", p, "positive"),
                K_m=kmp if choice == "printed" else kb,
                K_m_printed=kmp,
                K_b=kb,
                r=_field(node, "r", p, "positive"),
            )
        )

    return ArmParams(
        joint_names=names,
        sample_time=sample_time,
        gravity=gravity,
        d=d,
        a2=a2,
        a3=a3,
        a4=a4,
        base_rotation_x=base_rot,
        dh=tuple(rows),
        links=tuple(links),
        slew_com_height=slew_com_height,
        payload_mass=payload_mass,
        limits=tuple(limits),
        torque_constant=str(choice),
        supply_voltage=vs,
        motors=tuple(motors),
        source=source,
    )


def default_arm_path() -> Path:
    """Path of the arm file shipped inside the package."""
    return Path(str(resources.files("arm_description") / "config" / "arm.yaml"))


def load_arm(path: str | Path | None = None) -> ArmParams:
    """Load and validate an arm file (default: the shipped ``config/arm.yaml``)."""
    p = Path(path) if path is not None else default_arm_path()
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ParameterError(f"arm file not found: {p}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ParameterError(f"arm file {p} cannot be read: {exc}") from None
    try:
        data = safe_yaml(text)
    except yaml.YAMLError as exc:
        raise ParameterError(f"arm file {p} is not valid YAML: {exc}") from None
    try:
        return parse_arm(data, source=str(p))
    except ParameterError as exc:
        raise ParameterError(f"{p}: {exc}") from None
