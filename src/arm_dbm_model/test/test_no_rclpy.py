"""The maths modules import and work with rclpy made unimportable."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

PKG = Path(__file__).resolve().parents[1]

CODE = """
import sys
class Block:
    def find_spec(self, name, path=None, target=None):
        if name == 'rclpy' or name.startswith('rclpy.'):
            raise ImportError('rclpy blocked')
sys.meta_path.insert(0, Block())
import arm_dbm_model.tf, arm_dbm_model.sriv, arm_dbm_model.search, arm_dbm_model.sdp
import arm_dbm_model.sdp_estimation
import arm_dbm_model.inversion, arm_dbm_model.prbs, arm_dbm_model.models_io, arm_dbm_model.feedforward
import arm_dbm_model.identify_cli, arm_dbm_model.synthetic, arm_dbm_model.sriv_reference
assert 'rclpy' not in sys.modules
print('ok')
"""


def test_maths_modules_without_rclpy() -> None:
    r = subprocess.run(
        [sys.executable, "-c", CODE],
        cwd=PKG,
        capture_output=True,
        text=True,
        timeout=60,
        env={"PYTHONPATH": f"{PKG}:{PKG.parent / 'arm_description'}", "PATH": "/usr/bin:/bin"},
    )
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "ok"
