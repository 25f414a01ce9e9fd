"""Unit tests of ros_common's parameter-error helpers (params-file checks, rclpy exception translation)."""

from __future__ import annotations

from pathlib import Path

import pytest

rclpy = pytest.importorskip("rclpy")

from arm_description import ros_common as rc  # noqa: E402


def test_params_files_only_reads_ros_args_sections() -> None:
    """``--params-file`` counts inside ``--ros-args ... --`` only."""
    argv = ["prog", "--params-file", "user.yaml", "--ros-args", "--params-file", "a.yaml", "-p", "x:=1",
            "--params-file", "b.yaml", "--", "--params-file", "c.yaml"]
    assert rc.params_files(argv) == ["a.yaml", "b.yaml"]


def test_missing_file(tmp_path: Path) -> None:
    """A missing file is named as such."""
    assert rc.check_params_file(str(tmp_path / "nope.yaml")) == "no such file"


def test_directory(tmp_path: Path) -> None:
    """A directory is not a params file."""
    assert "directory" in (rc.check_params_file(str(tmp_path)) or "")


def test_bad_yaml_names_the_line(tmp_path: Path) -> None:
    """Broken YAML: 'not valid YAML' with the line and column, on one line."""
    f = tmp_path / "bad.yaml"
    f.write_text("n:\n  ros__parameters:\n    x: [1, \n")
    problem = rc.check_params_file(str(f))
    assert problem is not None and problem.startswith("not valid YAML: ")
    assert "line " in problem and "\n" not in problem


@pytest.mark.parametrize("text", ["- 1\n- 2\n", "just a string\n", "42\n"])
def test_non_mapping_yaml(tmp_path: Path, text: str) -> None:
    """A document that is not a mapping is refused, saying what it is."""
    f = tmp_path / "list.yaml"
    f.write_text(text)
    problem = rc.check_params_file(str(f))
    assert problem is not None and "expected a mapping" in problem


def test_value_outside_ros_parameters(tmp_path: Path) -> None:
    """Check rcl's structure rule: values live under <node>: ros__parameters."""
    f = tmp_path / "flat.yaml"
    f.write_text("daq_bridge:\n  kp: [1.0]\n")
    problem = rc.check_params_file(str(f))
    assert problem is not None and "'daq_bridge.kp'" in problem and "ros__parameters" in problem


@pytest.mark.parametrize("text", ["", "daq_bridge:\n  ros__parameters:\n    kp: [1.0, 2.0]\n",
                                  "/**:\n  ros__parameters:\n    rate: 25.0\n",
                                  "ns:\n  daq_bridge:\n    ros__parameters:\n      x: 1\n"])
def test_good_files(tmp_path: Path, text: str) -> None:
    """Files rcl accepts pass the check."""
    f = tmp_path / "good.yaml"
    f.write_text(text)
    assert rc.check_params_file(str(f)) is None


def test_init_ros_refuses_a_bad_file_before_rclpy_init(tmp_path: Path) -> None:
    """init_ros raises ParameterFailure naming the node and the file; rclpy is not initialised."""
    missing = tmp_path / "missing.yaml"
    with pytest.raises(rc.ParameterFailure) as info:
        rc.init_ros(["prog", "--ros-args", "--params-file", str(missing)], "daq_bridge")
    assert str(info.value) == f"daq_bridge: --params-file {missing}: no such file"
    assert not rclpy.ok()


def test_init_ros_translates_rcl_errors() -> None:
    """An override rcl cannot parse: RCLError becomes a one-line ParameterFailure."""
    with pytest.raises(rc.ParameterFailure) as info:
        rc.init_ros(["prog", "--ros-args", "-p", "x:=[1,"], "daq_bridge")
    text = str(info.value)
    assert text.startswith("daq_bridge: bad ROS arguments: ") and "x:=[1," in text
    assert "/project/" not in text and "\n" not in text
    assert not rclpy.ok()


def test_init_ros_good_file(tmp_path: Path) -> None:
    """A good file: rclpy is initialised (the caller shuts it down)."""
    f = tmp_path / "good.yaml"
    f.write_text("n:\n  ros__parameters:\n    x: 1\n")
    rc.init_ros(["prog", "--ros-args", "--params-file", str(f)], "n")
    try:
        assert rclpy.ok()
    finally:
        rclpy.try_shutdown()


def test_report_prints_one_error_line(capsys: pytest.CaptureFixture[str]) -> None:
    """report(): ``error: <node>: <what>`` on stderr, returns 2."""
    assert rc.ParameterFailure("move", "parameter 'x': bad").report() == rc.EXIT_BAD_PARAMS == 2
    assert capsys.readouterr().err == "error: move: parameter 'x': bad\n"


@pytest.mark.ros
def test_wrong_type_names_parameter_value_and_types(rclpy_context: object) -> None:
    """declare() / parameter_errors(): wrong type -> message with the name, value, both types."""
    from rclpy.parameter import Parameter

    node = rclpy.create_node("typed", context=rclpy_context,
                             parameter_overrides=[Parameter("rate", value="fast")])
    try:
        with pytest.raises(rc.ParameterFailure) as info:
            rc.declare(node, "rate", 25.0)
        assert str(info.value) == "typed: parameter 'rate' = 'fast' is of type string, expected type double"
        with pytest.raises(rc.ParameterFailure) as info2, rc.parameter_errors("typed"):
            node.declare_parameter("rate", 25.0)
        assert "'rate'" in str(info2.value)
        assert rc.declare(node, "other", 3) == 3
    finally:
        node.destroy_node()


def test_describe_other_parameter_errors() -> None:
    """Other rclpy parameter exceptions keep rclpy's text (it names the parameter)."""
    from rclpy.exceptions import InvalidParameterValueException

    exc = InvalidParameterValueException("kp", [1.0], "must have 4 values")
    text = rc.describe_parameter_error(exc)
    assert text.startswith("bad parameter: ") and "kp" in text and "must have 4 values" in text
