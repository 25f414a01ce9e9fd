"""arm_description.cli_help: which arguments ask for help, and the text it prints (no ROS here)."""

from __future__ import annotations

import argparse
import io
import re
import sys

import pytest
import yaml

from arm_description.bounds import Bound
from arm_description.cli_help import (
    PARAMETERS_HEADING,
    Computed,
    format_value,
    help_text,
    parameter_table,
    plain,
    print_help,
    user_args,
    wants_help,
)


@pytest.mark.parametrize("args, expected", [
    (["--help"], True),
    (["-h"], True),
    (["--duration", "3", "-h"], True),
    (["--ros-args", "-p", "rate:=50.0", "--", "--help"], True),  # after the section: the user's again
    ([], False),
    (["--helpful"], False),
    (["--ros-args", "--help"], False),  # inside --ros-args: rcl's, not ours
    (["--ros-args", "-p", "x:=1", "-h"], False),
])
def test_wants_help_looks_only_at_user_arguments(args: list[str], expected: bool) -> None:
    assert wants_help(args) is expected


def test_user_args_default_to_sys_argv_without_the_program(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(sys, "argv", ["/lib/pkg/-h", "--out", "x", "--ros-args", "-p", "a:=1"])
    assert user_args() == ["--out", "x"]
    assert not wants_help()
    monkeypatch.setattr(sys, "argv", ["prog", "--help"])
    assert wants_help()


@pytest.mark.parametrize("value", [
    "", "sim", "Dev1", "true", "1.5", "-3", "a b", "x:y", "it's", "[a]", "null",
    0.5, 25.0, 1e-05, 1e16, -2.5e-07, 0, 1000, True, False, [0.0, -5.79], [0, 2], ["fem", "dbm"], [""],
])
def test_format_value_reads_back_as_the_same_value_in_yaml(value: object) -> None:
    """What the help prints after a name is what `-p name:=<that>` (YAML) gives the node."""
    text = format_value(value)
    back = yaml.safe_load(text)
    assert back == value and type(back) is type(value), (value, text, back)


def test_computed_default_is_printed_as_is() -> None:
    assert format_value(Computed("1/rate")) == "1/rate"


def test_parameter_table_rows_name_default_bound_note() -> None:
    text = parameter_table({"rate": 25.0, "backend": "sim", "topics": Computed("(unset)")},
                           {"rate": Bound(2.0, 2000.0, "Hz"), "other": Bound(0, 1)},
                           {"topics": "armlab's   topics\n and more"})
    lines = text.splitlines()
    assert lines[0] == PARAMETERS_HEADING
    rows = [re.split(r"\s{2,}", line.strip()) for line in lines[1:]]
    assert rows == [["rate", "25.0", "in [2, 2000] Hz"], ["backend", "sim"],
                    ["topics", "(unset)", "armlab's topics and more"]]


def test_plain_unwraps_rest_markup() -> None:
    doc = """``daq_bridge``: see :mod:`arm_daq_bridge.bridge` and :data:`~x.BOUNDS`.

        Second paragraph, indented.
    """
    assert plain(doc) == "daq_bridge: see arm_daq_bridge.bridge and x.BOUNDS.\n\nSecond paragraph, indented."
    assert plain(None) == ""


def test_help_text_of_a_node_and_of_an_argparse_tool() -> None:
    node = help_text("fem_feedforward", "The node.\n\nMore.", parameters=lambda: {"payload_mass": 0.5})
    assert node.startswith("usage: fem_feedforward [-h] [--ros-args")
    assert "The node.\n\nMore." in node and "  payload_mass  0.5" in node
    assert help_text("tool", "Doc.").startswith("usage: tool [-h]\n\nDoc.")
    ap = argparse.ArgumentParser(prog="tool", description="A tool.")
    ap.add_argument("--out")
    text = help_text("tool", "ignored docstring", parser=ap, parameters={"x": 1}, bounds={"x": Bound(0, 2)})
    assert text.startswith("usage: tool [-h] [--out OUT]") and "--out OUT" in text
    assert "ignored docstring" not in text
    assert text.rstrip().endswith("x  1  in [0, 2]")


def test_print_help_returns_zero() -> None:
    buf = io.StringIO()
    assert print_help("tool", "Doc.", file=buf) == 0
    assert buf.getvalue() == "usage: tool [-h]\n\nDoc.\n"
