"""Relative names and ``graph --namespace``: resolution against rclpy's own, parameter files read by rcl."""

from __future__ import annotations

import argparse
import os
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from arm_description import interfaces as ifc
from arm_supervisor import graph, graph_cli
from arm_supervisor.bagcheck import check_run
from arm_supervisor.namespaces import (
    NamespaceError,
    check_namespace,
    child_ros_args,
    other_arms,
    out_dir_name,
    rekeyed_params,
)
from arm_supervisor.runio import RunError, load_run, read_topics
from arm_supervisor.runwrite import write_run

NAMESPACES = ["/", "arm1", "/arm1", "lab/arm_2", "/A/b/c"]
BAD = ["1arm", "arm1/", "arm//1", "arm-1", "~arm", "arm 1", "a__b", "/arm1/", "{x}", "ä"]


@pytest.mark.parametrize("ns", NAMESPACES)
def test_resolve_is_rclpys_expansion(ns: str) -> None:
    from rclpy.expand_topic_name import expand_topic_name

    full = "/" + ns.strip("/") if ns != "/" else "/"
    names = [*ifc.TOPIC_TYPES, *ifc.DESCRIPTION_TOPIC_TYPES, ifc.DIAGNOSTICS, ifc.SRV_ACTIVATE, ifc.SRV_ESTOP]
    for name in names:
        assert ifc.resolve(name, ns) == expand_topic_name(name, "node", full), (name, ns)


def test_default_namespace_names_are_the_classic_ones() -> None:
    assert ifc.resolve(ifc.JOINT_STATES) == "/joint_states"
    assert ifc.resolve(ifc.REFERENCE) == "/arm/reference"
    assert ifc.resolve(ifc.SRV_ACTIVATE) == "/arm/activate"
    assert ifc.resolve(ifc.TF) == "/tf" and ifc.resolve(ifc.ROBOT_DESCRIPTION) == "/robot_description"
    assert ifc.CLOCK == "/clock" and ifc.DIAGNOSTICS == "/diagnostics"  # global by convention
    assert set(ifc.topic_types()) == {"/joint_states", "/arm/planned_trajectory", "/arm/reference",
                                      "/arm/fem/joint_torque", "/arm/fem/feedforward", "/arm/dbm/feedforward",
                                      "/arm/command", "/arm/status", "/clock"}
    assert "/arm1/clock" in ifc.topic_types("arm1") and "/clock" not in ifc.topic_types("arm1")


@pytest.mark.parametrize("bad", BAD)
def test_bad_namespaces_are_refused_as_rcl_refuses_them(bad: str) -> None:
    from rclpy.validate_namespace import validate_namespace

    with pytest.raises(NamespaceError, match=f"--namespace {bad!r}"):
        check_namespace(bad)
    candidate = bad if bad.startswith("/") else "/" + bad
    if "__" not in bad:  # rcl allows '__' inside a token; armlab keeps it for ROS's reserved names
        with pytest.raises(Exception):  # noqa: B017 (rclpy raises InvalidNamespaceException)
            validate_namespace(candidate)


@pytest.mark.parametrize("ns", NAMESPACES)
def test_good_namespaces_are_valid_for_rcl(ns: str) -> None:
    from rclpy.validate_namespace import validate_namespace

    full = check_namespace(ns)
    assert full.startswith("/") and validate_namespace(full)


def test_topic_kind_and_status_name() -> None:
    assert ifc.topic_kind("/arm1/joint_states") == "control" == ifc.topic_kind("arm/reference")
    assert ifc.topic_kind("/arm1/clock") == "clock"
    assert ifc.topic_kind("/lab/a/arm/planned_trajectory") == "latched"
    with pytest.raises(KeyError, match="/nothing"):
        ifc.topic_kind("/nothing")
    assert ifc.status_name("/") == "arm_daq_bridge"
    assert ifc.status_name("lab/arm1") == "lab/arm1/arm_daq_bridge"


def test_bag_namespace() -> None:
    assert ifc.bag_namespace(["/joint_states", "/arm/reference", "/clock"]) == "/"
    assert ifc.bag_namespace(["/arm1/joint_states", "/arm1/clock", "/rosout"]) == "/arm1"
    assert ifc.bag_namespace(["/lab/a/arm/reference"]) == "/lab/a"
    assert ifc.bag_namespace(["/other"]) == "/"
    with pytest.raises(ifc.InterfaceNameError, match="several arms"):
        ifc.bag_namespace(["/arm1/joint_states", "/arm2/joint_states"])


def test_child_arguments_and_folder_names() -> None:
    assert child_ros_args("/") == []
    assert child_ros_args("arm1") == ["-r", "__ns:=/arm1", "-r", "/clock:=/arm1/clock"]
    assert out_dir_name("20261217T000000Z", "/") == "20261217T000000Z"
    assert out_dir_name("20261217T000000Z", "lab/arm1") == "20261217T000000Z_lab_arm1"
    seen = [("daq_bridge", "/arm1"), ("daq_bridge", "/"), ("move", "/arm3"), ("daq_bridge", "/arm2")]
    assert other_arms(seen, "/arm2") == ["/", "/arm1"]


def test_rekeyed_params_refuse_a_file_without_the_node(tmp_path: Path) -> None:
    f = tmp_path / "x.yaml"
    f.write_text("other:\n  ros__parameters: {a: 1}\n", encoding="utf-8")
    with pytest.raises(NamespaceError, match="no 'move: ros__parameters:' section"):
        rekeyed_params(f, "move", "/arm1")


def _rcl_parameters(argv: list[str], ctx_args: list[str]) -> tuple[str, dict[str, Any]]:
    """Return the node's full name and the parameter overrides rcl gives it for a child's ROS arguments."""
    import rclpy
    from rclpy.context import Context

    ctx = Context()
    rclpy.init(args=ctx_args, context=ctx)
    try:
        node = rclpy.create_node("unnamed", context=ctx, start_parameter_services=False,
                                 automatically_declare_parameters_from_overrides=True)
        params = {k: p.value for k, p in node.get_parameters_by_prefix("").items()
                  if k not in ("use_sim_time", "start_type_description_service")}
        name = node.get_fully_qualified_name()
        node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)
    return name, {k: list(v) if isinstance(v, (list, tuple, np.ndarray)) else v for k, v in params.items()}


def _specs(tmp: Path, namespace: str) -> dict[str, list[str]]:
    ns = graph.argument_parser().parse_args(["--namespace", namespace] if namespace else [])
    ns.namespace = check_namespace(ns.namespace)
    specs, info = graph.build_specs(ns, [], tmp, dict(os.environ))
    assert info["namespace"] == ns.namespace
    return {s.name: list(s.argv) for s in specs}


def test_rcl_gives_a_namespaced_node_the_same_parameters(tmp_path: Path, ros_env: dict[str, str]) -> None:
    """The parameters rcl itself matches: /arm1/<node> gets exactly what /<node> gets (config + graph's)."""
    plain = _specs(tmp_path / "plain", "")
    spaced = _specs(tmp_path / "spaced", "arm1")
    for node in graph.NODES:
        a = plain[node][plain[node].index("--ros-args"):]
        b = spaced[node][spaced[node].index("--ros-args"):]
        assert "__ns:=/arm1" in b and "/clock:=/arm1/clock" in b and "__ns:=/arm1" not in a
        name_a, params_a = _rcl_parameters(a, a)
        name_b, params_b = _rcl_parameters(b, b)
        assert (name_a, name_b) == (f"/{node}", f"/arm1/{node}")
        assert params_a, node  # config/<node>.yaml and the graph's file reached it
        spaced_rel = {k: (str(v).replace(str(tmp_path / "spaced"), str(tmp_path / "plain"))
                          if isinstance(v, str) else v) for k, v in params_b.items()}
        assert spaced_rel == params_a, node


def _arrays(n: int = 20) -> dict[str, Any]:
    rng = np.random.default_rng(3)
    t = 1_000_000_000 + np.arange(n, dtype=np.int64) * 40_000_000
    q = rng.normal(size=(n, 4))
    return {"stamp_ns": t, "ref_q": q, "measured_q": q + 0.01, "applied_u": rng.normal(size=(n, 4)),
            "fem_u": rng.normal(size=(n, 4)), "dbm_u": rng.normal(size=(n, 4))}


def test_a_namespaced_bag_reads_as_the_same_run(tmp_path: Path) -> None:
    d = _arrays()
    plain = load_run(write_run(tmp_path / "plain", **d))
    spaced = load_run(write_run(tmp_path / "spaced", **d, namespace="/arm1"))
    for field in ("stamp_ns", "ref_q", "measured_q", "applied_u", "fem_u", "dbm_u"):
        np.testing.assert_array_equal(getattr(spaced, field), getattr(plain, field))
    assert spaced.metadata["_namespace"] == "/arm1" and plain.metadata["_namespace"] == "/"
    assert "/arm1/joint_states" in spaced.topic_counts and "/joint_states" not in spaced.topic_counts
    summary = {"origin_stamp_ns": int(d["stamp_ns"][0]), "sample_time_s": 0.04,
               "sample_ranges": [[0, 19]], "move_range": [0, 19]}
    res = check_run(tmp_path / "spaced", summary)
    assert res.complete and res.namespace == "/arm1"
    bad = check_run(tmp_path / "spaced", {**summary, "sample_ranges": [[0, 25]]})
    assert "/arm1/arm/reference 20" in bad.problem()


def test_a_bag_of_two_arms_is_refused_by_name(tmp_path: Path) -> None:
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    with Writer(tmp_path / "two", version=9, storage_plugin=StoragePlugin.MCAP) as w:
        for ns in ("arm1", "arm2"):
            w.add_connection(f"/{ns}/joint_states", "sensor_msgs/msg/JointState", typestore=ts)
    with pytest.raises(RunError, match=r"several arms \(/arm1, /arm2\)"):
        read_topics(tmp_path / "two", [ifc.JOINT_STATES])


def test_graph_refuses_a_bad_namespace_before_anything(tmp_path: Path,
                                                       capsys: pytest.CaptureFixture[str]) -> None:
    assert graph_cli.main(["--namespace", "9x", "--out", str(tmp_path / "o")]) == 2
    assert "--namespace '9x'" in capsys.readouterr().err and not (tmp_path / "o").exists()


def test_default_out_dir_names_the_namespace() -> None:
    import datetime as dt

    now = dt.datetime(2026, 12, 17, 1, 2, 3, tzinfo=dt.UTC)
    assert graph.default_out_dir(now) == Path("runs/20261217T010203Z")
    assert graph.default_out_dir(now, "/arm1") == Path("runs/20261217T010203Z_arm1")
    assert isinstance(graph.argument_parser().parse_args([]), argparse.Namespace)


REMAPS = [
    [],
    ["--ros-args", "-r", "__ns:=/arm1"],
    ["--ros-args", "--remap", "__ns:=/lab/arm_2"],
    ["--ros-args", "-r", "identify:__ns:=/arm3"],
    ["--ros-args", "-r", "other:__ns:=/arm4"],  # another node's remap: not identify's
    ["--ros-args", "-r", "__ns:=/a", "-r", "__ns:=/b"],  # the first wins
    ["--samples", "5", "--ros-args", "-r", "__ns:=/arm1", "--", "--out", "x"],
    ["--ros-args", "-p", "x:=1", "--", "--out", "x"],
    ["__ns:=/old_style"],  # rcl still reads the deprecated bare form (with a warning)
    ["--ros-args", "-r", "identify:__ns:=/x", "--", "__ns:=/y"],
]


@pytest.mark.ros
@pytest.mark.parametrize("argv", REMAPS, ids=[" ".join(a) or "none" for a in REMAPS])
def test_namespace_in_ros_args_is_the_one_rcl_gives_the_node(argv: list[str]) -> None:
    import rclpy
    from rclpy.context import Context

    from arm_supervisor.namespaces import namespace_in_ros_args

    ctx = Context()
    rclpy.init(args=["identify", *argv], context=ctx)
    try:
        node = rclpy.create_node("identify", context=ctx)
        try:
            assert namespace_in_ros_args(argv, "identify") == node.get_namespace()
        finally:
            node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)


def test_identify_default_out_names_the_namespace() -> None:
    import datetime as dt

    from arm_supervisor.identify_config import build_config

    now = dt.datetime(2026, 12, 17, 1, 2, 3, tzinfo=dt.UTC)
    cfg, _ = build_config(["--plant", "table2"], now=now)
    assert cfg.out == Path("runs/identify_20261217T010203Z")
    cfg, _ = build_config(["--plant", "table2"], now=now, namespace="/lab/arm1")
    assert cfg.out == Path("runs/identify_20261217T010203Z_lab_arm1")
