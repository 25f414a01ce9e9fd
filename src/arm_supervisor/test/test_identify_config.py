"""identify's configuration of the fit (gravity-aware joints) and its sanity-check warnings (ROS-free)."""

from __future__ import annotations

from pathlib import Path

import pytest

from arm_dbm_model.models_io import JointModels, ModelSet, save_models
from arm_dbm_model.opinput import sanity_flags
from arm_dbm_model.tf import TransferFunction
from arm_supervisor.identify import build_config, model_warnings, write_report


def test_gravity_joints_follow_the_gravity_offset(tmp_path: Path) -> None:
    cfg, _ = build_config(["--plant", "physics", "--out", str(tmp_path / "a")])
    # The slew's axis is vertical: no gravity-holding input, no u_g.
    assert cfg.gravity_joints == ("shoulder", "elbow", "wrist") and cfg.fit_from_band
    assert cfg.experiment.joints[2].offset == pytest.approx(12.38, abs=0.05)  # issue 13's elbow offset
    cfg, _ = build_config(["--plant", "table2", "--out", str(tmp_path / "b")])
    assert cfg.gravity_joints == () and not cfg.fit_from_band  # Table 2: no gravity, deviations from release
    cfg, _ = build_config(["--plant", "physics", "--gravity-model", "off", "--out", str(tmp_path / "c")])
    assert cfg.gravity_joints == ()
    cfg, _ = build_config(["--plant", "table2", "--gravity-model", "on", "--out", str(tmp_path / "d")])
    assert cfg.gravity_joints == ("shoulder", "elbow", "wrist")


def test_flags_of_the_models_file_become_warnings_in_the_report(tmp_path: Path) -> None:
    r = 1.00083  # issue 13: the shipped shoulder model's complex poles
    shoulder = TransferFunction((-2 * r * 0.99875, r * r), (0.01, 0.01), 1)
    flags, checks = sanity_flags("shoulder", shoulder)
    ms = ModelSet({"shoulder": JointModels(linear=shoulder, linear_stats={"flags": flags, "checks": checks})})
    path = tmp_path / "m.yaml"
    save_models(ms, path)
    warnings = model_warnings(path)
    assert len(warnings) == 1 and "complex pole of modulus 1.00083" in warnings[0]
    assert model_warnings(tmp_path / "missing.yaml") == []
    report = write_report(tmp_path, {"warnings": warnings, "experiment": {}, "summary": {}}, "fit text")
    text = report.read_text()
    assert "Sanity checks failed" in text and "1.00083" in text
