"""The workspace as colcon builds it and as `ros2 run` / the ros2 front-end find it."""

from __future__ import annotations

import ast
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("arm_description", "arm_fem_model", "arm_dbm_model", "arm_daq_bridge", "arm_supervisor")
FRONTEND = ROOT / "tools" / "ros2"


def declared_executables(pkg: str) -> list[str]:
    """Console scripts declared in src/<pkg>/setup.py (parsed, not imported)."""
    tree = ast.parse((ROOT / "src" / pkg / "setup.py").read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Dict):
            for key, value in zip(node.keys, node.values):
                if isinstance(key, ast.Constant) and key.value == "console_scripts":
                    assert isinstance(value, ast.List)
                    return [str(ast.literal_eval(e)).split("=")[0].strip() for e in value.elts]
    raise AssertionError(f"{pkg}/setup.py declares no console_scripts")


def install_prefix(pkg: str) -> Path:
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if prefix and (Path(prefix) / "share/ament_index/resource_index/packages" / pkg).is_file():
            return Path(prefix)
    pytest.fail(f"{pkg} is not on AMENT_PREFIX_PATH: run the tests through `make test`", pytrace=False)


@pytest.mark.parametrize("pkg", PACKAGES)
def test_package_layout(pkg: str) -> None:
    src = ROOT / "src" / pkg
    xml = (src / "package.xml").read_text()
    assert '<package format="3">' in xml and f"<name>{pkg}</name>" in xml
    assert "<build_type>ament_python</build_type>" in xml
    cfg = (src / "setup.cfg").read_text()
    assert f"script_dir=$base/lib/{pkg}" in cfg and f"install_scripts=$base/lib/{pkg}" in cfg
    assert (src / "resource" / pkg).is_file()
    assert (src / pkg / "__init__.py").is_file()


@pytest.mark.parametrize("pkg", PACKAGES)
def test_colcon_installed_every_executable_where_ros2_run_looks(pkg: str) -> None:
    prefix = install_prefix(pkg)
    assert (prefix / "share" / pkg / "package.xml").is_file()
    exes = declared_executables(pkg)
    assert exes, pkg
    for exe in exes:
        path = prefix / "lib" / pkg / exe
        assert path.is_file() and os.access(path, os.X_OK), f"{path} missing"


def frontend(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, str(FRONTEND), *args], capture_output=True, text=True,
                          env=env if env is not None else dict(os.environ), timeout=120)


def test_frontend_pkg_list_and_executables() -> None:
    out = frontend("pkg", "list")
    assert out.returncode == 0, out.stderr
    assert set(PACKAGES) <= set(out.stdout.split())
    out = frontend("pkg", "executables", "arm_description")
    assert out.returncode == 0, out.stderr
    assert "arm_description kinematics" in out.stdout.splitlines()
    out = frontend("pkg", "executables", "no_such_pkg")
    assert out.returncode != 0 and "not found" in out.stderr


def test_frontend_run_passes_arguments_and_keeps_exit_code(ros_env: dict[str, str]) -> None:
    out = frontend("run", "arm_description", "kinematics", "fk", "--theta", "0", "0", "0", "0", env=ros_env)
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    arm_reach = 0.2175 + 0.208 + 0.15
    assert abs(data["xyz"][0] - arm_reach) < 1e-9 and abs(data["xyz"][1] - 0.385) < 1e-9
    bad = frontend("run", "arm_description", "kinematics", "fk", "--theta", "nan", "0", "0", "0", env=ros_env)
    assert bad.returncode == 2 and "error" in bad.stderr.lower()
    missing = frontend("run", "arm_description", "no_such_exe", env=ros_env)
    assert missing.returncode != 0 and "No executable found" in missing.stderr
    nopkg = frontend("run", "no_such_pkg", "x", env=ros_env)
    assert nopkg.returncode != 0 and "not found" in nopkg.stderr


def test_frontend_never_shadows_a_real_ros2cli(tmp_path: Path) -> None:
    real = tmp_path / "bin" / "ros2"
    real.parent.mkdir()
    real.write_text("#!/bin/sh\necho real-ros2cli \"$@\"\nexit 7\n")
    real.chmod(0o755)
    env = dict(os.environ)
    env["PATH"] = f"{real.parent}{os.pathsep}{env.get('PATH', '')}"
    out = frontend("pkg", "list", env=env)
    assert out.returncode == 7
    assert out.stdout.strip() == "real-ros2cli pkg list"


def test_frontend_forwards_sigterm_to_the_executable_and_keeps_its_status(tmp_path: Path) -> None:
    """`kill PID` on `ros2 run ...` must reach the node (not leave it running) and keep its exit code."""
    import signal
    import time

    prefix = tmp_path / "ws"
    (prefix / "share/ament_index/resource_index/packages").mkdir(parents=True)
    (prefix / "share/ament_index/resource_index/packages/demo_pkg").write_text("")
    exe = prefix / "lib" / "demo_pkg" / "sleeper"
    exe.parent.mkdir(parents=True)
    marker = tmp_path / "got-term"
    exe.write_text(f"#!{sys.executable}\nimport signal, sys, time\n"
                   f"def h(s, f):\n    open({str(marker)!r}, 'w').write('term')\n    sys.exit(5)\n"
                   "signal.signal(signal.SIGTERM, h)\nprint('ready', flush=True)\ntime.sleep(60)\n")
    exe.chmod(0o755)
    env = dict(os.environ, AMENT_PREFIX_PATH=str(prefix))
    proc = subprocess.Popen([sys.executable, str(FRONTEND), "run", "demo_pkg", "sleeper"], env=env,
                            stdout=subprocess.PIPE, text=True, start_new_session=True)
    assert proc.stdout is not None and proc.stdout.readline().strip() == "ready"
    time.sleep(0.2)
    proc.send_signal(signal.SIGTERM)  # only the front-end's PID, not its process group
    assert proc.wait(timeout=20) == 5
    assert marker.read_text() == "term"


def test_frontend_gives_executables_the_loopback_dds_profile_unless_one_is_set(tmp_path: Path) -> None:
    """``ros2 run`` / ``topic`` / ``bag`` from a shell without tools/ros_env.sh still bind DDS to loopback."""
    pre = tmp_path / "prefix"
    (pre / "share/ament_index/resource_index/packages").mkdir(parents=True)
    (pre / "share/ament_index/resource_index/packages/envdump").write_text("")
    exe = pre / "lib/envdump/envdump"
    exe.parent.mkdir(parents=True)
    exe.write_text("#!/bin/sh\necho \"profile=$FASTRTPS_DEFAULT_PROFILES_FILE\"\n")
    exe.chmod(0o755)
    env = {k: v for k, v in os.environ.items() if k != "FASTRTPS_DEFAULT_PROFILES_FILE"}
    env["AMENT_PREFIX_PATH"] = f"{pre}{os.pathsep}{env.get('AMENT_PREFIX_PATH', '')}"
    out = frontend("run", "envdump", "envdump", env=env)
    assert out.returncode == 0, out.stderr
    shipped = install_prefix("arm_supervisor") / "share/arm_supervisor/config/fastdds_discovery.xml"
    assert out.stdout.strip() == f"profile={shipped}" and shipped.is_file()
    out = frontend("run", "envdump", "envdump", env={**env, "FASTRTPS_DEFAULT_PROFILES_FILE": "/x/two.xml"})
    assert out.stdout.strip() == "profile=/x/two.xml"
