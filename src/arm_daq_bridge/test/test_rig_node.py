"""The bridge node's ``rig``/``rig_seed`` parameters: a bad rig spec is exit 2 with the key named."""

from __future__ import annotations

import subprocess
from pathlib import Path
from typing import Any

import pytest

pytestmark = pytest.mark.ros


@pytest.mark.parametrize("text,needle", [
    ("format: armlab-rig/1\nlinks: {mass_factor: {slew: 1, shoulder: 1, elbow: 1, wrist: [1.3, 1.1]}}\n",
     "links.mass_factor.wrist: range [lo, hi] needs lo <= hi, got [1.3, 1.1]"),
    ("format: armlab-rig/1\ndriver: {brake_lag: 0.1}\n", "driver: unknown key(s) ['brake_lag']"),
    (None, "rig spec file not found"),
])
def test_bad_rig_spec_exits_2_naming_the_key(ros2_exe: Any, ros_env: dict[str, str], tmp_path: Path,
                                             text: str | None, needle: str) -> None:
    spec = tmp_path / "rig.yaml"
    if text is not None:
        spec.write_text(text)
    res = subprocess.run([ros2_exe("arm_daq_bridge", "daq_bridge"), "--ros-args", "-p", f"rig:={spec}",
                          "-p", "timing:=lockstep"], env=ros_env, capture_output=True, text=True, timeout=30)
    assert res.returncode == 2, res.stdout + res.stderr
    assert f"error: {'rig spec ' + str(spec) if text else 'rig: rig spec file not found'}" in res.stderr
    assert needle in res.stderr and "Traceback" not in res.stderr
    assert "sample loop" not in res.stdout  # nothing ran: the arm never moved
