"""Read and write DBM model files (docs/DESIGN.md section 2; keys documented in docs/DBM.md).

The linear part is fixed by docs/DESIGN.md::

    joints:
      <joint>:
        linear: {structure: [n, m, d], a: [a1..an], b: [b1..bm], rt2: R_T^2}

with ``y_k = -a1 y_{k-1} - ... + b1 u_{k-d} + ... + bm u_{k-d-m+1}``. The keys this module adds:

* top level: ``form`` (``deviation``, the default when absent, or ``absolute``): in deviation
  form y in the equations is the deviation x = y - y_op from the operating point y_op, the angle
  at which the joint was released from rest (identification: y at the first sample with a
  non-zero input, per experiment; feedforward: the plan's first sample), output states of SDP
  parameters included; ``absolute``: y is the joint angle itself. ``coordinates`` (``joint``,
  the default when absent, or ``motor``): ``joint`` models the DH angle theta of each joint
  (eq. 1, what the potentiometers read); ``motor`` models the absolute link angle each motor
  drives, q = [th1, th2, th2+th3, th2+th3+th4] (the elbow and wrist are belt-driven from the base,
  docs/DESIGN.md section 2), which removes the coupling of the other joints from the elbow's and
  wrist's outputs; a ``motor`` file needs all four joints. ``format``
  (``armlab-dbm-models/1``), ``sample_time`` (s, default 0.04),
  ``units`` (``{y: deg, u: normalized}``), ``provenance`` (free mapping: source, tool,
  created, data, notes);
* in ``linear`` and ``sdp``: ``y0`` (the operating points subtracted, deg, one per experiment);
* in ``linear``: ``yic``, ``aic``, ``a_se``/``b_se`` (standard errors), ``sigma2`` (response
  error variance, deg^2), ``n_samples``, ``method`` (sriv / arx / table);
  ``u0`` (the input operating point, u, one per experiment: the model reads
  ``A (y - y0) = B (u - u0 - u_g(q))``, :mod:`arm_dbm_model.opinput`); ``u_g`` (the
  state-dependent input offset, a list of ``{fn: cos|sin, angle: <joint>, coeff: g, se: s}``,
  u_g = sum g fn(q_angle) with q the angle in the file's coordinates, degrees, absolute);
  ``flags`` (sanity warnings of the identification, strings: unstable poles, step speed against
  eq. 19); ``checks`` (the figures behind them: ``max_pole``, ``step_speed``, ``eq19_speed``,
  ``speed_ratio``);
* ``sdp``: the eq. (16) model: ``structure``, ``a``/``b`` lists of parameters, each either a
  number (a constant) or ``{state: "u[k-1]", powers: [0, 2], coeffs: [c0, c2]}`` meaning
  ``c0 + c2 u_{k-1}^2``; optional ``rt2``, ``se`` (standard errors of the coefficients in
  file order), ``condition`` (identifiability condition number), ``sigma2``, ``n_samples``.

Unknown keys inside a joint are refused (a typo must not silently drop a model), and so are
joint names that are not the arm's (``wirst``: the message lists the valid names). A file may
hold a subset of the joints (``dbm_identify --joints slew`` writes one); a consumer that needs
every joint asks for them (``require_joints``: the DBM feedforward node needs all four), and a
file without one of them is refused on load naming the missing joint. Errors raise
:class:`ModelFileError` naming the file and the key path.

This module knows nothing of ROS.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from arm_description.interfaces import JOINT_NAMES
from arm_description.kinematics import motor_angles
from arm_description.yamlload import safe_yaml

from .opinput import GravityTerm, OperatingInput, operating_input
from .sdp import SDPModel, SDPParam, State
from .tf import FloatArray, ModelError, TransferFunction

FORMAT = "armlab-dbm-models/1"
LINEAR_KEYS = {
    "structure",
    "a",
    "b",
    "rt2",
    "yic",
    "aic",
    "a_se",
    "b_se",
    "sigma2",
    "n_samples",
    "method",
    "y0",
    "u0",
    "u_g",
    "flags",
    "checks",
    "integrator",
    "rt2_velocity",
}
U_G_KEYS = {"fn", "angle", "coeff", "se"}
SDP_KEYS = {"structure", "a", "b", "rt2", "se", "condition", "sigma2", "n_samples", "method", "y0"}
TOP_KEYS = {"format", "form", "coordinates", "sample_time", "units", "provenance", "joints"}
#: ``coordinates``: which angle y is (docs/DBM.md); ``joint`` when a file does not say.
COORDINATES = ("joint", "motor")
DEFAULT_COORDINATES = "joint"
FORMS = ("deviation", "absolute")
#: ``form`` when a file does not say (Table 2 is a deviation model: docs/DBM.md).
DEFAULT_FORM = "deviation"


class ModelFileError(ValueError):
    """A model file is malformed; the message names the file and the key path."""


@dataclass
class JointModels:
    """The linear and/or SDP model of one joint, with their statistics."""

    linear: TransferFunction | None = None
    sdp: SDPModel | None = None
    linear_stats: dict[str, Any] = field(default_factory=dict)
    sdp_stats: dict[str, Any] = field(default_factory=dict)


@dataclass
class ModelSet:
    """All joints' models of one file."""

    joints: dict[str, JointModels]
    sample_time: float = 0.04
    units: dict[str, str] = field(default_factory=lambda: {"y": "deg", "u": "normalized"})
    provenance: dict[str, Any] = field(default_factory=dict)
    form: str = DEFAULT_FORM
    coordinates: str = DEFAULT_COORDINATES

    def to_model_coordinates(self, deg: FloatArray, names: Sequence[str]) -> FloatArray:
        """Joint angles ``deg`` [N, len(names)] (DH, degrees) in the coordinates the models use."""
        out = np.array(deg, dtype=np.float64, copy=True)
        if self.coordinates == "joint":
            return out
        if sorted(names) != sorted(JOINT_NAMES):
            raise KeyError(f"motor-coordinate models need all of {list(JOINT_NAMES)}, got {list(names)}")
        idx = [list(names).index(j) for j in JOINT_NAMES]
        q = motor_angles(out[:, idx])
        out[:, idx] = q
        return out

    def operating_input(self, joint: str, kind: str = "linear") -> OperatingInput | None:
        """Return the input operating point of ``joint``'s linear model (None: u_op = 0, as Table 2)."""
        jm = self.joints.get(joint)
        if kind != "linear" or jm is None or jm.linear is None:
            return None
        return operating_input(joint, jm.linear, jm.linear_stats)

    def model(self, joint: str, kind: str = "linear") -> TransferFunction | SDPModel:
        """Return the ``kind`` ('linear' | 'sdp') model of ``joint``; KeyError with a clear message."""
        if joint not in self.joints:
            raise KeyError(f"no models for joint {joint!r} (have {sorted(self.joints)})")
        jm = self.joints[joint]
        mdl = jm.linear if kind == "linear" else jm.sdp if kind == "sdp" else None
        if kind not in ("linear", "sdp"):
            raise KeyError(f"model kind must be 'linear' or 'sdp', got {kind!r}")
        if mdl is None:
            raise KeyError(f"joint {joint!r} has no {kind} model")
        return mdl


def default_models_path() -> Path:
    """Return the shipped Table 2 file (installed with the package)."""
    return Path(str(resources.files("arm_dbm_model") / "config" / "table2.yaml"))


def _num(v: Any, where: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ModelFileError(f"{where}: expected a number, got {v!r}")
    f = float(v)
    if not math.isfinite(f):
        raise ModelFileError(f"{where}: must be finite, got {v!r}")
    return f


def _numlist(v: Any, where: str) -> list[float]:
    if not isinstance(v, list) or not v:
        raise ModelFileError(f"{where}: expected a non-empty list of numbers, got {v!r}")
    return [_num(x, f"{where}[{i}]") for i, x in enumerate(v)]


def _structure(v: Any, where: str) -> tuple[int, int, int]:
    if (
        not isinstance(v, list)
        or len(v) != 3
        or not all(isinstance(x, int) and not isinstance(x, bool) for x in v)
    ):
        raise ModelFileError(f"{where}: expected [n, m, d] (three integers), got {v!r}")
    n, m, d = v
    if n < 0 or m < 1 or d < 0:
        raise ModelFileError(f"{where}: need n >= 0, m >= 1, d >= 0, got {v!r}")
    return n, m, d


def _check_keys(d: Mapping[str, Any], allowed: set[str], where: str) -> None:
    extra = sorted(set(d) - allowed)
    if extra:
        raise ModelFileError(f"{where}: unknown key(s) {extra} (allowed: {sorted(allowed)})")


def _linear_from(d: Any, where: str, dt: float) -> tuple[TransferFunction, dict[str, Any]]:
    if not isinstance(d, dict):
        raise ModelFileError(f"{where}: expected a mapping, got {d!r}")
    _check_keys(d, LINEAR_KEYS, where)
    for k in ("structure", "a", "b"):
        if k not in d:
            raise ModelFileError(f"{where}: missing key {k!r}")
    n, m, dl = _structure(d["structure"], f"{where}.structure")
    a = (
        _numlist(d["a"], f"{where}.a")
        if n
        else ([] if d["a"] in ([], None) else _numlist(d["a"], f"{where}.a"))
    )
    b = _numlist(d["b"], f"{where}.b")
    if len(a) != n or len(b) != m:
        raise ModelFileError(
            f"{where}: structure {[n, m, dl]} needs {n} a and {m} b values, got {len(a)} and {len(b)}"
        )
    stats: dict[str, Any] = {}
    for k in ("rt2", "yic", "aic", "sigma2"):
        if k in d and d[k] is not None:
            stats[k] = (
                _num(d[k], f"{where}.{k}") if not (isinstance(d[k], float) and math.isinf(d[k])) else d[k]
            )
    for k in ("a_se", "b_se", "y0", "u0"):
        if k in d and d[k] is not None:
            stats[k] = _numlist(d[k], f"{where}.{k}")
    # A pole fixed at 1 (arm_dbm_model.integrator): rt2 is the angle model's, rt2_velocity the fit's.
    if "integrator" in d and d["integrator"] is not None:
        if not isinstance(d["integrator"], bool):
            raise ModelFileError(f"{where}.integrator: must be true or false, got {d['integrator']!r}")
        if d["integrator"] and (n < 1 or abs(1.0 + sum(a)) > 1e-9):
            raise ModelFileError(f"{where}.integrator: true needs a pole at 1 (1 + sum(a) = 0), got a = {a}")
        stats["integrator"] = d["integrator"]
    if "rt2_velocity" in d and d["rt2_velocity"] is not None:
        stats["rt2_velocity"] = _num(d["rt2_velocity"], f"{where}.rt2_velocity")
    if "u_g" in d and d["u_g"] is not None:
        if "u0" not in stats:
            raise ModelFileError(f"{where}.u_g: needs u0 (the constant part of the input operating point)")
        if not isinstance(d["u_g"], list):
            raise ModelFileError(
                f"{where}.u_g: expected a list of {{fn, angle, coeff, se}}, got {d['u_g']!r}")
        terms = []
        for i, t in enumerate(d["u_g"]):
            tw = f"{where}.u_g[{i}]"
            if not isinstance(t, dict):
                raise ModelFileError(f"{tw}: expected a mapping {{fn, angle, coeff, se}}, got {t!r}")
            _check_keys(t, U_G_KEYS, tw)
            for k in ("fn", "angle", "coeff"):
                if k not in t:
                    raise ModelFileError(f"{tw}: missing key {k!r}")
            try:
                terms.append(GravityTerm(str(t["fn"]), str(t["angle"]), _num(t["coeff"], f"{tw}.coeff"),
                                         _num(t["se"], f"{tw}.se") if t.get("se") is not None else math.nan))
            except ModelError as exc:
                raise ModelFileError(f"{tw}: {exc}") from None
        stats["u_g_terms"] = tuple(terms)
    if "flags" in d and d["flags"] is not None:
        if not isinstance(d["flags"], list) or not all(isinstance(f, str) for f in d["flags"]):
            raise ModelFileError(f"{where}.flags: expected a list of strings, got {d['flags']!r}")
        stats["flags"] = list(d["flags"])
    if "checks" in d and d["checks"] is not None:
        if not isinstance(d["checks"], dict):
            raise ModelFileError(f"{where}.checks: expected a mapping of numbers, got {d['checks']!r}")
        stats["checks"] = {str(k): _num(v, f"{where}.checks.{k}") for k, v in d["checks"].items()}
    if "n_samples" in d:
        stats["n_samples"] = int(d["n_samples"])
    if "method" in d:
        stats["method"] = str(d["method"])
    try:
        return TransferFunction(tuple(a), tuple(b), dl, dt), stats
    except ModelError as exc:
        raise ModelFileError(f"{where}: {exc}") from None


def _param_from(v: Any, where: str) -> SDPParam:
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        return SDPParam((_num(v, where),))
    if not isinstance(v, dict):
        raise ModelFileError(f"{where}: expected a number or {{state, powers, coeffs}}, got {v!r}")
    _check_keys(v, {"state", "powers", "coeffs"}, where)
    if "coeffs" not in v:
        raise ModelFileError(f"{where}: missing key 'coeffs'")
    coeffs = _numlist(v["coeffs"], f"{where}.coeffs")
    powers = v.get("powers", [0] if len(coeffs) == 1 else list(range(len(coeffs))))
    if not isinstance(powers, list) or not all(
        isinstance(p, int) and not isinstance(p, bool) for p in powers
    ):
        raise ModelFileError(f"{where}.powers: expected a list of integers, got {powers!r}")
    try:
        state = State.parse(v["state"]) if v.get("state") is not None else None
        return SDPParam(tuple(coeffs), tuple(powers), state)
    except ModelError as exc:
        raise ModelFileError(f"{where}: {exc}") from None


def _sdp_from(d: Any, where: str, dt: float) -> tuple[SDPModel, dict[str, Any]]:
    if not isinstance(d, dict):
        raise ModelFileError(f"{where}: expected a mapping, got {d!r}")
    _check_keys(d, SDP_KEYS, where)
    for k in ("structure", "a", "b"):
        if k not in d:
            raise ModelFileError(f"{where}: missing key {k!r}")
    n, m, dl = _structure(d["structure"], f"{where}.structure")
    for k, cnt in (("a", n), ("b", m)):
        if not isinstance(d[k], list) or len(d[k]) != cnt:
            raise ModelFileError(
                f"{where}.{k}: structure {[n, m, dl]} needs a list of {cnt} parameters, got {d[k]!r}"
            )
    a = tuple(_param_from(v, f"{where}.a[{i}]") for i, v in enumerate(d["a"]))
    b = tuple(_param_from(v, f"{where}.b[{i}]") for i, v in enumerate(d["b"]))
    stats: dict[str, Any] = {}
    for k in ("rt2", "condition", "sigma2"):
        if k in d and d[k] is not None:
            stats[k] = float(d[k])
    if "se" in d and d["se"] is not None:
        stats["se"] = [float(x) for x in d["se"]]
    if "y0" in d and d["y0"] is not None:
        stats["y0"] = _numlist(d["y0"], f"{where}.y0")
    if "n_samples" in d:
        stats["n_samples"] = int(d["n_samples"])
    if "method" in d:
        stats["method"] = str(d["method"])
    try:
        return SDPModel(a, b, dl, dt), stats
    except ModelError as exc:
        raise ModelFileError(f"{where}: {exc}") from None


def models_from_dict(
    data: Any, source: str = "<dict>", require_joints: Sequence[str] | None = None
) -> ModelSet:
    """Validate a parsed model file; ``require_joints``: joints it must have models for."""
    if not isinstance(data, dict):
        raise ModelFileError(f"{source}: expected a mapping at the top level, got {type(data).__name__}")
    _check_keys(data, TOP_KEYS, source)
    fmt = data.get("format", FORMAT)
    if fmt != FORMAT:
        raise ModelFileError(f"{source}: format: expected {FORMAT!r}, got {fmt!r}")
    form = data.get("form", DEFAULT_FORM)
    if form not in FORMS:
        raise ModelFileError(f"{source}: form: expected one of {list(FORMS)}, got {form!r}")
    coords = data.get("coordinates", DEFAULT_COORDINATES)
    if coords not in COORDINATES:
        raise ModelFileError(f"{source}: coordinates: expected one of {list(COORDINATES)}, got {coords!r}")
    dt = _num(data.get("sample_time", 0.04), f"{source}: sample_time")
    if dt <= 0:
        raise ModelFileError(f"{source}: sample_time: must be > 0, got {dt}")
    joints_raw = data.get("joints")
    if not isinstance(joints_raw, dict) or not joints_raw:
        raise ModelFileError(f"{source}: joints: expected a non-empty mapping of joint name -> models")
    unknown = [str(n) for n in joints_raw if n not in JOINT_NAMES]
    if unknown:
        raise ModelFileError(
            f"{source}: joints: {', '.join(repr(n) for n in unknown)} not a joint of the arm "
            f"(valid names: {', '.join(JOINT_NAMES)})"
        )
    missing = [j for j in (require_joints or ()) if j not in joints_raw]
    if missing:
        raise ModelFileError(
            f"{source}: joints: no models for {', '.join(repr(j) for j in missing)} "
            f"(needed: {', '.join(require_joints or ())}; the file has {', '.join(map(str, joints_raw))})"
        )
    joints: dict[str, JointModels] = {}
    for name, jd in joints_raw.items():
        where = f"{source}: joints.{name}"
        if not isinstance(jd, dict):
            raise ModelFileError(f"{where}: expected a mapping with 'linear' and/or 'sdp'")
        _check_keys(jd, {"linear", "sdp"}, where)
        if not jd:
            raise ModelFileError(f"{where}: neither 'linear' nor 'sdp' given")
        jm = JointModels()
        if jd.get("linear") is not None:
            jm.linear, jm.linear_stats = _linear_from(jd["linear"], f"{where}.linear", dt)
        if jd.get("sdp") is not None:
            jm.sdp, jm.sdp_stats = _sdp_from(jd["sdp"], f"{where}.sdp", dt)
        joints[str(name)] = jm
    units = data.get("units") or {"y": "deg", "u": "normalized"}
    if not isinstance(units, dict):
        raise ModelFileError(f"{source}: units: expected a mapping, got {units!r}")
    if str(units.get("y", "deg")) != "deg":
        raise ModelFileError(
            f"{source}: units.y: only 'deg' is supported (the paper's unit), got {units['y']!r}"
        )
    prov = data.get("provenance") or {}
    if not isinstance(prov, dict):
        raise ModelFileError(f"{source}: provenance: expected a mapping, got {prov!r}")
    for name, jm in joints.items():
        for t in jm.linear_stats.get("u_g_terms", ()):
            if t.angle not in joints:
                raise ModelFileError(f"{source}: joints.{name}.linear.u_g: angle {t.angle!r} is not a "
                                     f"joint of this file (has {sorted(joints)})")
    if coords == "motor" and sorted(joints) != sorted(JOINT_NAMES):
        raise ModelFileError(
            f"{source}: coordinates: motor needs models for all of {list(JOINT_NAMES)}, got {sorted(joints)}"
        )
    units_s = {str(k): str(v) for k, v in units.items()}
    return ModelSet(joints, dt, units_s, dict(prov), str(form), str(coords))


def load_models(path: str | Path | None = None, require_joints: Sequence[str] | None = None) -> ModelSet:
    """Read a model file (default: the shipped Table 2 file); see :func:`models_from_dict`."""
    p = Path(path) if path is not None else default_models_path()
    try:
        text = p.read_text()
    except OSError as exc:
        raise ModelFileError(f"{p}: cannot read model file ({exc.strerror or exc})") from None
    try:
        data = safe_yaml(text)
    except yaml.YAMLError as exc:
        raise ModelFileError(f"{p}: not valid YAML ({exc})") from None
    return models_from_dict(data, str(p), require_joints)


def _flow_list(v: list[float]) -> list[float]:
    return [float(x) for x in v]


def _param_to(p: SDPParam) -> Any:
    if p.state is None and p.powers == (0,):
        return float(p.coeffs[0])
    return {"state": str(p.state), "powers": list(p.powers), "coeffs": _flow_list(list(p.coeffs))}


def models_to_dict(ms: ModelSet) -> dict[str, Any]:
    """Return the YAML-ready mapping of a :class:`ModelSet`."""
    joints: dict[str, Any] = {}
    for name, jm in ms.joints.items():
        jd: dict[str, Any] = {}
        if jm.linear is not None:
            lin: dict[str, Any] = {
                "structure": list(jm.linear.structure),
                "a": list(jm.linear.a),
                "b": list(jm.linear.b),
            }
            for k in ("rt2", "yic", "aic", "a_se", "b_se", "sigma2", "n_samples", "method", "y0", "u0"):
                if k in jm.linear_stats:
                    lin[k] = jm.linear_stats[k]
            if jm.linear_stats.get("u_g_terms"):
                lin["u_g"] = [
                    {"fn": t.fn, "angle": t.angle, "coeff": float(t.coeff),
                     **({"se": float(t.se)} if math.isfinite(t.se) else {})}
                    for t in jm.linear_stats["u_g_terms"]
                ]
            for k in ("flags", "checks"):
                if jm.linear_stats.get(k):
                    lin[k] = jm.linear_stats[k]
            if jm.linear_stats.get("integrator"):
                lin["integrator"] = True
                if "rt2_velocity" in jm.linear_stats:
                    lin["rt2_velocity"] = float(jm.linear_stats["rt2_velocity"])
            jd["linear"] = lin
        if jm.sdp is not None:
            sd: dict[str, Any] = {
                "structure": list(jm.sdp.structure),
                "a": [_param_to(p) for p in jm.sdp.a],
                "b": [_param_to(p) for p in jm.sdp.b],
            }
            for k in ("rt2", "se", "condition", "sigma2", "n_samples", "method", "y0"):
                if k in jm.sdp_stats:
                    sd[k] = jm.sdp_stats[k]
            jd["sdp"] = sd
        joints[name] = jd
    return {
        "format": FORMAT,
        "form": ms.form,
        **({"coordinates": ms.coordinates} if ms.coordinates != DEFAULT_COORDINATES else {}),
        "sample_time": ms.sample_time,
        "units": dict(ms.units),
        "provenance": dict(ms.provenance),
        "joints": joints,
    }


class _Dumper(yaml.SafeDumper):
    """Flow style for lists of scalars (one model per line, as in docs/DESIGN.md)."""


def _repr_list(dumper: yaml.SafeDumper, data: list[Any]) -> yaml.Node:
    flow = all(isinstance(x, (int, float, str)) for x in data)
    return dumper.represent_sequence("tag:yaml.org,2002:seq", data, flow_style=flow)


_Dumper.add_representer(list, _repr_list)


def save_models(ms: ModelSet, path: str | Path) -> None:
    """Write a model file (round-trips through :func:`load_models`)."""
    text = yaml.dump(models_to_dict(ms), Dumper=_Dumper, sort_keys=False, width=110)
    models_from_dict(safe_yaml(text), str(path))  # never write what we cannot read back
    Path(path).write_text(text)
