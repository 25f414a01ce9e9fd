"""Potentiometer calibration: file round trip, fitting, the calibrate tool, errors."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from arm_daq_bridge.backend import BackendConfigError
from arm_daq_bridge.calibrate_cli import main
from arm_daq_bridge.calibration import (
    Calibration,
    JointCalibration,
    fit_joint,
    load_calibration,
    parse_calibration,
    save_calibration,
)
from arm_daq_bridge.simcommon import PotModel

NAMES = ["slew", "shoulder", "elbow", "wrist"]


def test_round_trip(tmp_path: Path) -> None:
    cal = Calibration(tuple(JointCalibration(1.1 + i, -2.0 + i, (0.1, 4.9)) for i in range(4)))
    save_calibration(cal, tmp_path / "c.yaml")
    assert load_calibration(tmp_path / "c.yaml") == cal


def test_two_point_fit_is_exact_and_lsq_recovers_noisy_line() -> None:
    fit = fit_joint([1.0, 4.0], [math.radians(-30), math.radians(60)])
    assert fit.calibration.angle(2.5) == pytest.approx(math.radians(15))
    assert fit.rms == pytest.approx(0.0, abs=1e-12)
    rng = np.random.default_rng(0)
    v = np.linspace(0.5, 4.5, 20)
    a = 1.3 * v - 3.2 + rng.normal(0, 1e-3, v.size)
    fit = fit_joint(v, a)
    assert fit.calibration.gain == pytest.approx(1.3, rel=2e-3)
    assert fit.calibration.offset == pytest.approx(-3.2, abs=5e-3)
    assert 5e-4 < fit.rms < 2e-3


def test_fit_from_simulated_pots_recovers_their_calibration() -> None:
    """Poses recorded through the simulated pots (noise + 12 bits) give the sim's own calibration."""
    pot = PotModel()
    rng = np.random.default_rng(5)
    angles = np.radians(np.linspace(-150, 150, 13))
    volts = [pot.volts(np.full(4, a), rng)[0] for a in angles]
    fit = fit_joint(volts, angles)
    truth = pot.calibration()["slew"]
    assert fit.calibration.gain == pytest.approx(truth["gain"], rel=1e-3)
    assert math.degrees(fit.rms) < 0.1


@pytest.mark.parametrize("volts,angles,match", [
    ([1.0], [0.0], "at least two"),
    ([1.0, 1.01], [0.0, 1.0], "span only"),
    ([1.0, float("nan")], [0.0, 1.0], "finite"),
])
def test_fit_errors(volts: list[float], angles: list[float], match: str) -> None:
    with pytest.raises(BackendConfigError, match=match):
        fit_joint(volts, angles)


def test_parse_errors_name_the_key() -> None:
    good = {n: {"gain": 1.0, "offset": 0.0, "travel": [0.1, 4.9]} for n in NAMES}
    assert parse_calibration({"joints": good}).joints[0].gain == 1.0
    with pytest.raises(BackendConfigError, match=r"joints\.elbow\.gain: must be non-zero"):
        parse_calibration({"joints": dict(good, elbow={"gain": 0, "offset": 0.0, "travel": [0.1, 4.9]})})
    with pytest.raises(BackendConfigError, match=r"joints\.wrist\.travel: v_min must be < v_max"):
        parse_calibration({"joints": dict(good, wrist={"gain": 1, "offset": 0.0, "travel": [4.9, 0.1]})})
    with pytest.raises(BackendConfigError, match="unknown joint"):
        parse_calibration({"joints": dict(good, hand=good["slew"])})


def test_calibrate_cli_writes_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    poses = {"joints": {n: [[1.0, -60.0], [2.5, 0.0], [4.0, 60.0]] for n in NAMES}}
    (tmp_path / "p.yaml").write_text(yaml.safe_dump(poses))
    assert main(["--poses", str(tmp_path / "p.yaml"), "--out", str(tmp_path / "c.yaml")]) == 0
    cal = load_calibration(tmp_path / "c.yaml")
    assert math.degrees(cal.joints[2].angle(3.25)) == pytest.approx(30.0)
    assert "wrote" in capsys.readouterr().out


def test_calibrate_cli_base_and_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    base = Calibration(tuple(JointCalibration(2.0, -5.0, (0.02, 4.98)) for _ in range(4)))
    save_calibration(base, tmp_path / "base.yaml")
    (tmp_path / "p.yaml").write_text(yaml.safe_dump({"joints": {"slew": [[1.0, 0.0], [2.0, 45.0]]}}))
    out = tmp_path / "c.yaml"
    args = ["--poses", str(tmp_path / "p.yaml"), "--out", str(out), "--base", str(tmp_path / "base.yaml")]
    assert main(args) == 0
    cal = load_calibration(out)
    assert cal.joints[1] == base.joints[1] and cal.joints[0] != base.joints[0]
    out.unlink()
    assert main(["--poses", str(tmp_path / "p.yaml"), "--out", str(out)]) == 2  # no base for the rest
    assert "error: " in capsys.readouterr().err and not out.exists()
    (tmp_path / "bad.yaml").write_text(yaml.safe_dump({"joints": {"slew": [[1.0, "x"], [2.0, 45.0]]}}))
    assert main(["--poses", str(tmp_path / "bad.yaml"), "--out", str(out)]) == 2
    assert "joints.slew[0].angle_deg: must be a finite number" in capsys.readouterr().err
    assert main(["--poses", str(tmp_path / "none.yaml"), "--out", str(out)]) == 2
    assert f"poses file not found: {tmp_path / 'none.yaml'}" in capsys.readouterr().err
    (tmp_path / "broken.yaml").write_text("joints: [1, 2\n")
    assert main(["--poses", str(tmp_path / "broken.yaml"), "--out", str(out)]) == 2
    assert f"poses file {tmp_path / 'broken.yaml'}:" in capsys.readouterr().err and not out.exists()
