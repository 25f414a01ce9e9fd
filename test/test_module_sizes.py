"""No module under src/*/ (tests aside) is over 500 lines, save the compiled SRIV kernel.

A module that grows past this is several ideas in one file: split it (CONTRIBUTING.md, layout).
The numba kernel (arm_dbm_model/sriv_kernel.py) stays one file: its jitted functions call each
other and are compiled and cached together.
"""
from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LIMIT = 500
EXEMPT = {"src/arm_dbm_model/arm_dbm_model/sriv_kernel.py"}


def _modules() -> list[Path]:
    return sorted(p for p in ROOT.glob("src/*/*/**/*.py")
                  if "test" not in p.relative_to(ROOT).parts[2:] and p.name != "setup.py")


def test_the_walk_finds_the_packages_modules() -> None:
    rel = {str(p.relative_to(ROOT)) for p in _modules()}
    assert "src/arm_daq_bridge/arm_daq_bridge/node.py" in rel
    assert "src/arm_supervisor/arm_supervisor/bag/reader.py" in rel  # subpackages too
    assert not any("/test/" in r for r in rel)


def test_no_module_over_500_lines() -> None:
    big = {str(p.relative_to(ROOT)): n for p in _modules()
           if (n := len(p.read_text(encoding="utf-8").splitlines())) > LIMIT}
    assert set(big) <= EXEMPT, {k: v for k, v in big.items() if k not in EXEMPT}
