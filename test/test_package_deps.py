"""Every package.xml declares what its modules import; every package carries the Apache-2.0 licence.

The imports are read from the source (``ast``: every ``import`` anywhere in a module, also the lazy
ones inside functions) of each package's modules and launch files (-> ``exec_depend`` or
``depend``) and of its tests (-> ``test_depend``, or an exec dependency). Import names map to
rosdep keys (``ROSDEP``) as rosdistro defines them (ROS packages by their own name; Python
libraries as rosdistro's ``python3-*`` keys, ``-pip`` where rosdistro only has the pip form).
Libraries that rosdistro has no key for are installed from PyPI by requirements.txt and listed in
``NO_ROSDEP_KEY`` with the reason; declaring an undefined key would break ``rosdep install``.
"""

from __future__ import annotations

import ast
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = sorted(p.name for p in (ROOT / "src").iterdir() if (p / "package.xml").is_file())
ROS_PACKAGES = {"rclpy", "std_msgs", "sensor_msgs", "builtin_interfaces", "std_srvs", "diagnostic_msgs",
                "trajectory_msgs", "rosgraph_msgs", "rcl_interfaces", "geometry_msgs", "launch", "launch_ros",
                "ament_index_python", "rosidl_adapter", "rosidl_parser", *PACKAGES}
ROSDEP = {
    "numpy": "python3-numpy",
    "scipy": "python3-scipy",
    "yaml": "python3-yaml",
    "matplotlib": "python3-matplotlib",
    "numba": "python3-numba",
    "llvmlite": "python3-numba",  # numba's own compiler back end (the plant kernel loads MuJoCo into it)
    "rosbags": "python3-rosbags-pip",
    "mujoco": "python3-mujoco-pip",
    "pinocchio": "pinocchio",  # a ROS package in jazzy
    "pytest": "python3-pytest",
    "websockets": "python3-websockets",
}
#: import name -> why it has no rosdep key (each is in requirements.txt)
NO_ROSDEP_KEY = {
    "mcap": "the mcap Python library (MCAP reading/writing); rosdistro has no key for it",
    "zstandard": "zstd chunk compression of MCAP; rosdistro has no Python key for it",
    "lz4": "lz4 chunk compression of MCAP (imported by mcap's reader); rosdistro has no key for it",
    "foxglove": "foxglove-sdk (the live view); rosdistro has only the C++ foxglove_sdk_vendor",
    "nidaqmx": "NI-DAQmx Python API; rosdistro has no key for it",
    "ue9": "LabJackPython's UE9 module; rosdistro has no key for it",
    "LabJackPython": "LabJackPython; rosdistro has no key for it",
}

#: imports made by name at run time, which ast cannot see: package -> {ROS package}
DYNAMIC = {
    # recorder_node.message_class / foxglove_node import message modules by type name, and
    # /robot_description is std_msgs/msg/String
    "arm_supervisor": {"std_msgs"},
}


def _imports(files: list[Path]) -> set[str]:
    out: set[str] = set()
    for f in files:
        for node in ast.walk(ast.parse(f.read_text(encoding="utf-8"), str(f))):
            if isinstance(node, ast.Import):
                out |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                out.add(node.module.split(".")[0])
    return {n for n in out if n not in sys.stdlib_module_names}


def _local(names: set[str], dirs: list[Path]) -> set[str]:
    """Names that are modules of the test directories themselves (helpers, not dependencies)."""
    return {n for n in names if any((d / f"{n}.py").is_file() for d in dirs)}


def _keys(names: set[str], where: str) -> set[str]:
    keys = set()
    for n in names:
        if n in ROS_PACKAGES:
            keys.add(n)
        elif n in ROSDEP:
            keys.add(ROSDEP[n])
        elif n not in NO_ROSDEP_KEY:
            raise AssertionError(f"{where}: import {n!r} has no rosdep mapping in this test (add it to "
                                 "ROSDEP, or to NO_ROSDEP_KEY with the reason)")
    return keys


def _declared(pkg: str) -> dict[str, set[str]]:
    root = ET.parse(ROOT / "src" / pkg / "package.xml").getroot()
    out: dict[str, set[str]] = {}
    for tag in ("depend", "exec_depend", "test_depend", "build_depend"):
        out[tag] = {e.text.strip() for e in root.findall(tag) if e.text}
    return out


@pytest.mark.parametrize("pkg", PACKAGES)
def test_package_xml_declares_what_the_modules_import(pkg: str) -> None:
    base = ROOT / "src" / pkg
    files = [p for p in (base / pkg).rglob("*.py")] + sorted((base / "launch").glob("*.py"))
    need = (_keys(_imports(files), pkg) | DYNAMIC.get(pkg, set())) - {pkg}
    d = _declared(pkg)
    missing = sorted(need - d["exec_depend"] - d["depend"])
    assert not missing, f"src/{pkg}/package.xml lacks <exec_depend> for {missing}"


@pytest.mark.parametrize("pkg", PACKAGES)
def test_package_xml_declares_what_the_tests_import(pkg: str) -> None:
    tdir = ROOT / "src" / pkg / "test"
    files = sorted(tdir.rglob("*.py"))
    names = _imports(files)
    names -= _local(names, [tdir, ROOT / "test"])
    need = _keys(names, f"{pkg} tests") - {pkg}
    d = _declared(pkg)
    missing = sorted(need - d["test_depend"] - d["exec_depend"] - d["depend"])
    assert not missing, f"src/{pkg}/package.xml lacks <test_depend> for {missing}"


@pytest.mark.parametrize("pkg", PACKAGES)
def test_licence_is_apache_2_everywhere(pkg: str) -> None:
    root = ET.parse(ROOT / "src" / pkg / "package.xml").getroot()
    assert [e.text for e in root.findall("license")] == ["Apache-2.0"]
    setup = ast.parse((ROOT / "src" / pkg / "setup.py").read_text(encoding="utf-8"))
    licences = [kw.value for node in ast.walk(setup) if isinstance(node, ast.Call)
                for kw in node.keywords if kw.arg == "license"]
    assert [ast.literal_eval(v) for v in licences] == ["Apache-2.0"]


def test_the_licence_file_is_the_apache_2_text() -> None:
    text = (ROOT / "LICENSE").read_text(encoding="utf-8")
    assert "Apache License" in text and "Version 2.0, January 2004" in text
    assert "END OF TERMS AND CONDITIONS" in text and len(text.splitlines()) == 202


def test_every_no_rosdep_library_is_in_requirements() -> None:
    req = (ROOT / "requirements.txt").read_text(encoding="utf-8").lower()
    pip_names = {"foxglove": "foxglove-sdk", "ue9": "labjackpython", "labjackpython": "labjackpython"}
    for name in NO_ROSDEP_KEY:
        if name == "lz4":  # mcap's dependency, pulled in by it
            continue
        assert pip_names.get(name.lower(), name.lower()) in req.split(), name
