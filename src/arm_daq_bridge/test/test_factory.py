"""Settings validation and the no-ROS rule of the maths modules."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from arm_daq_bridge.backend import BackendConfigError
from arm_daq_bridge.factory import Settings, make_bridge

ROOT = Path(__file__).resolve().parents[3]


@pytest.mark.parametrize("kw,match", [
    ({"backend": "arduino"}, "backend: must be one of"),
    ({"timing": "lockstep", "backend": "nidaqmx"}, "lockstep needs the simulated backend"),
    ({"initial_positions": (0.0, 1.0)}, "initial_positions: need 4"),
    ({"rate": 0.0}, r"rate: must be a finite number in \[2, 2000\] Hz"),
    ({"input_delay": (0, 1.5, 0, 0)}, "input_delay"),
    ({"plant": "table2", "rate": 50.0}, "identified at 0.04 s"),
    ({"backend": "composite"}, "channel_map_file: required"),
    ({"torque_constant": "guessed"}, "torque_constant"),
    ({"physics_dt": 0.003}, "physics_dt: must divide"),
])
def test_bad_settings_name_the_key(kw: dict[str, object], match: str) -> None:
    with pytest.raises(BackendConfigError, match=match):
        make_bridge(Settings(**kw))  # type: ignore[arg-type]


def test_table2_plant_via_factory() -> None:
    b = make_bridge(Settings(plant="table2", table2_model="linear"))
    b.open()
    s = b.sense(0)
    assert s is not None and b.backend.name == "sim/table2"


def test_modules_import_without_rclpy() -> None:
    code = ("import sys; sys.modules['rclpy'] = None\n"
            "import arm_daq_bridge.bridge, arm_daq_bridge.safety, arm_daq_bridge.sim_physics, "
            "arm_daq_bridge.sim_table2, arm_daq_bridge.calibration, arm_daq_bridge.composite, "
            "arm_daq_bridge.factory, arm_daq_bridge.steptest, arm_daq_bridge.calibrate_cli\n"
            "print('ok')")
    paths = [str(ROOT / "src" / p) for p in ("arm_description", "arm_daq_bridge")]
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env={"PYTHONPATH": ":".join(paths), "PATH": "/usr/bin:/bin"}, timeout=60)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip().endswith("ok")
