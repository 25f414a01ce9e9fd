"""msgtext: ros2cli's text layouts (rosidl_runtime_py's rules), the checked YAML setter, --filter, hz."""

from __future__ import annotations

import math
import statistics

import numpy as np
import pytest
import yaml

from arm_supervisor.msgtext import fill, layout
from arm_supervisor.msgtext import filter as filt
from arm_supervisor.msgtext.hz import HzStats


def test_no_arr_prints_ros2cli_array_and_sequence_forms() -> None:
    from sensor_msgs.msg import Imu, JointState

    js = JointState(name=["a", "b"], position=[1.0, 2.0])
    doc = yaml.safe_load(layout.message_to_yaml(js, no_arr=True))
    assert doc["name"] == "<sequence type: string, length: 2>"
    assert doc["position"] == "<sequence type: double, length: 2>"
    assert doc["velocity"] == "<sequence type: double, length: 0>"
    doc = yaml.safe_load(layout.message_to_yaml(Imu(), no_arr=True))
    assert doc["orientation_covariance"] == "<array type: double[9]>"
    doc = yaml.safe_load(layout.message_to_yaml(js, no_str=True))
    # as rosidl_runtime_py: --no-str applies to the strings inside sequences too
    assert doc["name"] == ["<string length: <1>>"] * 2 and doc["header"]["frame_id"] == "<string length: <0>>"


def test_bounded_sequence_form() -> None:
    from rosidl_parser.definition import BasicType, BoundedSequence

    ft = BoundedSequence(BasicType("int32"), 5)
    assert layout._abbreviate([1, 2], ft) == "<sequence type: int32[5], length: 2>"


def test_csv_and_flow_style_layouts() -> None:
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String

    js = JointState(name=["a", "b"], position=[1.0, 2.5])
    js.header.stamp.sec, js.header.stamp.nanosec = 12, 40000000
    # rosidl_runtime_py.message_to_csv: fields in order, nested messages flattened, empty lists empty
    assert layout.message_to_csv(js) == "12,40000000,,a,b,1.0,2.5,,"
    assert layout.message_to_csv(js, no_arr=True) == (
        "12,40000000,,<sequence type: string, length: 2>,"
        "<sequence type: double, length: 2>,"
        "<sequence type: double, length: 0>,<sequence type: double, length: 0>"
    )
    long = JointState(position=[float(i) for i in range(5)])
    assert layout.message_to_csv(long, truncate=3).split(",")[4:] == ["0.0", "1.0", "2.0", "...", "", ""]
    assert layout.value_to_csv([0.5, 1.0]) == "0.5,1.0"
    assert layout.value_to_csv(js) == layout.message_to_csv(js)
    assert layout.message_to_yaml(String(data="hi"), flow_style=True) == "{data: hi}\n"
    flow = layout.message_to_yaml(js, flow_style=True)
    assert flow.startswith("{header: {stamp: {sec: 12, nanosec: 40000000}")


def test_set_fields_fills_nested_messages_and_lists() -> None:
    from sensor_msgs.msg import JointState
    from trajectory_msgs.msg import JointTrajectory

    js = JointState()
    stamps = fill.set_message_fields(
        js,
        yaml.safe_load(
            "{header: {stamp: {sec: 3, nanosec: 5}, frame_id: base}, name: [a, b], position: [1, 2.5]}"
        ),
    )
    assert stamps == []
    assert (js.header.stamp.sec, js.header.stamp.nanosec, js.header.frame_id) == (3, 5, "base")
    assert list(js.name) == ["a", "b"] and list(js.position) == [1.0, 2.5]
    tr = JointTrajectory()
    values = yaml.safe_load("{points: [{positions: [0.1, 0.2], time_from_start: {sec: 2}}]}")
    fill.set_message_fields(tr, values)
    assert list(tr.points[0].positions) == [0.1, 0.2] and tr.points[0].time_from_start.sec == 2
    js2 = JointState()
    stamps = fill.set_message_fields(js2, {"header": "auto"})
    assert len(stamps) == 1
    from builtin_interfaces.msg import Time

    stamps[0](Time(sec=7, nanosec=8))
    assert (js2.header.stamp.sec, js2.header.stamp.nanosec) == (7, 8)


@pytest.mark.parametrize(
    ("msg", "values", "message"),
    [
        ("String", {"dta": "x"}, "dta: String has no field 'dta' (fields: data)"),
        ("JointState", {"header": {"stampp": {}}}, "header.stampp: Header has no field 'stampp'"),
        ("Float64", {"data": float("nan")}, "data: nan is not a finite number"),
        ("Float64", {"data": float("inf")}, "data: inf is not a finite number"),
        ("Float64", {"data": "fast"}, "data: expected a number, got 'fast'"),
        ("Int32", {"data": 2**40}, "data: 1099511627776 is out of range of int32"),
        ("Int32", {"data": True}, "data: expected an integer (int32), got True"),
        ("Int32", {"data": 1.5}, "data: expected an integer (int32), got 1.5"),
        ("Bool", {"data": 1}, "data: expected true or false, got 1"),
        (
            "Imu",
            {"orientation_covariance": [1.0, 2.0]},
            "orientation_covariance: expected exactly 9 items, got 2",
        ),
        ("JointState", {"position": [1.0, float("nan")]}, "position[1]: nan is not a finite number"),
        ("JointState", {"name": "slew"}, "name: expected a list, got 'slew'"),
        ("String", {"data": 5}, "data: expected a string, got 5"),
        ("String", [1, 2], "expected a mapping of field names"),
    ],
)
def test_set_fields_refuses_bad_values(msg: str, values: object, message: str) -> None:
    import sensor_msgs.msg
    import std_msgs.msg

    cls = getattr(std_msgs.msg, msg, None) or getattr(sensor_msgs.msg, msg)
    with pytest.raises(fill.MessageValueError) as exc:
        fill.set_message_fields(cls(), values)
    assert message in str(exc.value)


def test_yaml_values_from_text() -> None:
    assert fill.parse_yaml_values("{data: .nan}")["data"] != fill.parse_yaml_values("{data: .nan}")["data"]
    with pytest.raises(fill.MessageValueError, match="not valid YAML"):
        fill.parse_yaml_values("{data: [1, 2")


def test_filter_allows_field_logic() -> None:
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String

    js = JointState(name=["a", "b"], position=[0.25, -1.0])
    assert filt.compile_filter("m.position[0] > 0.2 and len(m.name) == 2")(js)
    assert not filt.compile_filter("m.position[1] >= 0 or m.name[0] != 'a'")(js)
    assert filt.compile_filter("abs(m.position[1] * 2 - 0.5) == 2.5")(js)
    assert filt.compile_filter("'ell' in m.data")(String(data="hello"))
    assert filt.compile_filter("m.data == 'x' if len(m.data) > 3 else True")(String(data="ab"))


@pytest.mark.parametrize(
    ("expr", "why"),
    [
        ("__import__('os').system('true')", "only calls of"),
        ("m.__class__", "attribute '__class__' is not allowed"),
        ("m._data", "attribute '_data' is not allowed"),
        ("(lambda: 1)()", "only calls of"),
        ("[1, 2][0:1] if (lambda: 0) else 0", "Lambda is not allowed"),
        ("[x for x in m.position]", "ListComp is not allowed"),
        ("open('/etc/passwd')", "only calls of"),
        ("len(m.data, key=1)", "with positional arguments"),
        ("2 ** 1000", "Pow is not allowed"),
        ("'a' * 10", "repetition"),
        ("m.data * 100000000", "repetition"),
        ("x.data", "unknown name 'x'"),
        ("m.data ==", "not a Python expression"),
        ("m.data := 1", "not a Python expression"),
    ],
)
def test_filter_refuses_everything_else(expr: str, why: str) -> None:
    with pytest.raises(filt.FilterError) as exc:
        filt.compile_filter(expr)
    assert why in str(exc.value)


def test_filter_failing_on_a_message_is_reported() -> None:
    from std_msgs.msg import String

    fn = filt.compile_filter("m.position[0] > 1")
    with pytest.raises(filt.FilterError, match="failed on a message: AttributeError"):
        fn(String(data="x"))


def test_hz_statistics_match_an_independent_computation() -> None:
    rng = np.random.default_rng(3)
    t = np.cumsum(0.04e9 + rng.normal(0, 1e6, 200)).astype(np.int64)
    hz = HzStats(window=150)
    for x in t:
        hz.add(int(x))
    d = np.diff(t)[-150:]
    rate, lo, hi, std, n = hz.stats()  # type: ignore[misc]
    assert n == 150
    assert rate == pytest.approx(1e9 / d.mean(), rel=1e-12)
    assert (lo, hi) == (pytest.approx(d.min() * 1e-9), pytest.approx(d.max() * 1e-9))
    assert std == pytest.approx(statistics.pstdev(d.tolist()) * 1e-9, rel=1e-9)
    text = hz.text()
    assert text is not None
    head, tail = text.split("\n")
    assert head == f"average rate: {1e9 / d.mean():.3f}" and tail.startswith("\tmin: ")
    assert tail.endswith("window: 150") and "std dev: " in tail
    hz.add(int(t[0]))  # time went backwards: restart
    assert hz.stats() is None and HzStats().text() is None
    assert math.isclose(rate, 25.0, rel_tol=0.01)


def test_set_fields_of_every_basic_kind() -> None:
    from diagnostic_msgs.msg import DiagnosticStatus
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Byte, Char, Float32, UInt8MultiArray

    b = Byte()
    fill.set_message_fields(b, {"data": 5})
    assert b.data == b"\x05"
    with pytest.raises(
        fill.MessageValueError, match=r"data: expected a byte \(an integer in \[0, 255\]\), got 300"
    ):
        fill.set_message_fields(Byte(), {"data": 300})
    c = Char()
    fill.set_message_fields(c, {"data": 65})
    assert c.data == 65
    with pytest.raises(fill.MessageValueError, match="out of range of float32"):
        fill.set_message_fields(Float32(), {"data": 1e39})
    u = UInt8MultiArray()
    fill.set_message_fields(u, {"data": [1, 2, 255], "layout": None})
    assert list(u.data) == [1, 2, 255]
    with pytest.raises(fill.MessageValueError, match=r"data\[1\]: 256 is out of range of uint8 \[0, 255\]"):
        fill.set_message_fields(UInt8MultiArray(), {"data": [1, 256]})
    st = DiagnosticStatus()
    fill.set_message_fields(st, {"level": 2, "name": "bridge"})
    assert st.level == b"\x02" and st.name == "bridge"
    clk = Clock()
    stamps = fill.set_message_fields(clk, {"clock": "now"})
    from builtin_interfaces.msg import Time

    stamps[0](Time(sec=11))
    assert clk.clock.sec == 11


def test_text_of_scalars_bytes_and_type_names() -> None:
    from rosidl_parser.definition import NamedType, NamespacedType, UnboundedWString

    assert layout.convert_value(b"abcdef", truncate=3) == "abc..." and layout.convert_value(b"ab") == "ab"
    assert layout.convert_value("abcdef", truncate=3) == "abc..."
    v = layout.convert_value(np.float64(1.5))
    assert v == 1.5 and type(v) is float
    assert (
        layout.value_to_csv("abcdef", truncate=3) == "abc..."
        and layout.value_to_csv(b"abcdef", truncate=3) == "b'abc...'"
    )
    assert layout.value_to_csv("abc", no_str=True) == "<string length: <3>>"
    assert layout.value_to_csv(np.int32(4)) == "4"
    assert layout._type_name(UnboundedWString()) == "wstring"
    assert layout._type_name(NamespacedType(["geometry_msgs", "msg"], "Point")) == "geometry_msgs/msg/Point"
    assert layout._type_name(NamedType("Thing")) == "Thing" and layout._type_name(object()) == "unknown"
    assert layout._abbreviate([], NamedType("Thing")) == "unknown"


def test_filter_limits() -> None:
    with pytest.raises(filt.FilterError, match="longer than 1000"):
        filt.compile_filter("m.a == 1 and " * 100 + "True")
    with pytest.raises(filt.FilterError, match="limited to 256 characters"):
        filt.compile_filter("m.data == '" + "x" * 300 + "'")
