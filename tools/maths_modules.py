#!/usr/bin/env python3
"""Which modules are maths/logic (ROS-free) and which are ROS shells: the one definition.

Used by tools/lint.sh (mypy strictness), the coverage floor (tools/run_tests.sh) and the test
that imports every maths module with rclpy made unimportable (test/test_maths_without_rclpy.py).

A ROS shell is a node or command-line front end: ``node.py``, ``*_node.py``, ``*_cli.py``,
``ros_common.py`` (the executables ``move``, ``identify`` and ``graph`` of arm_supervisor are
``move_node.py``, ``identify_node.py``, ``graph_cli.py``). Every other module of a package is
maths/logic and must import without rclpy; there is no exception list.
"""
from __future__ import annotations

import fnmatch
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("arm_description", "arm_fem_model", "arm_dbm_model", "arm_daq_bridge", "arm_supervisor")
STRICT_PACKAGES = ("arm_description", "arm_fem_model", "arm_dbm_model")
SHELL_PATTERNS = ("node.py", "*_node.py", "*_cli.py", "ros_common.py")


def is_shell(pkg: str, path: Path) -> bool:
    """Tell whether ``path`` (a module of ``pkg``) is a ROS shell: its name matches a shell pattern."""
    del pkg  # the rule is the same for every package
    return any(fnmatch.fnmatch(path.name, p) for p in SHELL_PATTERNS)


def modules(pkg: str) -> list[Path]:
    base = ROOT / "src" / pkg / pkg
    return sorted(p for p in base.rglob("*.py") if "test" not in p.relative_to(base).parts)


def maths_files(pkgs: tuple[str, ...] = PACKAGES) -> list[Path]:
    return [p for pkg in pkgs for p in modules(pkg) if not is_shell(pkg, p)]


def shell_files(pkgs: tuple[str, ...] = PACKAGES) -> list[Path]:
    return [p for pkg in pkgs for p in modules(pkg) if is_shell(pkg, p)]


def dotted(path: Path) -> str:
    rel = path.relative_to(ROOT / "src")
    parts = rel.with_suffix("").parts[1:]
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def main(argv: list[str]) -> int:
    rel = lambda ps: [str(p.relative_to(ROOT)) for p in ps]  # noqa: E731
    if argv == ["--strict-files"]:
        print("\n".join(rel(maths_files(STRICT_PACKAGES))))
    elif argv == ["--loose-files"]:
        loose = shell_files() + [p for p in maths_files() if p not in maths_files(STRICT_PACKAGES)]
        print("\n".join(rel(sorted(loose))))
    elif argv == ["--maths-modules"]:
        print("\n".join(dotted(p) for p in maths_files()))
    elif argv == ["--coverage-omit"]:
        print(",".join(rel(shell_files())))
    else:
        print(__doc__)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
