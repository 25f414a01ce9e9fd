"""Every maths/logic module imports with rclpy made unimportable (tools/maths_modules.py decides)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))
import maths_modules  # noqa: E402

BLOCKER = """
import importlib.abc, sys
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name == "rclpy" or name.startswith("rclpy."):
            raise ImportError("rclpy is blocked in this test: maths modules must not need it")
        return None
sys.meta_path.insert(0, Block())
import importlib
for mod in sys.argv[1:]:
    importlib.import_module(mod)
assert not any(m == "rclpy" or m.startswith("rclpy.") for m in sys.modules)
print("imported", len(sys.argv) - 1)
"""


def run_blocked(mods: list[str]) -> subprocess.CompletedProcess[str]:
    path = ":".join(str(ROOT / "src" / p) for p in maths_modules.PACKAGES)
    return subprocess.run([sys.executable, "-c", BLOCKER, *mods], capture_output=True, text=True,
                          env={"PYTHONPATH": path, "PATH": "/usr/bin:/bin", "MPLBACKEND": "Agg"}, timeout=300)


def test_every_maths_module_imports_without_rclpy() -> None:
    mods = [maths_modules.dotted(p) for p in maths_modules.maths_files()]
    assert len(mods) > 20
    out = run_blocked(mods)
    assert out.returncode == 0, out.stderr[-3000:]
    assert f"imported {len(mods)}" in out.stdout


def test_the_blocker_does_block_a_ros_shell() -> None:
    out = run_blocked(["arm_description.ros_common"])
    assert out.returncode != 0 and "rclpy is blocked" in out.stderr


@pytest.mark.parametrize("pkg", maths_modules.PACKAGES)
def test_each_package_has_maths_and_shells_separated(pkg: str) -> None:
    files = maths_modules.modules(pkg)
    assert any(not maths_modules.is_shell(pkg, p) for p in files)
