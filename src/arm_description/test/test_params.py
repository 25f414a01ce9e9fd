"""The arm parameter file: the shipped values, and every kind of bad file rejected precisely."""

from __future__ import annotations

import copy
import dataclasses
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
import yaml

from arm_description.params import ParameterError, default_arm_path, load_arm

Doc = dict[str, Any]


@pytest.fixture(scope="module")
def shipped() -> Doc:
    data = yaml.safe_load(default_arm_path().read_text(encoding="utf-8"))
    assert isinstance(data, dict)
    return data


def test_shipped_file_holds_the_papers_numbers() -> None:
    arm = load_arm()
    assert arm.joint_names == ("slew", "shoulder", "elbow", "wrist")
    assert (arm.d, arm.a2, arm.a3, arm.a4) == (0.385, 0.2175, 0.208, 0.15)
    assert [ln.mass for ln in arm.links] == [6.8, 1.47, 1.29, 0.234]
    assert [ln.com for ln in arm.links[1:]] == [0.0904, 0.0985, 0.0235]
    assert arm.payload_mass == 0.5
    assert arm.sample_time == 0.04
    assert arm.supply_voltage == 12.0
    assert arm.torque_constant == "corrected"
    assert [m.K_m for m in arm.motors] == [m.K_b for m in arm.motors]
    printed = arm.with_torque_constant("printed")
    assert [m.K_m for m in printed.motors] == [0.047, 0.0029, 0.0029, 0.047]
    assert arm.motors[0].J_m == pytest.approx(330e-7, rel=1e-15)  # g cm^2 -> kg m^2
    assert arm.gravity == 9.81


def _set(path: str, value: Any) -> Callable[[Doc], None]:
    keys = path.split(".")

    def apply(doc: Doc) -> None:
        node = doc
        for k in keys[:-1]:
            node = node[k]
        node[keys[-1]] = value

    return apply


def _delete(path: str) -> Callable[[Doc], None]:
    keys = path.split(".")

    def apply(doc: Doc) -> None:
        node = doc
        for k in keys[:-1]:
            node = node[k]
        del node[keys[-1]]

    return apply


def _add_joint(doc: Doc) -> None:
    doc["limits"]["gripper"] = {"lower_deg": -10.0, "upper_deg": 10.0, "velocity_deg_s": 30.0}


# (id, mutation of the shipped document, exact fragment the message must contain)
BAD_DOCUMENTS: list[tuple[str, Callable[[Doc], None], str]] = [
    ("missing key", _delete("geometry.a3"), "geometry.a3: missing"),
    ("missing joint", _delete("motors.joints.wrist"), "motors.joints.wrist: missing"),
    ("missing section", _delete("payload"), "payload: missing"),
    (
        "wrong type string",
        _set("links.elbow.mass", "heavy"),
        "links.elbow.mass: must be a number, got 'heavy'",
    ),
    (
        "wrong type bool",
        _set("motors.joints.slew.R", True),
        "motors.joints.slew.R: must be a number, got True",
    ),
    ("wrong type list", _set("sample_time", [0.04]), "sample_time: must be a number, got [0.04]"),
    ("section not a mapping", _set("geometry", [1, 2]), "geometry: must be a mapping, got [1, 2]"),
    (
        "NaN",
        _set("motors.joints.shoulder.K_b", float("nan")),
        "motors.joints.shoulder.K_b: must be finite, got nan",
    ),
    ("inf", _set("geometry.d", float("inf")), "geometry.d: must be finite, got inf"),
    ("negative mass", _set("links.elbow.mass", -1.29), "links.elbow.mass: must be > 0, got -1.29"),
    ("zero mass", _set("links.wrist.mass", 0), "links.wrist.mass: must be > 0, got 0"),
    ("negative payload", _set("payload.mass", -0.5), "payload.mass: must be >= 0, got -0.5"),
    (
        "negative inertia",
        _set("links.shoulder.inertia.z", -1e-3),
        "links.shoulder.inertia.z: must be > 0, got -0.001",
    ),
    (
        "impossible inertia triangle",
        _set("links.shoulder.inertia.y", 0.05),
        "links.shoulder.inertia.y: 0.05 exceeds the sum of the other two (0.012048 + 0.009932); "
        "no physical body has these moments",
    ),
    (
        "com off the link",
        _set("links.elbow.com", 0.3),
        "links.elbow.com: must lie on the link (0..0.208 m), got 0.3",
    ),
    (
        "lower equal upper",
        _set("limits.elbow.upper_deg", -150.0),
        "limits.elbow: lower_deg (-150) must be < upper_deg (-150)",
    ),
    (
        "lower above upper",
        _set("limits.shoulder.lower_deg", 160.0),
        "limits.shoulder: lower_deg (160) must be < upper_deg (150)",
    ),
    (
        "limit beyond a turn",
        _set("limits.slew.upper_deg", 400.0),
        "limits.slew: limits must lie within +-360 deg, got [-170, 400]",
    ),
    (
        "zero speed limit",
        _set("limits.wrist.velocity_deg_s", 0.0),
        "limits.wrist.velocity_deg_s: must be > 0, got 0.0",
    ),
    (
        "unknown joint",
        _add_joint,
        "limits: unknown joint(s) ['gripper'], expected ['slew', 'shoulder', 'elbow', 'wrist']",
    ),
    (
        "wrong joint names",
        _set("joint_names", ["slew", "shoulder", "wrist", "elbow"]),
        "joint_names: must be ['slew', 'shoulder', 'elbow', 'wrist'], "
        "got ['slew', 'shoulder', 'wrist', 'elbow']",
    ),
    (
        "wrong torque_constant choice",
        _set("motors.torque_constant", "measured"),
        "motors.torque_constant: must be one of ['printed', 'corrected'], got 'measured'",
    ),
    (
        "negative supply voltage",
        _set("motors.supply_voltage", -12.0),
        "motors.supply_voltage: must be > 0, got -12.0",
    ),
    (
        "DH table disagrees with geometry",
        _set(
            "dh.rows",
            [
                {"joint": "slew", "alpha_deg": 90.0, "a": 0.0, "d": 0.385},
                {"joint": "shoulder", "alpha_deg": 0.0, "a": 0.2175, "d": 0.0},
                {"joint": "elbow", "alpha_deg": 0.0, "a": 0.25, "d": 0.0},
                {"joint": "wrist", "alpha_deg": 0.0, "a": 0.15, "d": 0.0},
            ],
        ),
        "dh.rows[2]: (alpha_deg, a, d) = (0, 0.25, 0) disagrees with geometry (expected (0, 0.208, 0))",
    ),
    ("wrong format", _set("format", "armlab-arm/2"), "format: expected 'armlab-arm/1', got 'armlab-arm/2'"),
]


@pytest.mark.parametrize(
    ("mutate", "message"),
    [(m, msg) for _, m, msg in BAD_DOCUMENTS],
    ids=[name for name, _, _ in BAD_DOCUMENTS],
)
def test_bad_parameter_file_is_rejected_precisely(
    tmp_path: Path, shipped: Doc, mutate: Callable[[Doc], None], message: str
) -> None:
    doc = copy.deepcopy(shipped)
    mutate(doc)
    path = tmp_path / "arm.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False), encoding="utf-8")
    with pytest.raises(ParameterError) as info:
        load_arm(path)
    text = str(info.value)
    assert message in text
    assert text.startswith(f"{path}: ")  # names the file too


def test_the_unmodified_copy_loads(tmp_path: Path, shipped: Doc) -> None:
    """The mutations above are the only reason for the rejections."""
    path = tmp_path / "arm.yaml"
    path.write_text(yaml.safe_dump(shipped, sort_keys=False), encoding="utf-8")
    arm = load_arm(path)
    assert arm == dataclasses.replace(load_arm(), source=str(path))


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("geometry: [unclosed\n", "is not valid YAML"),
        ("a: b: c\n", "is not valid YAML"),
        ("- just\n- a list\n", "<top>: the arm file must be a mapping, got list"),
        ("", "<top>: the arm file must be a mapping, got NoneType"),
        (b"\xff\xfe\x00 binary", "cannot be read"),
    ],
)
def test_non_yaml_files_are_rejected(tmp_path: Path, content: str | bytes, message: str) -> None:
    path = tmp_path / "arm.yaml"
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content, encoding="utf-8")
    with pytest.raises(ParameterError, match=str(path)) as info:
        load_arm(path)
    assert message in str(info.value)


def test_unreadable_files_are_rejected(tmp_path: Path) -> None:
    with pytest.raises(ParameterError, match=f"arm file not found: {tmp_path / 'nope.yaml'}"):
        load_arm(tmp_path / "nope.yaml")
    with pytest.raises(ParameterError, match=f"arm file {tmp_path} cannot be read"):
        load_arm(tmp_path)  # a directory


def test_copies_with_other_choices() -> None:
    arm = load_arm()
    assert arm.with_supply_voltage(24.0).supply_voltage == 24.0
    assert arm.with_payload(0.0).payload_mass == 0.0
    with pytest.raises(ParameterError, match=r"motors\.supply_voltage: must be > 0, got 0"):
        arm.with_supply_voltage(0)
    with pytest.raises(ParameterError, match=r"payload\.mass: must be >= 0, got -1"):
        arm.with_payload(-1)
    with pytest.raises(ParameterError, match=r"motors\.torque_constant: must be one of"):
        arm.with_torque_constant("guessed")
    assert math.isclose(arm.with_torque_constant("printed").motors[1].K_m, 0.0029)
