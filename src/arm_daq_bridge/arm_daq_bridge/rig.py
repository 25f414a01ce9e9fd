"""The simulated rig: the arm as it really is, drawn from a spec of deviations and a seed.

The FE model and the feedforward use the nominal ``arm.yaml`` (the arm as drawn, section 6 of the
paper and Table 1). A lab arm differs from its drawing: cables, screws and brackets add mass and
move the centres of mass, the payload is not exactly 0.5 kg, two motors of one type differ by a few
per cent in K_m = K_b and R, gearboxes and belts add friction (viscous and Coulomb) and backlash
beyond the motor's own B_m, the elbow and wrist belts stretch, drivers and brakes lag and the pots
are noisy. A **rig spec** (YAML, ``format: armlab-rig/1``, every key documented in
``config/rig_default.yaml`` and docs/DAQ.md) gives each deviation as a fixed value or a range
``[lo, hi]``; :func:`make_rig` draws a concrete :class:`Rig` from it with a seed (uniform within
each range, one independent stream per key so adding a key changes no other draw).

``nominal`` is the arm as drawn and today's tuned plant knobs: the physics plant built from it is
the FE model (MuJoCo's inverse dynamics equal the FEM's input u, tested), the self-check.

Where each deviation enters (the plant, :mod:`arm_daq_bridge.sim_physics`): the rig's arm replaces
``arm.yaml`` in the MJCF (masses, COMs, inertias, payload mass and offset, the motor constants in
eq. (18)-(19): armature J_m r², damping (B_m + K_b K_m / R) r², gain (K_m / R) r); the transmission
between each motor and its absolute link angle q (docs/DESIGN.md section 2) becomes a spring-damper with
a dead band (backlash) when ``stiffness`` is finite; viscous and Coulomb friction act on the motor
side; the driver and brake lags, the dead zone and the pots are as in :mod:`arm_daq_bridge.simcommon`.

ROS-free; :func:`load_run_rig` reads a run's recorded rig (``<run>/rig.yaml``) back for the report.
"""

from __future__ import annotations

import hashlib
import math
import zlib
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from arm_description.params import ArmParams, Inertia, Link
from arm_description.yamlload import safe_yaml

JOINTS: tuple[str, ...] = ("slew", "shoulder", "elbow", "wrist")
SPEC_FORMAT = "armlab-rig/1"
CONCRETE_FORMAT = "armlab-rig-concrete/1"
#: the rig file name inside a run directory (written by ``graph`` and ``identify``)
RUN_RIG_FILE = "rig.yaml"
#: the rig seed of ``graph``/``make run``/``identify`` unless ``--rig-seed`` says otherwise
DEFAULT_RIG_SEED = 1
#: rig names that need no file: ``nominal`` (the arm as drawn) and ``default`` (the shipped spec)
RIG_NAMES = ("nominal", "default")

# The nominal plant knobs (tuned to Table 2, docs/DAQ.md); sim_physics_mjcf.PhysicsConfig uses these.
NOMINAL_COULOMB: tuple[float, ...] = (0.2, 0.3, 0.02, 0.02)
NOMINAL_DEAD_ZONE: tuple[float, ...] = (1.0, 1.0, 0.3, 0.5)
NOMINAL_DRIVER_TAU: tuple[float, ...] = (0.15, 0.0, 0.0, 0.05)
NOMINAL_INPUT_DELAY: tuple[int, ...] = (0, 2, 0, 0)
NOMINAL_POT_NOISE = 0.0007
NOMINAL_POT_BITS = 12


class RigError(ValueError):
    """A rig spec is malformed; the message names the file, the key and the value."""


@dataclass(frozen=True)
class _Key:
    """One spec key: where it lives, whether it is per joint, its nominal value and its bounds."""

    section: str
    name: str
    per_joint: bool
    nominal: tuple[float | None, ...]
    minimum: float | None = None      # inclusive lower bound
    below: float | None = None        # exclusive upper bound
    positive: bool = False            # strictly > 0
    integer: bool = False             # whole numbers, fixed (no range)
    nullable: bool = False            # null allowed (stiffness: rigid)
    unit: str = ""

    @property
    def path(self) -> str:
        return f"{self.section}.{self.name}"


def _pj(v: float | None) -> tuple[float | None, ...]:
    return (v, v, v, v)


#: every key of a rig spec, in the order it is drawn and written (docs/DAQ.md documents each)
SCHEMA: tuple[_Key, ...] = (
    _Key("links", "mass_factor", True, _pj(1.0), positive=True, unit="x nominal mass"),
    _Key("links", "com_factor", True, _pj(1.0), minimum=0.0, unit="x nominal COM distance"),
    _Key("links", "inertia_factor", True, _pj(1.0), positive=True, unit="x nominal inertia (all axes)"),
    _Key("payload", "mass", False, (None,), minimum=0.0, unit="kg (null: the arm file's)"),
    _Key("payload", "offset", False, (0.0,), unit="m along the wrist beyond a4"),
    _Key("motors", "K_factor", True, _pj(1.0), positive=True, unit="x nominal K_m = K_b"),
    _Key("motors", "R_factor", True, _pj(1.0), positive=True, unit="x nominal R"),
    _Key("transmission", "viscous", True, _pj(0.0), minimum=0.0, unit="N m s/rad at the joint"),
    _Key("transmission", "coulomb", True, tuple(NOMINAL_COULOMB), minimum=0.0, unit="N m at the joint"),
    _Key("transmission", "backlash_deg", True, _pj(0.0), minimum=0.0, unit="deg (total dead band)"),
    _Key("transmission", "stiffness", True, _pj(None), positive=True, nullable=True,
         unit="N m/rad at the joint (null: rigid)"),
    _Key("transmission", "damping", True, _pj(0.0), minimum=0.0, unit="N m s/rad across the spring"),
    _Key("driver", "dead_zone", True, tuple(NOMINAL_DEAD_ZONE), minimum=0.0, below=100.0, unit="u"),
    _Key("driver", "tau", True, tuple(NOMINAL_DRIVER_TAU), minimum=0.0, unit="s"),
    _Key("driver", "input_delay", True, tuple(float(v) for v in NOMINAL_INPUT_DELAY), minimum=0.0,
         integer=True, unit="samples"),
    _Key("driver", "brake_engage", True, _pj(0.0), minimum=0.0, unit="s"),
    _Key("driver", "brake_release", True, _pj(0.0), minimum=0.0, unit="s"),
    _Key("pot", "noise_volts", False, (NOMINAL_POT_NOISE,), minimum=0.0, unit="V (sigma)"),
    _Key("pot", "bits", False, (float(NOMINAL_POT_BITS),), minimum=0.0, integer=True, unit="ADC bits"),
)
_SECTIONS = tuple(dict.fromkeys(k.section for k in SCHEMA))

#: a value as written in a spec: fixed (lo == hi), a range, or None (nullable keys only)
Bounds = tuple[float, float] | None


@dataclass(frozen=True)
class RigSpec:
    """A parsed rig spec: bounds per key path (``section.name`` or ``section.name.joint``)."""

    name: str
    source: str
    bounds: dict[str, Bounds]
    description: str = ""

    def digest(self) -> str:
        """Return a short digest of the bounds (identifies the spec in the concrete rig)."""
        text = yaml.safe_dump({k: (list(v) if v is not None else None) for k, v in self.bounds.items()},
                              sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class Rig:
    """A concrete rig: the true arm and every plant parameter (per joint in joint order)."""

    name: str
    seed: int
    source: str
    arm: ArmParams
    payload_offset: float
    viscous: tuple[float, ...]
    coulomb: tuple[float, ...]
    backlash: tuple[float, ...]          # rad, total dead band at the joint
    stiffness: tuple[float, ...]         # N m/rad; math.inf = rigid
    damping: tuple[float, ...]
    dead_zone: tuple[float, ...]
    driver_tau: tuple[float, ...]
    input_delay: tuple[int, ...]
    brake_engage: tuple[float, ...]
    brake_release: tuple[float, ...]
    pot_noise_volts: float
    pot_bits: int
    draws: dict[str, float | None] = field(default_factory=dict)
    spec_digest: str = ""

    @property
    def compliant(self) -> bool:
        """Tell whether any transmission has a finite stiffness (motor and link separate bodies)."""
        return any(math.isfinite(k) for k in self.stiffness)

    def to_dict(self) -> dict[str, Any]:
        """Return the concrete rig as plain data (the layout of ``rig.yaml``, docs/DAQ.md)."""
        a = self.arm

        def fl(v: tuple[float, ...]) -> list[float]:
            return [float(x) for x in v]

        return {
            "format": CONCRETE_FORMAT, "name": self.name, "seed": int(self.seed), "spec": self.source,
            "spec_digest": self.spec_digest, "joints": list(JOINTS),
            "deviations": {k: (None if v is None else float(v)) for k, v in self.draws.items()},
            "arm": {
                "links": {lk.name: {"mass": lk.mass, "com": lk.com,
                                    "inertia": {"x": lk.inertia.x, "y": lk.inertia.y, "z": lk.inertia.z}}
                          for lk in a.links},
                "payload": {"mass": a.payload_mass, "offset": float(self.payload_offset)},
                "motors": {n: {"J_m": m.J_m, "B_m": m.B_m, "R": m.R, "K_m": m.K_m, "K_b": m.K_b, "r": m.r}
                           for n, m in zip(JOINTS, a.motors)},
                "torque_constant": a.torque_constant, "supply_voltage": a.supply_voltage,
            },
            "plant": {
                "viscous": fl(self.viscous), "coulomb": fl(self.coulomb),
                "backlash_deg": [math.degrees(b) for b in self.backlash],
                "stiffness": [None if not math.isfinite(k) else float(k) for k in self.stiffness],
                "damping": fl(self.damping), "dead_zone": fl(self.dead_zone),
                "driver_tau": fl(self.driver_tau), "input_delay": [int(v) for v in self.input_delay],
                "brake_engage": fl(self.brake_engage), "brake_release": fl(self.brake_release),
                "pot_noise_volts": float(self.pot_noise_volts), "pot_bits": int(self.pot_bits),
            },
        }

    def to_yaml(self) -> str:
        """Return ``rig.yaml``'s text (deterministic for a spec, a seed and a base arm)."""
        head = ("# The concrete simulated rig of this run (arm_daq_bridge.rig): the arm as it is.\n"
                "# Units: SI (kg, m, kg m^2, ohm, N m/A, V s/rad, N m s/rad, N m, N m/rad, s); "
                "backlash in deg, dead zone in u.\n")
        return head + yaml.safe_dump(self.to_dict(), sort_keys=False, default_flow_style=None, width=110)

    def sha256(self) -> str:
        """Return the SHA-256 of :meth:`to_yaml` (the bridge reports it in /arm/status)."""
        return hashlib.sha256(self.to_yaml().encode()).hexdigest()


# ----------------------------------------------------------------------------- spec parsing


def default_spec_path() -> Path:
    """Return the shipped default rig spec (``config/rig_default.yaml`` of arm_daq_bridge)."""
    cand = Path(__file__).resolve().parent / "config" / "rig_default.yaml"
    if cand.is_file():
        return cand
    try:
        from ament_index_python.packages import get_package_share_directory

        return Path(get_package_share_directory("arm_daq_bridge")) / "config" / "rig_default.yaml"
    except Exception:
        raise RigError("rig: the default rig spec (config/rig_default.yaml) is not installed") from None


def _number(path: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise RigError(f"{path}: must be a number or a range [lo, hi], got {v!r}")
    out = float(v)
    if not math.isfinite(out):
        raise RigError(f"{path}: must be finite, got {v!r}")
    return out


def _bounds(key: _Key, path: str, v: Any) -> Bounds:
    if v is None:
        if key.nullable:
            return None
        raise RigError(f"{path}: must be a number or a range [lo, hi], got null")
    if isinstance(v, list):
        if key.integer:
            raise RigError(f"{path}: must be a whole number (no range), got {v!r}")
        if len(v) != 2:
            raise RigError(f"{path}: a range is [lo, hi], got {v!r}")
        lo, hi = _number(path, v[0]), _number(path, v[1])
        if lo > hi:
            raise RigError(f"{path}: range [lo, hi] needs lo <= hi, got {v!r}")
    else:
        lo = hi = _number(path, v)
        if key.integer and lo != int(lo):
            raise RigError(f"{path}: must be a whole number, got {v!r}")
    for x in (lo, hi):
        if key.positive and x <= 0.0:
            raise RigError(f"{path}: must be > 0, got {v!r}")
        if key.minimum is not None and x < key.minimum:
            raise RigError(f"{path}: must be >= {key.minimum:g}, got {v!r}")
        if key.below is not None and x >= key.below:
            raise RigError(f"{path}: must be < {key.below:g}, got {v!r}")
    if key.name == "bits" and not 1 <= lo <= 24:
        raise RigError(f"{path}: must be 1..24 bits, got {v!r}")
    return (lo, hi)


def parse_spec(data: Any, source: str = "<dict>", name: str | None = None) -> RigSpec:
    """Validate a parsed rig spec; a missing key keeps its nominal value, an unknown key is an error."""
    where = f"rig spec {source}"
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        raise RigError(f"{where}: must be a mapping, got {type(data).__name__}")
    fmt = data.get("format")
    if fmt != SPEC_FORMAT:
        raise RigError(f"{where}: format: expected {SPEC_FORMAT!r}, got {fmt!r}")
    unknown = sorted(set(map(str, data)) - {"format", "name", "description", *_SECTIONS})
    if unknown:
        top = ["format", "name", "description", *_SECTIONS]
        raise RigError(f"{where}: unknown key(s) {unknown}, expected {top}")
    bounds: dict[str, Bounds] = {}
    for sec in _SECTIONS:
        node = data.get(sec, {})
        if node is None:
            node = {}
        if not isinstance(node, Mapping):
            raise RigError(f"{where}: {sec}: must be a mapping, got {node!r}")
        known = [k for k in SCHEMA if k.section == sec]
        bad = sorted(set(map(str, node)) - {k.name for k in known})
        if bad:
            raise RigError(f"{where}: {sec}: unknown key(s) {bad}, expected {[k.name for k in known]}")
        for key in known:
            if key.per_joint:
                raw = node.get(key.name)
                if key.name not in node:
                    vals: list[Any] = list(key.nominal)
                elif isinstance(raw, Mapping):
                    extra = sorted(set(map(str, raw)) - set(JOINTS))
                    if extra:
                        raise RigError(
                            f"{where}: {key.path}: unknown joint(s) {extra}, expected {list(JOINTS)}")
                    missing = [j for j in JOINTS if j not in raw]
                    if missing:
                        raise RigError(f"{where}: {key.path}: missing joint(s) {missing}")
                    vals = [raw[j] for j in JOINTS]
                else:  # one value (or range) for every joint
                    vals = [raw] * len(JOINTS)
                for j, v in zip(JOINTS, vals):
                    bounds[f"{key.path}.{j}"] = _bounds(key, f"{where}: {key.path}.{j}", v)
            else:
                v = node.get(key.name, key.nominal[0]) if key.name in node else key.nominal[0]
                if v is None and key.name == "mass":
                    bounds[key.path] = None
                    continue
                bounds[key.path] = _bounds(key, f"{where}: {key.path}", v)
    for j in JOINTS:
        backlash = bounds[f"transmission.backlash_deg.{j}"] or (0.0, 0.0)
        if bounds[f"transmission.stiffness.{j}"] is None and backlash[1] > 0:
            raise RigError(f"{where}: transmission.backlash_deg.{j}: backlash needs a finite "
                           f"transmission.stiffness.{j} (the contact stiffness), got null (rigid)")
    nm = name if name is not None else str(data.get("name", Path(source).stem))
    return RigSpec(name=nm, source=source, bounds=bounds, description=str(data.get("description", "")))


def load_spec(path: str | Path, name: str | None = None) -> RigSpec:
    """Read and validate a rig spec file (errors name the file and the key)."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise RigError(f"rig: rig spec file not found: {p}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise RigError(f"rig: rig spec file {p} cannot be read: {exc}") from None
    try:
        data = safe_yaml(text)
    except yaml.YAMLError as exc:
        raise RigError(f"rig spec {p}: not valid YAML: {exc}") from None
    return parse_spec(data, str(p), name)


def nominal_spec() -> RigSpec:
    """Return the spec of the arm as drawn: every key at its nominal value."""
    return parse_spec({"format": SPEC_FORMAT}, "nominal", "nominal")


def spec_for(rig: str) -> RigSpec:
    """``nominal`` | ``default`` | a path to a rig spec file -> the spec."""
    if not isinstance(rig, str) or not rig:
        raise RigError(f"rig: must be 'nominal', 'default' or a rig spec file, got {rig!r}")
    if rig == "nominal":
        return nominal_spec()
    if rig == "default":
        spec = load_spec(default_spec_path(), "default")
        return replace(spec, source="default (arm_daq_bridge config/rig_default.yaml)")
    return load_spec(rig)


# ----------------------------------------------------------------------------- drawing


def _draw(b: Bounds, seed: int, path: str) -> float | None:
    if b is None:
        return None
    lo, hi = b
    if lo == hi:
        return lo
    rng = np.random.default_rng([int(seed) & 0xFFFFFFFF, zlib.crc32(path.encode())])
    return float(rng.uniform(lo, hi))


def make_rig(spec: RigSpec, seed: int, base: ArmParams) -> Rig:
    """Draw the concrete rig of ``spec`` with ``seed``, deviating from the nominal arm ``base``.

    Links: mass, COM distance and all three principal inertias scaled (one factor per link for the
    inertias, so the triangle inequality of the nominal moments is kept). Payload: the mass
    replaces the nominal one; the offset moves the point mass along the wrist. Motors: K_m, K_b (and
    the printed K_m) scaled by one factor (one magnet and winding: K_m = K_b in SI units), R by
    another; J_m, B_m and r stay (the gear ratio is a tooth count).
    """
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise RigError(f"rig_seed: must be an integer, got {seed!r}")
    draws: dict[str, float | None] = {p: _draw(b, int(seed), p) for p, b in spec.bounds.items()}

    def pj(path: str) -> tuple[float, ...]:
        return tuple(float(draws[f"{path}.{j}"] or 0.0) for j in JOINTS)

    def pj_stiff() -> tuple[float, ...]:
        out = []
        for j in JOINTS:
            v = draws[f"transmission.stiffness.{j}"]
            out.append(math.inf if v is None else float(v))
        return tuple(out)

    mass_f, com_f, in_f = pj("links.mass_factor"), pj("links.com_factor"), pj("links.inertia_factor")
    lengths = {"slew": base.d, "shoulder": base.a2, "elbow": base.a3, "wrist": base.a4}
    links = []
    for i, lk in enumerate(base.links):
        com = lk.com * com_f[i]
        if lk.name != "slew" and com > lengths[lk.name]:
            raise RigError(f"rig spec {spec.source}: links.com_factor.{lk.name}: puts the COM beyond the "
                           f"link ({com:g} m > {lengths[lk.name]:g} m)")
        links.append(Link(name=lk.name, mass=lk.mass * mass_f[i], com=com,
                          inertia=Inertia(lk.inertia.x * in_f[i], lk.inertia.y * in_f[i],
                                          lk.inertia.z * in_f[i])))
    kf, rf = pj("motors.K_factor"), pj("motors.R_factor")
    motors = tuple(replace(m, K_m=m.K_m * kf[i], K_b=m.K_b * kf[i], K_m_printed=m.K_m_printed * kf[i],
                           R=m.R * rf[i]) for i, m in enumerate(base.motors))
    pm = draws["payload.mass"]
    arm = replace(base, links=tuple(links), motors=motors,
                  payload_mass=base.payload_mass if pm is None else float(pm),
                  source=f"rig {spec.name} (seed {seed}) from {base.source}")
    arm_keys = [p for p in draws
                if p.split(".")[0] in ("links", "payload", "motors") and p != "payload.offset"]
    if all(draws[p] == _nominal_of(p) for p in arm_keys):
        arm = base  # no deviation of the arm: the arm as drawn, exactly (source included)
    return Rig(
        name=spec.name, seed=int(seed), source=spec.source, arm=arm,
        payload_offset=float(draws["payload.offset"] or 0.0),
        viscous=pj("transmission.viscous"), coulomb=pj("transmission.coulomb"),
        backlash=tuple(math.radians(b) for b in pj("transmission.backlash_deg")),
        stiffness=pj_stiff(), damping=pj("transmission.damping"),
        dead_zone=pj("driver.dead_zone"), driver_tau=pj("driver.tau"),
        input_delay=tuple(int(v) for v in pj("driver.input_delay")),
        brake_engage=pj("driver.brake_engage"), brake_release=pj("driver.brake_release"),
        pot_noise_volts=float(draws["pot.noise_volts"] or 0.0), pot_bits=int(draws["pot.bits"] or 0),
        draws=draws, spec_digest=spec.digest(),
    )


def _nominal_of(path: str) -> float | None:
    parts = path.split(".")
    for k in SCHEMA:
        if k.section == parts[0] and k.name == parts[1]:
            idx = JOINTS.index(parts[2]) if k.per_joint else 0
            return k.nominal[idx]
    raise KeyError(path)


def load_rig(rig: str, seed: int, base: ArmParams) -> Rig:
    """``rig`` (``nominal`` | ``default`` | spec path) and ``seed`` -> the concrete rig."""
    return make_rig(spec_for(rig), seed, base)


def load_run_rig(run_dir: str | Path) -> dict[str, Any] | None:
    """Return the concrete rig recorded in a run directory (``<run_dir>/rig.yaml``) as plain data.

    ``run_dir`` may also be the run's ``bag`` directory (its parent is searched). Returns None when
    the run recorded no rig (older runs, the table2 plant, a hardware run); raises :class:`RigError`
    for a file that is not a concrete rig. Layout: :meth:`Rig.to_dict` (docs/DAQ.md).
    """
    p = Path(run_dir)
    for cand in (p / RUN_RIG_FILE, p.parent / RUN_RIG_FILE):
        if cand.is_file():
            try:
                data = safe_yaml(cand.read_text(encoding="utf-8"))
            except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
                raise RigError(f"{cand}: cannot be read as a rig: {exc}") from None
            if not isinstance(data, Mapping) or data.get("format") != CONCRETE_FORMAT:
                raise RigError(f"{cand}: format: expected {CONCRETE_FORMAT!r}")
            return dict(data)
    return None


def rig_for_run(rig: str | None, seed: int | None, arm_file: str = "") -> tuple[Rig, str]:
    """For ``graph``/``identify``: the concrete rig of ``--rig``/``--rig-seed`` and the bridge's ``rig``.

    ``rig`` None means ``default``, ``seed`` None :data:`DEFAULT_RIG_SEED`; a spec path is made
    absolute (the bridge may run elsewhere). Raises :class:`RigError` (the caller exits 2).
    """
    from arm_description.params import ParameterError, load_arm

    name = rig or "default"
    value = name if name in RIG_NAMES else str(Path(name).resolve())
    try:
        base = load_arm(arm_file or None)
    except ParameterError as exc:
        raise RigError(str(exc)) from None
    return load_rig(value, DEFAULT_RIG_SEED if seed is None else int(seed), base), value
