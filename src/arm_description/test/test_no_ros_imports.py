"""The maths modules of arm_description work where rclpy cannot be imported."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

PKG = Path(__file__).resolve().parents[1]

SCRIPT = """
import sys

class Block:
    def find_spec(self, name, path=None, target=None):
        if name.split('.')[0] in ('rclpy', 'rcl_interfaces', 'sensor_msgs', 'trajectory_msgs'):
            raise ImportError('blocked for this test: ' + name)
        return None

sys.meta_path.insert(0, Block())
from arm_description import kinematics, kinematics_cli, params, rosenv, trajectory, urdf, interfaces
from arm_description import timelaw, trajectory_file
traj = trajectory.plan_paper_move()
assert traj.n_samples == 81
assert kinematics_cli.main(['ik', '--xyz', '0.3', '0.02', '0', '--pitch', '-87.5']) == 0
assert not any(m.split('.')[0] == 'rclpy' for m in sys.modules)
print('ok')
"""


def test_maths_modules_import_without_rclpy() -> None:
    proc = subprocess.run(
        [sys.executable, "-c", SCRIPT],
        cwd=PKG,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
        env={"PYTHONPATH": str(PKG), "PATH": "/usr/bin:/bin"},
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip().endswith("ok")
