"""The graph command (without starting ROS), its config files and the launch files."""

from __future__ import annotations

import ast
import io
import os
import py_compile
from contextlib import redirect_stderr
from pathlib import Path
from typing import Any

import pytest
import yaml

from arm_daq_bridge.servo import DEFAULT_KI, DEFAULT_KP
from arm_supervisor import graph, graph_cli
from arm_supervisor.move_config import PARAMETERS as MOVE_PARAMETERS
from arm_supervisor.paramfile import params_yaml
from arm_supervisor.procman import ProcessSpec

PKG = Path(__file__).resolve().parents[1]
SRC = PKG.parent
CONFIG = PKG / "config"
TABLE2 = SRC / "arm_dbm_model" / "arm_dbm_model" / "config" / "table2.yaml"
LAUNCH = sorted((PKG / "launch").glob("*.launch.py"))
NODE_SOURCES = {
    "daq_bridge": SRC / "arm_daq_bridge" / "arm_daq_bridge" / "node.py",
    "fem_feedforward": SRC / "arm_fem_model" / "arm_fem_model" / "node.py",
    "dbm_feedforward": SRC / "arm_dbm_model" / "arm_dbm_model" / "node.py",
    "recorder": PKG / "arm_supervisor" / "recorder_node.py",
    "description_publisher": SRC / "arm_description" / "arm_description" / "description_node.py",
    "foxglove_bridge": PKG / "arm_supervisor" / "foxglove_node.py",
}


def load(node: str) -> dict[str, object]:
    data = yaml.safe_load((CONFIG / f"{node}.yaml").read_text())
    assert list(data) == [node], f"{node}.yaml must hold exactly the section {node}:"
    params = data[node]["ros__parameters"]
    assert isinstance(params, dict) and params
    return params


@pytest.mark.parametrize("node", list(graph.NODES))
def test_every_node_of_the_graph_has_a_config_file(node: str) -> None:
    load(node)


@pytest.mark.parametrize("node", list(NODE_SOURCES))
def test_config_keys_are_parameters_the_node_declares(node: str) -> None:
    source = NODE_SOURCES[node]
    if not source.is_file():
        pytest.skip(f"{source.name} of {node} not written yet")
    text = source.read_text()
    if node == "daq_bridge":  # the bridge declares every parameter of its table (parameters.py)
        from arm_daq_bridge.parameters import PARAMETERS

        text += "".join(f'"{name}"' for name in PARAMETERS)
    for key in load(node):
        assert f'"{key}"' in text or f"'{key}'" in text, f"{node}.yaml: {key!r} is not a parameter of {node}"


def test_bridge_servo_config_matches_the_tuned_defaults() -> None:
    p = load("daq_bridge")
    assert tuple(p["kp"]) == DEFAULT_KP and tuple(p["ki"]) == DEFAULT_KI  # type: ignore[arg-type]
    assert p["feedforward"] == "none" and p["control"] == "servo"


def test_move_config_matches_the_node_defaults() -> None:
    p = load("move")
    for key, value in p.items():
        assert key in MOVE_PARAMETERS, f"move.yaml: unknown parameter {key!r}"
        default = MOVE_PARAMETERS[key]
        assert value == default, f"move.yaml: {key} = {value!r}, node default {default!r}"


def test_bridge_config_is_the_lockstep_sim() -> None:
    p = load("daq_bridge")
    assert (p["backend"], p["plant"], p["timing"]) == ("sim", "physics", "lockstep")


@pytest.mark.parametrize("path", LAUNCH, ids=[p.name for p in LAUNCH])
def test_launch_files_compile_and_match_the_graph(path: Path, tmp_path: Path) -> None:
    """The launch file starts graph.NODES with graph.node_parameters, as graph does.

    Its arguments' defaults are the graph's option defaults, and it sets the graph's discovery
    profile (launch cannot run here: checked on its source).
    """
    py_compile.compile(str(path), cfile=str(tmp_path / "x.pyc"), doraise=True)
    text = path.read_text()
    tree = ast.parse(text)
    assert "generate_launch_description" in text
    assigned = {t.id: n.value for n in ast.walk(tree) if isinstance(n, ast.Assign)
                for t in n.targets if isinstance(t, ast.Name)}
    arguments = ast.literal_eval(assigned["ARGUMENTS"])
    dests = {a.dest for a in graph.argument_parser()._actions}
    assert set(arguments.values()) <= dests, set(arguments.values()) - dests
    assert {"plant", "feedforward", "timing", "out", "models"} <= set(arguments.values())
    calls = {ast.unparse(c.func) for c in ast.walk(tree) if isinstance(c, ast.Call)}
    assert {"graph.node_parameters", "graph.argument_parser", "defaults.get_default", "Node",
            "SetEnvironmentVariable", "DeclareLaunchArgument", "OpaqueFunction"} <= calls
    assert "graph.NODES.items()" in text and "FASTRTPS_DEFAULT_PROFILES_FILE" in text
    assert "fastdds_discovery.xml" in text and "Shutdown" in text


def test_launch_parameters_are_the_graphs(tmp_path: Path) -> None:
    """What the launch file computes (node_parameters) is what graph writes into its params files."""
    env = fake_prefix(tmp_path)
    for argv in ([], ["--plant", "table2", "--feedforward", "dbm", "--timing", "realtime"]):
        ns, unknown = graph.argument_parser().parse_known_args(argv)
        out = tmp_path / f"out{len(argv)}"
        specs, _ = graph.build_specs(ns, unknown, out, env)
        chosen = graph.node_parameters(ns, out, env)["params"]
        for spec in specs:
            assert node_params(spec) == chosen[spec.name], spec.name
    ap = graph.argument_parser()
    assert (ap.get_default("plant"), ap.get_default("timing"), ap.get_default("wait_timeout")) == \
        ("physics", "lockstep", 60.0)


def test_at_least_the_move_launch_file_exists() -> None:
    assert "move.launch.py" in [p.name for p in LAUNCH]


# ------------------------------------------------------------------ graph without ROS

def fake_prefix(tmp_path: Path, with_physics_models: bool = False) -> dict[str, str]:
    """Build an ament prefix with every executable of the graph (empty scripts) and the shared files."""
    prefix = tmp_path / "install"
    for pkg, exe in graph.NODES.values():
        (prefix / "share" / "ament_index" / "resource_index" / "packages").mkdir(parents=True, exist_ok=True)
        (prefix / "share" / "ament_index" / "resource_index" / "packages" / pkg).write_text("")
        (prefix / "lib" / pkg).mkdir(parents=True, exist_ok=True)
        (prefix / "lib" / pkg / exe).write_text("#!/bin/sh\n")
    (prefix / "share" / "arm_dbm_model" / "config").mkdir(parents=True)
    # Real models files: the graph checks that the DBM node can load them (--dbm-model).
    (prefix / "share" / "arm_dbm_model" / "config" / "table2.yaml").write_text(TABLE2.read_text())
    cfg = prefix / "share" / "arm_supervisor" / "config"
    cfg.mkdir(parents=True)
    for f in CONFIG.glob("*.yaml"):
        if f.name != "physics_models.yaml":
            (cfg / f.name).write_text(f.read_text())
    if with_physics_models:
        (cfg / "physics_models.yaml").write_text((CONFIG / "physics_models.yaml").read_text())
    return {"AMENT_PREFIX_PATH": str(prefix), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
            "ROS_DOMAIN_ID": "42"}


def specs_for(tmp_path: Path, argv: list[str], physics_models: bool = False
              ) -> tuple[list[ProcessSpec], dict[str, Any]]:
    env = fake_prefix(tmp_path, physics_models)
    ns, unknown = graph.argument_parser().parse_known_args(argv)
    return graph.build_specs(ns, unknown, tmp_path / "out", env)


def node_params(spec: ProcessSpec) -> dict[str, Any]:
    """Return the parameters the graph generated for one node (its last --params-file)."""
    argv = list(spec.argv)
    files = [argv[i + 1] for i, a in enumerate(argv) if a == "--params-file"]
    data = yaml.safe_load(Path(files[-1]).read_text(encoding="utf-8"))
    assert list(data) == [spec.name]
    return dict(data[spec.name]["ros__parameters"])


def test_specs_start_every_node_with_its_parameters(tmp_path: Path) -> None:
    specs, info = specs_for(tmp_path, ["--duration", "4"])
    assert [s.name for s in specs] == list(graph.NODES)
    assert [s.kind for s in specs] == ["daemon"] * (len(graph.NODES) - 1) + ["task"]
    assert "foxglove_bridge" not in graph.NODES  # only with --foxglove
    by = {s.name: list(s.argv) for s in specs}
    params = {s.name: node_params(s) for s in specs}
    for name, argv in by.items():
        assert argv[0].endswith(f"/lib/{graph.NODES[name][0]}/{graph.NODES[name][1]}")
        i = argv.index("--ros-args")
        assert argv[i + 1: i + 3] == ["-r", f"__node:={name}"]
        assert argv[argv.index("--params-file") + 1].endswith(f"config/{name}.yaml")
        assert "-p" not in argv  # no value goes through rcl's YAML re-parsing of -p key:=value
        assert argv[-1] == str((tmp_path / "out" / "params" / f"{name}.yaml").resolve())
    assert params["daq_bridge"]["timing"] == "lockstep" and params["daq_bridge"]["plant"] == "physics"
    assert params["daq_bridge"]["feedforward"] == "none" and params["daq_bridge"]["control"] == "servo"
    assert "servo" not in graph.NODES  # the servo runs inside the bridge
    assert by["move"][1:3] == ["--duration", "4"]  # move's own arguments come before --ros-args
    assert params["move"]["lookahead"] == graph.LOCKSTEP_LOOKAHEAD
    assert params["move"]["wait_for_recorder"] is True
    assert next(s for s in specs if s.name == "move").gate is None  # main() gates it on the domain check
    assert params["move"]["models"] == ["fem", "dbm"] and params["move"]["wait_timeout"] == 60.0
    assert params["recorder"]["output"] == str((tmp_path / "out" / "bag").resolve())
    assert "using Table 2" in info["dbm_models_note"]  # no identified physics models in this prefix


def test_foxglove_option_adds_the_live_view_before_move(tmp_path: Path) -> None:
    env = fake_prefix(tmp_path)
    exe = Path(env["AMENT_PREFIX_PATH"]) / "lib" / "arm_supervisor" / "foxglove_bridge"
    exe.write_text("#!/bin/sh\n")
    ns, unknown = graph.argument_parser().parse_known_args(["--foxglove", "--foxglove-port", "9001"])
    specs, _ = graph.build_specs(ns, unknown, tmp_path / "out", env)
    names = [s.name for s in specs]
    assert names == [*list(graph.NODES)[:-1], "foxglove_bridge", "move"]
    fox = next(s for s in specs if s.name == "foxglove_bridge")
    assert fox.kind == "daemon" and fox.argv[0] == str(exe) and node_params(fox)["port"] == 9001
    assert fox.argv[fox.argv.index("--params-file") + 1].endswith("config/foxglove_bridge.yaml")
    ns, unknown = graph.argument_parser().parse_known_args([])
    assert ns.foxglove is False and ns.foxglove_port == 8765


def test_options_reach_the_nodes(tmp_path: Path) -> None:
    specs, info = specs_for(tmp_path, ["--plant", "table2", "--timing", "realtime", "--feedforward", "dbm",
                                       "--seed", "7"])
    params = {s.name: node_params(s) for s in specs}
    assert params["daq_bridge"]["plant"] == "table2" and params["daq_bridge"]["timing"] == "realtime"
    assert params["daq_bridge"]["seed"] == 7 and params["daq_bridge"]["feedforward"] == "dbm"
    assert params["daq_bridge"]["control"] == "servo"
    assert params["move"]["lookahead"] == graph.REALTIME_LOOKAHEAD
    specs, _ = specs_for(tmp_path / "b", ["--feedforward", "fem", "--open-loop"])
    bridge = next(node_params(s) for s in specs if s.name == "daq_bridge")
    assert bridge["control"] == "open_loop" and bridge["feedforward"] == "fem"
    assert info["dbm_models"].endswith("arm_dbm_model/config/table2.yaml")


#: Strings that rcl would re-read as something else when passed as ``-p key:=value``.
TRICKY = ["runs/hash #x", "a: b", "20261216", "true", "[a, b]", "{x: 1}", " lead and trail ", "null", "~",
          "1e3", "0x10", ".nan", "'quoted'", '"dq"', "- item", "&anchor", "*alias", "!tag", "%", "@at",
          "`bq`", "a,b", "yes", "no", "", "ünï ☃", "tab\there", "x" * 300 + " y"]


def test_out_with_yaml_syntax_reaches_the_nodes_unchanged(tmp_path: Path) -> None:
    env = fake_prefix(tmp_path)
    out = tmp_path / "20261216" / "run #x: [a] true"
    models = tmp_path / "models #1: [x].yaml"
    from arm_dbm_model.models_io import default_models_path

    models.write_text(default_models_path().read_text())  # a real models file (the graph loads it)
    ns, unknown = graph.argument_parser().parse_known_args(["--models", str(models)])
    specs, _ = graph.build_specs(ns, unknown, out, env)
    params = {s.name: node_params(s) for s in specs}
    assert params["recorder"]["output"] == str((out / "bag").resolve())
    assert params["move"]["summary_file"] == str((out / "summary.json").resolve())
    assert params["dbm_feedforward"]["models_file"] == str(models)


def test_rcl_reads_the_generated_parameter_files_as_the_strings_given(tmp_path: Path, ros_env: dict[str, str]
                                                                      ) -> None:
    """The real parser (rcl's, through rclpy.init) gives each string back exactly, typed string."""
    import rclpy
    from rclpy.context import Context

    params: dict[str, Any] = {f"s{i}": text for i, text in enumerate(TRICKY)}
    params.update({"flag": True, "rate": 25.0, "count": 7, "names": ["fem", "dbm #2", "20261216"]})
    f = tmp_path / "p.yaml"
    f.write_text(params_yaml("recorder", params), encoding="utf-8")
    ctx = Context()
    rclpy.init(args=["--ros-args", "--params-file", str(f)], context=ctx)
    try:
        node = rclpy.create_node("recorder", context=ctx, start_parameter_services=False)
        got = {}
        for key, value in params.items():
            default: Any = value if not isinstance(value, str) else "unset"
            if isinstance(value, list):
                default = ["unset"]
            got[key] = node.declare_parameter(key, default).value
        node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)
    assert got == params


def test_physics_plant_uses_the_identified_models_when_shipped(tmp_path: Path) -> None:
    _, info = specs_for(tmp_path, [], physics_models=True)
    assert info["dbm_models"].endswith("arm_supervisor/config/physics_models.yaml")
    assert "identified on the simulated default rig" in info["dbm_models_note"]


def _dbm_model(specs: list[ProcessSpec]) -> str:
    return str(node_params(next(s for s in specs if s.name == "dbm_feedforward"))["model"])


def test_dbm_model_is_sdp_on_the_table2_plant_and_the_configs_otherwise(tmp_path: Path) -> None:
    assert load("dbm_feedforward")["model"] == "linear"  # the node's configured default
    specs, info = specs_for(tmp_path / "a", ["--plant", "table2"])
    assert _dbm_model(specs) == "sdp" and info["dbm_model"] == "sdp"
    specs, info = specs_for(tmp_path / "b", [], physics_models=True)
    assert _dbm_model(specs) == "linear" and info["dbm_model"] == "linear"
    specs, info = specs_for(tmp_path / "c", ["--plant", "table2", "--dbm-model", "linear"])
    assert _dbm_model(specs) == "linear" and info["dbm_model"] == "linear"
    specs, info = specs_for(tmp_path / "d", ["--dbm-model", "sdp"])  # physics plant, Table 2 fallback
    assert _dbm_model(specs) == "sdp"


def test_dbm_model_the_models_file_lacks_is_refused(tmp_path: Path) -> None:
    # The physics models are linear only: sdp is refused before anything starts, naming the joints.
    with pytest.raises(graph.GraphError, match=r"--dbm-model sdp: .*physics_models.yaml has no sdp model "
                       r"for joint\(s\)") as info:
        specs_for(tmp_path / "a", ["--dbm-model", "sdp"], physics_models=True)
    assert all(repr(j) in str(info.value) for j in ("slew", "shoulder", "elbow", "wrist"))
    assert "choose --dbm-model linear" in str(info.value)
    bad = tmp_path / "bad.yaml"
    bad.write_text("joints: {}\n")
    with pytest.raises(graph.GraphError, match=r"DBM models: .*bad\.yaml: joints"):
        specs_for(tmp_path / "b", ["--models", str(bad)])
    err = io.StringIO()
    with redirect_stderr(err), pytest.raises(SystemExit) as exc:
        graph.argument_parser().parse_known_args(["--dbm-model", "cubic"])
    assert exc.value.code == 2 and "invalid choice: 'cubic'" in err.getvalue()


def test_missing_executable_is_a_clear_error(tmp_path: Path) -> None:
    env = fake_prefix(tmp_path)
    os.remove(Path(env["AMENT_PREFIX_PATH"]) / "lib" / "arm_daq_bridge" / "daq_bridge")
    ns, _ = graph.argument_parser().parse_known_args([])
    with pytest.raises(graph.GraphError, match="'daq_bridge' of package 'arm_daq_bridge' not found"):
        graph.build_specs(ns, [], tmp_path / "out", env)


@pytest.mark.parametrize("env", [{}, {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET", "ROS_DOMAIN_ID": "5"},
                                 {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "ROS_DOMAIN_ID": "0"}])
def test_graph_refuses_to_start_without_the_network_rule(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                         env: dict[str, str]) -> None:
    for key in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_DOMAIN_ID"):
        monkeypatch.delenv(key, raising=False)
    for key, value in env.items():
        monkeypatch.setenv(key, value)
    err = io.StringIO()
    with redirect_stderr(err):
        code = graph_cli.main(["--out", str(tmp_path / "out")])
    assert code == 2
    assert "error: graph: refusing to start ROS processes" in err.getvalue()
    assert not (tmp_path / "out").exists()


def test_existing_bag_is_refused(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    monkeypatch.setenv("ROS_DOMAIN_ID", "42")
    (tmp_path / "out" / "bag").mkdir(parents=True)
    err = io.StringIO()
    with redirect_stderr(err):
        assert graph_cli.main(["--out", str(tmp_path / "out")]) == 2
    assert "already exists" in err.getvalue()


def test_out_that_cannot_be_created_is_a_usage_error(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    monkeypatch.setenv("ROS_DOMAIN_ID", "42")
    (tmp_path / "file").write_text("")
    for out in ("/proc/x", str(tmp_path / "file" / "run")):
        assert graph_cli.main(["--out", out]) == 2
        err = capsys.readouterr().err
        assert f"error: graph: --out {out}: cannot create the output folder: [Errno" in err
        assert "Traceback" not in err


def test_default_out_dir_is_a_utc_timestamp() -> None:
    import datetime as dt

    out = graph.default_out_dir(dt.datetime(2026, 1, 2, 3, 4, 5, tzinfo=dt.UTC))
    assert out == Path("runs") / "20260102T030405Z"


# The RUNNING.md example as it was: 4 s is too short for the shoulder (60 deg/s limit) on that move.
TOO_FAST = ["--duration", "4", "--goal", "0.1", "0.6", "0.2", "--goal-pitch", "0"]


def test_a_move_that_move_refuses_is_refused_before_anything_starts(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    # Before, move refused it once the graph ran: OUT/bag was left behind and the same command then
    # failed with "already exists". Now: exit 2, nothing left, and a repeat says the same.
    for key, value in fake_prefix(tmp_path).items():
        monkeypatch.setenv(key, value)
    out = tmp_path / "mine"
    for _ in range(2):
        assert graph_cli.main(["--out", str(out), "--", *TOO_FAST]) == 2
        err = capsys.readouterr().err
        assert "error: graph: move refused before anything started: joint 'shoulder'" in err, err
        assert "use a duration of at least 4.144 s" in err and "already exists" not in err
        assert "Traceback" not in err
        assert not out.exists()
    # An output folder that was there before is kept (only what graph made is removed).
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    assert graph_cli.main(["--out", str(out), "--", *TOO_FAST]) == 2
    assert (out / "notes.txt").read_text() == "mine"


def test_the_graph_refuses_exactly_what_the_planner_refuses(tmp_path: Path) -> None:
    """Independent check: the move planner itself, on the same request (4 s refused, 4.2 s planned)."""
    import math

    from arm_description.params import load_arm
    from arm_description.trajectory import PlanError
    from arm_supervisor.supervisor import MoveRequest, plan_move

    arm = load_arm(None)
    for duration, refused in ((4.0, True), (4.2, False)):
        req = MoveRequest(start_xyz=(0.3, 0.02, 0.0), start_pitch=math.radians(-87.5),
                          goal_xyz=(0.1, 0.6, 0.2), goal_pitch=0.0, duration=duration)
        if refused:
            with pytest.raises(PlanError):
                plan_move(req, arm)
        else:
            plan_move(req, arm)
        argv = ["--", *TOO_FAST]
        argv[2] = f"{duration:g}"
        sub = tmp_path / f"d{duration:g}"
        if refused:
            with pytest.raises(graph.GraphError, match=r"at least 4\.144 s"):
                specs_for(sub, argv[1:])
        else:
            _, info = specs_for(sub, argv[1:])
            assert info["move_args"] == argv[1:]


def test_move_arguments_are_checked_before_anything_starts(tmp_path: Path,
                                                           capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(graph.GraphError, match="move: bad command-line arguments"):
        specs_for(tmp_path / "a", ["--bogus"])
    assert "unrecognized arguments: --bogus" in capsys.readouterr().err
    with pytest.raises(graph.GraphError, match="move: duration: must be > 0"):
        specs_for(tmp_path / "b", ["--duration", "-1"])
    # --help is move's to answer; --from-current is planned from the measured pose, by move
    ns = graph.argument_parser().parse_args([])
    graph.build_specs(ns, ["--help"], tmp_path / "c" / "out", fake_prefix(tmp_path / "c"))
    specs_for(tmp_path / "d", ["--from-current", "--duration", "4", "--goal", "0.1", "0.6", "0.2",
                               "--goal-pitch", "0"])


def test_in_lockstep_every_node_runs_on_the_clock(tmp_path: Path) -> None:
    """Lockstep: use_sim_time for every node of the graph (graph.SIM_TIME_NODES); real time: none."""
    env = fake_prefix(tmp_path)
    for timing in ("lockstep", "realtime"):
        ns, _ = graph.argument_parser().parse_known_args(["--timing", timing])
        params = graph.node_parameters(ns, tmp_path / timing, env)["params"]
        on_clock = {n for n, p in params.items() if p.get("use_sim_time")}
        if timing == "lockstep":
            assert on_clock == set(params) == set(graph.NODES), on_clock  # foxglove_bridge: --foxglove
        else:
            assert on_clock == set()
