"""Model files: the shipped Table 2 file, round trips, precise errors."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from arm_dbm_model.models_io import (
    ModelFileError,
    default_models_path,
    load_models,
    models_from_dict,
    save_models,
)


def test_table2_file() -> None:
    ms = load_models()
    assert list(ms.joints) == ["slew", "shoulder", "elbow", "wrist"]
    slew = ms.joints["slew"]
    assert slew.linear is not None and slew.linear.structure == (2, 1, 1)
    assert slew.linear.a == (-1.808, 0.808) and slew.linear_stats["rt2"] == 0.83
    assert ms.joints["shoulder"].linear.structure == (1, 1, 4)  # type: ignore[union-attr]
    sdp = slew.sdp
    assert sdp is not None and sdp.a[0].value(10.0) == pytest.approx(-1.81 + 2.9e-7 * 100)
    assert ms.joints["elbow"].sdp.structure == (2, 1, 2)  # type: ignore[union-attr]
    # the installed-file path exists (setup.py package_data + share/config)
    assert ms.sample_time == 0.04


def test_round_trip(tmp_path: Path) -> None:
    ms = load_models()
    ms.joints["slew"].linear_stats.update({"yic": -16.1, "a_se": [0.002, 0.002], "b_se": [1e-4]})
    p = tmp_path / "m.yaml"
    save_models(ms, p)
    back = load_models(p)
    assert back == ms
    raw = yaml.safe_load(p.read_text())
    assert raw["joints"]["slew"]["linear"]["structure"] == [2, 1, 1]
    assert "structure: [2, 1, 1]" in p.read_text()  # one flow list per line, like docs/DESIGN.md


@pytest.mark.parametrize(
    "data, match",
    [
        ({"joints": {}}, "joints: expected a non-empty mapping"),
        (
            {"joints": {"slew": {"linear": {"structure": [2, 1], "a": [1, 2], "b": [1]}}}},
            "structure: expected",
        ),
        ({"joints": {"slew": {"linear": {"structure": [2, 1, 1], "a": [1], "b": [1]}}}}, "needs 2 a and 1 b"),
        ({"joints": {"slew": {"linear": {"structure": [1, 1, 1], "a": ["x"], "b": [1]}}}}, r"linear.a\[0\]"),
        ({"joints": {"slew": {"lineer": {}}}}, "unknown key"),
        (
            {
                "joints": {
                    "slew": {
                        "sdp": {
                            "structure": [1, 1, 1],
                            "a": [{"state": "q[k-1]", "coeffs": [1, 2]}],
                            "b": [0.1],
                        }
                    }
                }
            },
            "state: expected",
        ),
        ({"format": "other/2", "joints": {"slew": {}}}, "format"),
    ],
)
def test_bad_files(data: dict, match: str) -> None:
    with pytest.raises(ModelFileError, match=match):
        models_from_dict(data, "f.yaml")


def test_unreadable(tmp_path: Path) -> None:
    with pytest.raises(ModelFileError, match="cannot read"):
        load_models(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("joints: [unclosed")
    with pytest.raises(ModelFileError, match="not valid YAML"):
        load_models(bad)


def test_joint_names_that_are_not_the_arms_are_refused() -> None:
    data = {"joints": {"wirst": {"linear": {"structure": [1, 1, 1], "a": [-0.9], "b": [0.1]}}}}
    with pytest.raises(ModelFileError, match=r"f.yaml: joints: 'wirst' not a joint of the arm "
                       r"\(valid names: slew, shoulder, elbow, wrist\)"):
        models_from_dict(data, "f.yaml")


def test_required_joints_missing_are_named_and_a_subset_file_loads_otherwise(tmp_path: Path) -> None:
    """A file without ``slew``: fine for dbm_identify's output, refused where all four are required."""
    raw = yaml.safe_load(default_models_path().read_text())
    del raw["joints"]["slew"]
    p = tmp_path / "no_slew.yaml"
    p.write_text(yaml.safe_dump(raw, sort_keys=False))
    assert sorted(load_models(p).joints) == ["elbow", "shoulder", "wrist"]
    with pytest.raises(ModelFileError, match=r"no_slew.yaml: joints: no models for 'slew' \(needed: slew, "
                       r"shoulder, elbow, wrist; the file has shoulder, elbow, wrist\)"):
        load_models(p, require_joints=("slew", "shoulder", "elbow", "wrist"))
    assert sorted(load_models(require_joints=("slew", "shoulder", "elbow", "wrist")).joints) == [
        "elbow", "shoulder", "slew", "wrist"]


def test_integrator_keys_round_trip_and_a_false_integrator_is_refused(tmp_path: Path) -> None:
    """``integrator: true`` (pole fixed at 1, arm_dbm_model.integrator) and ``rt2_velocity`` are kept."""
    ms = load_models()
    from arm_dbm_model.tf import TransferFunction

    ms.joints["slew"].linear = TransferFunction((-1.44, 0.44), (0.02,), 1)
    ms.joints["slew"].linear_stats.update({"integrator": True, "rt2_velocity": 0.95, "rt2": 0.999})
    p = tmp_path / "m.yaml"
    save_models(ms, p)
    back = load_models(p)
    assert back.joints["slew"].linear_stats["integrator"] is True
    assert back.joints["slew"].linear_stats["rt2_velocity"] == 0.95
    lin = {"structure": [2, 1, 1], "a": [-1.5, 0.44], "b": [0.02], "integrator": True}
    with pytest.raises(ModelFileError, match=r"slew.linear.integrator: true needs a pole at 1"):
        models_from_dict({"joints": {"slew": {"linear": lin}}}, "f.yaml")
    lin = {"structure": [2, 1, 1], "a": [-1.44, 0.44], "b": [0.02], "integrator": "yes"}
    with pytest.raises(ModelFileError, match=r"integrator: must be true or false"):
        models_from_dict({"joints": {"slew": {"linear": lin}}}, "f.yaml")
