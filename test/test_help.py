"""``<exe> --help`` on every console script: usage, exit 0, nothing started, no file written.

The executables are read from the packages' ``setup.py`` (``entry_points["console_scripts"]``),
so a new one is covered without touching this file. Each runs as its own process (the
``ros_process`` fixture: the network rule) in an empty working directory, with ``ROS_HOME`` and
``ROS_LOG_DIR`` pointed at folders that must not appear (rclpy.init creates its log file there, so a
node that got as far as rclpy.init fails the test). A bad option still exits 2. The nodes' parameter
tables (``arm_description.cli_help``) are checked against what each node really declares.
"""

from __future__ import annotations

import ast
import re
import subprocess
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from arm_description.cli_help import PARAMETERS_HEADING, format_value

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("arm_description", "arm_fem_model", "arm_dbm_model", "arm_daq_bridge", "arm_supervisor")
#: console scripts left out, with the reason
SKIP = {"servo": "being removed from arm_supervisor (issue 15)"}
TIMEOUT = 10.0  # s for one `--help`


def console_scripts(pkg: str) -> list[str]:
    """Names of the ``console_scripts`` of ``src/<pkg>/setup.py`` (parsed, not executed)."""
    tree = ast.parse((ROOT / "src" / pkg / "setup.py").read_text(encoding="utf-8"))
    for node in ast.walk(tree):
        if isinstance(node, ast.keyword) and node.arg == "entry_points":
            entries = ast.literal_eval(node.value)
            return [line.split("=")[0].strip() for line in entries.get("console_scripts", [])]
    return []


def _executables() -> Iterator[Any]:
    for pkg in PACKAGES:
        for name in console_scripts(pkg):
            marks = [pytest.mark.skip(reason=SKIP[name])] if name in SKIP else []
            yield pytest.param(pkg, name, id=f"{pkg}/{name}", marks=marks)


EXECUTABLES = list(_executables())
_HELP: dict[str, str] = {}  # help output per executable, for the bad-option test


def test_every_package_has_console_scripts() -> None:
    """The parser above finds them (else every parametrised test below would silently vanish)."""
    names = {p.values[1] for p in EXECUTABLES}
    assert {"daq_bridge", "fem_feedforward", "dbm_feedforward", "recorder", "move", "identify",
            "graph", "kinematics", "calibrate", "dbm_identify", "fem_offline"} <= names
    assert all(console_scripts(pkg) for pkg in PACKAGES)


def _tree(path: Path) -> set[str]:
    return {str(p.relative_to(path)) for p in path.rglob("*")} if path.exists() else set()


def _run(ros_process: Callable[..., subprocess.Popen[Any]], exe: str, args: list[str],
         tmp_path: Path) -> tuple[int, str, Path]:
    cwd = tmp_path / "cwd"
    cwd.mkdir(parents=True)
    env = {"ROS_HOME": str(tmp_path / "ros_home"), "ROS_LOG_DIR": str(tmp_path / "ros_log")}
    proc = ros_process([exe, *args], env=env, cwd=cwd)
    try:
        out, _ = proc.communicate(timeout=TIMEOUT)
    except subprocess.TimeoutExpired:
        pytest.fail(f"{Path(exe).name} {' '.join(args)}: still running after {TIMEOUT:g} s "
                    "(it started instead of printing its usage)", pytrace=False)
    return proc.returncode, out, cwd


@pytest.mark.parametrize("pkg, name", EXECUTABLES)
def test_help_prints_usage_exits_0_and_writes_nothing(
        pkg: str, name: str, ros_process: Callable[..., subprocess.Popen[Any]],
        ros2_exe: Callable[[str, str], str], tmp_path: Path) -> None:
    runs_before = _tree(ROOT / "runs")
    code, out, cwd = _run(ros_process, ros2_exe(pkg, name), ["--help"], tmp_path)
    _HELP[name] = out
    assert code == 0, f"{name} --help: exit {code}\n{out}"
    assert "usage" in out.lower() or name in out, out
    assert "Traceback" not in out, out
    assert sorted(p.name for p in cwd.iterdir()) == [], f"{name} --help wrote into its working directory"
    assert not (tmp_path / "ros_log").exists() and not (tmp_path / "ros_home").exists(), \
        f"{name} --help got as far as rclpy.init (it created the ROS log folder)"
    assert _tree(ROOT / "runs") == runs_before, f"{name} --help wrote under runs/"


@pytest.mark.parametrize("pkg, name", EXECUTABLES)
def test_bad_option_still_exits_2(pkg: str, name: str, ros_process: Callable[..., subprocess.Popen[Any]],
                                  ros2_exe: Callable[[str, str], str], tmp_path: Path) -> None:
    """Executables that take options (argparse's ``options:`` in their help) refuse an unknown one."""
    exe = ros2_exe(pkg, name)
    if name not in _HELP:  # run alone (-k): get the help first
        _HELP[name] = _run(ros_process, exe, ["--help"], tmp_path / "help")[1]
    if not re.search(r"^options:", _HELP[name], re.MULTILINE):
        pytest.skip(f"{name} is a node without command-line options (ROS arguments only)")
    runs_before = _tree(ROOT / "runs")
    code, out, cwd = _run(ros_process, exe, ["--no-such-option"], tmp_path / "bad")
    assert code == 2, f"{name} --no-such-option: exit {code}\n{out}"
    assert "error" in out.lower() and "Traceback" not in out, out
    assert sorted(p.name for p in cwd.iterdir()) == []
    assert _tree(ROOT / "runs") == runs_before


def test_graph_lists_the_options_it_passes_to_move(
        ros_process: Callable[..., subprocess.Popen[Any]], ros2_exe: Callable[[str, str], str],
        tmp_path: Path) -> None:
    """``graph -- --help``: move's options (checked by move's parser before graph starts anything)."""
    runs_before = _tree(ROOT / "runs")
    code, out, cwd = _run(ros_process, ros2_exe("arm_supervisor", "graph"), ["--", "--help"], tmp_path)
    assert code == 0, out
    assert out.startswith("usage: graph --") and "--goal-pitch DEG" in out and "--summary FILE" in out, out
    assert sorted(p.name for p in cwd.iterdir()) == [] and _tree(ROOT / "runs") == runs_before
    assert not (tmp_path / "ros_log").exists()


# --- the parameter tables of the nodes' help against what the nodes declare ------------------------

def _help_table(text: str) -> dict[str, str]:
    """The parameter table of a ``--help`` output: name -> default as printed."""
    assert PARAMETERS_HEADING in text, text
    table = {}
    for line in text.split(PARAMETERS_HEADING, 1)[1].strip("\n").split("\n\n")[0].splitlines():
        cells = re.split(r"\s{2,}", line.strip())
        table[cells[0]] = cells[1]
    return table


def _declared(node: Any, bare: Any) -> dict[str, Any]:
    """The node's own parameters (not rclpy's, which every node has) and their values."""
    from rclpy.exceptions import ParameterUninitializedException

    names = set(node.list_parameters([], 0).names) - set(bare.list_parameters([], 0).names)
    out: dict[str, Any] = {}
    for n in names:
        try:
            value = node.get_parameter(n).value
        except ParameterUninitializedException:
            value = None
        scalar = value is None or isinstance(value, (str, bool, int, float))
        out[n] = value if scalar else list(value)  # arrays come back as array.array
    return out


def _make_bridge(ctx: Any, tmp_path: Path) -> tuple[Any, Callable[[], None]]:
    from rclpy.parameter import Parameter

    from arm_daq_bridge.node import DaqBridgeNode

    node = DaqBridgeNode(context=ctx, parameter_overrides=[Parameter("discovery_wait", value=0.1)])
    return node, lambda: node.shutdown()


def _make_recorder(ctx: Any, tmp_path: Path) -> tuple[Any, Callable[[], None]]:
    from arm_supervisor.recorder_node import Recorder

    node = Recorder(output=str(tmp_path / "bag"), context=ctx)  # the argument, not the parameter
    return node, lambda: node.finish()


def _make_move(ctx: Any, tmp_path: Path) -> tuple[Any, Callable[[], None]]:
    import rclpy

    from arm_supervisor.move_node import declare

    node = rclpy.create_node("move", context=ctx)
    declare(node)
    return node, lambda: None


def _simple(module: str, cls: str) -> Callable[[Any, Path], tuple[Any, Callable[[], None]]]:
    def make(ctx: Any, tmp_path: Path) -> tuple[Any, Callable[[], None]]:
        import importlib

        node = getattr(importlib.import_module(module), cls)(context=ctx)
        return node, lambda: None
    return make


NODES = {  # executable: (package, node factory, parameters not compared by value)
    "daq_bridge": ("arm_daq_bridge", _make_bridge, {"discovery_wait", "command_max_age", "watchdog_samples"}),
    "fem_feedforward": ("arm_fem_model", _simple("arm_fem_model.node", "FemFeedforwardNode"), set()),
    "dbm_feedforward": ("arm_dbm_model", _simple("arm_dbm_model.node", "DbmFeedforwardNode"), set()),
    "recorder": ("arm_supervisor", _make_recorder, set()),
    "move": ("arm_supervisor", _make_move, set()),
}


@pytest.mark.parametrize("name", sorted(NODES))
def test_help_lists_every_declared_parameter_with_its_default(
        name: str, rclpy_context: Any, tmp_path: Path, ros_process: Callable[..., subprocess.Popen[Any]],
        ros2_exe: Callable[[str, str], str]) -> None:
    import rclpy

    pkg, make, overridden = NODES[name]
    code, out, _ = _run(ros_process, ros2_exe(pkg, name), ["--help"], tmp_path / "help")
    assert code == 0, out
    table = _help_table(out)
    bare = rclpy.create_node("bare", context=rclpy_context)
    node, close = make(rclpy_context, tmp_path)
    try:
        declared = _declared(node, bare)
    finally:
        close()
        node.destroy_node()
        bare.destroy_node()
    assert sorted(table) == sorted(declared), f"{name} --help lists other parameters than it declares"
    if name == "daq_bridge":  # the one computed default: half a sample period
        assert table["command_max_age"] == "0.5/rate"
        assert declared["command_max_age"] == pytest.approx(0.5 / declared["rate"])
        assert table["watchdog_samples"] == "max(2, 0.08*rate)"
        assert declared["watchdog_samples"] == max(2, round(0.08 * declared["rate"]))
    for key, value in declared.items():
        if key in overridden or value is None:  # None: an unset array (recorder topics: "(unset)")
            continue
        assert table[key] == format_value(value), \
            f"{name}: {key} default printed {table[key]!r}, declared {value!r}"
