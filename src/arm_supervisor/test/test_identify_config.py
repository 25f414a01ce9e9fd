"""identify's configuration of the fit (gravity-aware joints) and its sanity-check warnings (ROS-free)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from arm_dbm_model.identification import IdentifyOptions, Series, identify
from arm_dbm_model.models_io import load_models, save_models
from arm_dbm_model.opinput import sanity_flags
from arm_dbm_model.prbs import prbs_binary
from arm_dbm_model.tf import TransferFunction
from arm_description.interfaces import JOINT_NAMES
from arm_supervisor.identify_config import build_config
from arm_supervisor.identify_fit import FitError, FitSettings, fit_experiment, write_report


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


def test_flags_of_the_fit_become_warnings_in_the_report(tmp_path: Path) -> None:
    """An unstable shoulder (issue 13's complex poles): flagged by the fit, listed in the report."""
    r = 1.00083  # issue 13: the shipped shoulder model's complex poles
    shoulder = TransferFunction((-2 * r * 0.99875, r * r), (0.01, 0.01), 1)
    flags, _ = sanity_flags("shoulder", shoulder)  # the truth's own flags
    assert len(flags) == 1 and "complex pole of modulus 1.00083" in flags[0]
    u = prbs_binary(600, 50.0, clock=3, seed=4)
    y = shoulder.simulate(u) + 1e-4 * np.random.default_rng(4).standard_normal(u.size)
    fit = identify(Series({"shoulder": (u, y)}), IdentifyOptions(structure=(2, 2, 1), coordinates="joint",
                                                                 speed_check=False))
    warnings = fit.flags
    assert len(warnings) == 1 and "complex pole of modulus 1.0008" in warnings[0]
    path = tmp_path / "m.yaml"
    save_models(fit.models, path)
    assert load_models(path).joints["shoulder"].linear_stats["flags"] == warnings  # and in the models file
    report = write_report(tmp_path, {"warnings": warnings, "experiment": {}, "summary": {}}, fit)
    text = report.read_text()
    assert "Sanity checks failed" in text and f"* warning: {warnings[0]}" in text
    assert fit.text.strip() in text and "fixed structure [2, 2, 1]" in text


def test_the_fit_step_writes_what_dbm_identify_fits_from_its_csv(tmp_path: Path) -> None:
    """The fit step of identify (no bag, no ROS): the models file is dbm_identify's on the CSV it wrote."""
    from arm_dbm_model import identify_cli
    from arm_dbm_model.synthetic import simulate, table2

    models = table2()
    cols = [simulate(models[j], seed=c + 3)[:2] for c, j in enumerate(JOINT_NAMES)]
    u = np.stack([c[0] for c in cols], axis=1)
    y = np.stack([c[1] + 5.0 * i for i, c in enumerate(cols)], axis=1)
    out = tmp_path / "run"
    out.mkdir()
    settings = FitSettings(out=out, models_out=tmp_path / "models" / "m.yaml", sample_time=0.04,
                           coordinates="motor", gravity_joints=("shoulder", "elbow"))
    info: dict[str, object] = {"experiment": {}, "summary": {}}
    said: list[str] = []
    fit = fit_experiment(u, y, settings, 30, [0.0, 1.5, 2.5, 0.5], info, said.append)
    assert info["fit_start"] == 30 and info["warnings"] == fit.flags
    assert info["trimmed_offset"] == [0.0, 1.5, 2.5, 0.5]
    csv = out / "identification_data.csv"
    np.testing.assert_array_equal(np.loadtxt(csv, delimiter=",", skiprows=1), np.hstack([u, y]))  # exact
    again = tmp_path / "cli.yaml"
    assert identify_cli.main([str(csv), "--out", str(again), "--coordinates", "motor", "--skip", "30",
                              "--gravity", "shoulder,elbow", "--integrator", "shoulder,elbow"]) == 0

    def body(p: Path) -> list[str]:
        return [line for line in p.read_text().splitlines() if "created:" not in line]

    assert body(settings.models_out) == body(again)
    assert (out / "fig7.png").stat().st_size > 10_000
    report = (out / "report.md").read_text()
    assert fit.text.strip() in report
    assert "gravity-aware joints (u_g(q), pole fixed at 1): shoulder, elbow" in report
    assert any(s.startswith("report: ") for s in said)
    for j in ("shoulder", "elbow"):
        assert fit.joints[j].integrator and fit.joints[j].gravity_angles
    with pytest.raises(FitError, match="only 150 samples after"):
        fit_experiment(u[:180], y[:180], settings, 30, None, {}, said.append)
