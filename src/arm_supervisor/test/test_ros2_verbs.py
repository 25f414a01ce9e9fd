"""The ``ros2`` front-end's verbs against real running nodes, in ros2cli's output formats.

One real ``daq_bridge`` (simulated arm, 25 Hz) runs for the whole module; in-process rclpy nodes
add a parameter server, publishers and subscribers where a test needs a known truth. Every call
goes through ``tools/ros2`` (the front-end as a user runs it), with ``FASTRTPS_DEFAULT_PROFILES_FILE``
cleared so that the front-end itself must give the tools the graph's discovery profile.
"""

from __future__ import annotations

import ast
import contextlib
import os
import re
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import pytest
import yaml
from rostest_util import Lines, Spinner, wait_until

ROOT = Path(__file__).resolve().parents[3]
FRONTEND = ROOT / "tools" / "ros2"

pytestmark = pytest.mark.ros
JS = "sensor_msgs/msg/JointState"


def _env() -> dict[str, str]:
    from arm_description.rosenv import network_env_problem

    env = dict(os.environ)
    problem = network_env_problem(env)
    if problem is not None:
        pytest.fail(f"refusing to start a ROS process: {problem}", pytrace=False)
    env["FASTRTPS_DEFAULT_PROFILES_FILE"] = ""  # the front-end must set the graph's profile itself
    env["PYTHONUNBUFFERED"] = "1"
    return env


def ros2(*args: str, timeout: float = 60, stdin: str | None = None) -> subprocess.CompletedProcess[str]:
    """Run ``ros2 ARGS`` through the front-end; stdout and stderr kept apart."""
    return subprocess.run(
        [sys.executable, str(FRONTEND), *args],
        capture_output=True,
        text=True,
        env=_env(),
        timeout=timeout,
        input=stdin,
    )


def ros2_bg(*args: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, str(FRONTEND), *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env=_env(),
        start_new_session=True,
    )


def _stop(proc: subprocess.Popen[str]) -> None:
    if proc.poll() is None:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=5)


@pytest.fixture(scope="module")
def bridge() -> Iterator[subprocess.Popen[str]]:
    """Run the real daq_bridge for the module (sim backend, 25 Hz), started by ``ros2 run``."""
    proc = ros2_bg("run", "arm_daq_bridge", "daq_bridge")
    out = Lines(proc)
    try:
        yield proc
    finally:
        _stop(proc)
        assert "Traceback" not in out.text(), out.text()[-3000:]


@pytest.fixture
def probe(rclpy_context: Any, bridge: Any) -> Iterator[Any]:
    """Create and spin an in-process node 'verb_probe' that has seen the bridge's /joint_states."""
    import rclpy

    node = rclpy.create_node("verb_probe", context=rclpy_context)
    spin = Spinner(node, rclpy_context)
    try:
        assert wait_until(lambda: node.count_publishers("/joint_states") >= 1, 30), "bridge did not come up"
        yield node
    finally:
        spin.stop()
        node.destroy_node()


def test_service_list_type_and_call_estop(probe: Any) -> None:
    from diagnostic_msgs.msg import DiagnosticArray

    from arm_description.ros_common import qos_for

    states: list[str] = []
    probe.create_subscription(
        DiagnosticArray,
        "/arm/status",
        lambda m: states.extend(kv.value for s in m.status for kv in s.values if kv.key == "state"),
        qos_for("/arm/status"),
    )
    out = ros2("service", "list", "-t")
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    for srv in ("estop", "activate", "deactivate", "reset"):
        assert f"/arm/{srv} [std_srvs/srv/Trigger]" in lines
    assert lines == sorted(lines)
    out = ros2("service", "type", "/arm/estop")
    assert (out.returncode, out.stdout) == (0, "std_srvs/srv/Trigger\n")
    out = ros2("service", "call", "/arm/estop", "std_srvs/srv/Trigger")
    assert out.returncode == 0, out.stderr
    text = out.stdout.replace("waiting for service to become available...\n", "")
    assert re.fullmatch(
        r"requester: making request: std_srvs\.srv\.Trigger_Request\(\)\n\n"
        r"response:\nstd_srvs\.srv\.Trigger_Response\(success=True, message='[^']*e-stop[^']*'\)\n\n",
        text,
    ), text
    assert wait_until(lambda: states[-1:] == ["estop"], 10), states[-5:]  # the bridge really latched it
    out = ros2("service", "call", "/arm/reset", "std_srvs/srv/Trigger", "{}")
    assert out.returncode == 0 and "Trigger_Response(success=" in out.stdout


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (
            ["service", "call", "/arm/estop", "std_srvs/srv/Trigger", "{fast: true}"],
            "error: Failed to populate field: fast: Trigger_Request has no field 'fast'",
        ),
        (["service", "call", "/arm/estop", "std_srvs/srv/Nope"], "'std_srvs/srv/Nope' is not installed"),
        (["service", "call", "/arm/estop", "std_msgs/msg/String"], "is not of the form pkg/srv/Name"),
        (["service", "call", "/arm/estop", "std_srvs/srv/Trigger", "{a: [1"], "not valid YAML"),
        (
            ["service", "call", "/no/such", "std_srvs/srv/Trigger", "--timeout", "0.5"],
            "service /no/such (std_srvs/srv/Trigger) did not become available within 0.5 s",
        ),
        (["service", "type", "/no/such", "--spin-time", "0.3"], "error: Unknown service '/no/such'"),
        (
            ["topic", "pub", "/x", "std_msgs/msg/Float64", "{data: .nan}", "--once"],
            "data: nan is not a finite number",
        ),
        (["topic", "pub", "/x", "std_msgs/msg/String", "{dat: a}", "--once"], "String has no field 'dat'"),
        (["topic", "pub", "/x", "std_msgs/msg/String", "[1, 2]", "--once"], "needs to be a dictionary"),
        (["topic", "info", "/no/such", "--spin-time", "0.3"], "error: Unknown topic '/no/such'"),
        (["topic", "type", "/no/such", "--spin-time", "0.3"], "error: Unknown topic '/no/such'"),
        (["topic", "echo", "/x", "std_msgs/msg/String", "--filter", "__import__('os')"], "only calls of"),
        (
            ["topic", "echo", "/x", "std_msgs/msg/String", "--raw", "--csv"],
            "--raw prints the serialized bytes",
        ),
        (
            ["node", "info", "/no_such_node", "--spin-time", "0.3"],
            "error: Unable to find node '/no_such_node'",
        ),
        (["param", "get", "/no_such_node", "x", "--timeout", "0.3"], "error: Node not found: /no_such_node"),
        (["param", "list", "--filter", "(", "/daq_bridge"], "not a regular expression"),
        (["interface", "show", "std_srvs/srv/Nope"], "Could not find the interface"),
        (["interface", "show", "nope_pkg/msg/X"], "error: Unknown package 'nope_pkg'"),
        (["interface", "show", "std_msgs/String"], "Expected three parts"),
        (["bag", "play", "/nonexistent", "--remap", "a:b"], "--remap 'a:b': expected old_topic:=new_topic"),
    ],
)
def test_bad_input_exits_2_with_a_specific_message(args: list[str], message: str) -> None:
    out = ros2(*args)
    assert out.returncode == 2, (out.stdout, out.stderr)
    assert message in out.stderr and "Traceback" not in out.stderr, out.stderr


def test_param_list_get_set_through_rcl_interfaces(probe: Any, rclpy_context: Any) -> None:
    import rclpy

    node = rclpy.create_node("param_probe", context=rclpy_context)
    node.declare_parameter("gain", 25)
    node.declare_parameter("ratio", 0.5)
    node.declare_parameter("label", "arm")
    node.declare_parameter("flags", [True, False])
    spin = Spinner(node, rclpy_context)
    try:
        out = ros2("param", "list", "/param_probe", "--param-type")
        assert out.returncode == 0, out.stderr
        assert out.stdout.splitlines() == [
            "  flags (type: boolean array)",
            "  gain (type: integer)",
            "  label (type: string)",
            "  ratio (type: double)",
            "  start_type_description_service (type: boolean)",
            "  use_sim_time (type: boolean)",
        ]
        assert ros2("param", "get", "/param_probe", "gain").stdout == "Integer value is: 25\n"
        assert ros2("param", "get", "param_probe", "ratio").stdout == "Double value is: 0.5\n"
        assert ros2("param", "get", "/param_probe", "label").stdout == "String value is: arm\n"
        assert ros2("param", "get", "/param_probe", "flags").stdout == "Boolean values are: [True, False]\n"
        assert ros2("param", "get", "/param_probe", "gain", "--hide-type").stdout == "25\n"
        out = ros2("param", "set", "/param_probe", "gain", "30")
        assert (out.returncode, out.stdout) == (0, "Set parameter successful\n"), out.stderr
        assert node.get_parameter("gain").value == 30  # the node itself has the new value
        out = ros2("param", "set", "/param_probe", "gain", "fast")
        assert out.returncode == 1 and out.stderr.startswith("Setting parameter failed"), out
        assert node.get_parameter("gain").value == 30
        out = ros2("param", "get", "/daq_bridge", "backend")
        assert out.stdout == "String value is: sim\n", out
        out = ros2("param", "list")
        assert "/daq_bridge:" in out.stdout.splitlines() and "  backend" in out.stdout.splitlines()
    finally:
        spin.stop()
        node.destroy_node()


def test_node_list_and_info(probe: Any) -> None:
    out = ros2("node", "list")
    assert out.returncode == 0, out.stderr
    names = out.stdout.splitlines()
    assert "/daq_bridge" in names and "/verb_probe" in names and names == sorted(names)
    assert not any(n.rsplit("/", 1)[1].startswith("_") for n in names)  # the tool's own node is hidden
    assert ros2("node", "list", "-c").stdout.strip() == str(len(names))
    out = ros2("node", "info", "/daq_bridge")
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    heads = [i for i, x in enumerate(lines) if x.startswith("  ") and not x.startswith("    ")]
    assert lines[0] == "/daq_bridge"
    assert [lines[i] for i in heads] == [
        "  Subscribers:",
        "  Publishers:",
        "  Service Servers:",
        "  Service Clients:",
        "  Action Servers:",
        "  Action Clients:",
    ]
    section = lambda k: lines[heads[k] + 1 : heads[k + 1] if k + 1 < len(heads) else None]  # noqa: E731
    assert "    /arm/command: sensor_msgs/msg/JointState" in section(0)
    assert "    /joint_states: sensor_msgs/msg/JointState" in section(1)
    assert "    /arm/status: diagnostic_msgs/msg/DiagnosticArray" in section(1)
    assert "    /arm/estop: std_srvs/srv/Trigger" in section(2)
    assert section(5) == [""]  # ros2cli prints an empty line for an empty section


def test_topic_info_type_and_hz(probe: Any) -> None:
    from sensor_msgs.msg import JointState

    from arm_description.ros_common import qos_for

    probe.create_subscription(JointState, "/joint_states", lambda m: None, qos_for("/joint_states"))
    out = ros2("topic", "type", "/joint_states")
    assert (out.returncode, out.stdout) == (0, "sensor_msgs/msg/JointState\n")
    out = ros2("topic", "info", "/joint_states")
    assert out.returncode == 0, out.stderr
    m = re.fullmatch(
        r"Type: sensor_msgs/msg/JointState\nPublisher count: 1\nSubscription count: (\d+)\n", out.stdout
    )
    assert m and int(m.group(1)) >= 1, out.stdout
    out = ros2("topic", "info", "/joint_states", "-v")
    blocks = out.stdout.split("\n\n")
    assert blocks[:2] == ["Type: sensor_msgs/msg/JointState", "Publisher count: 1"]
    pub = blocks[2].splitlines()
    assert pub[:3] == ["Node name: daq_bridge", "Node namespace: /", "Topic type: sensor_msgs/msg/JointState"]
    assert pub[3].startswith("Topic type hash: RIHS01_") and "Endpoint type: PUBLISHER" in pub
    assert "QoS profile:" in pub and "  Reliability: RELIABLE" in pub and "  Durability: VOLATILE" in pub
    assert any(b.startswith("Subscription count: ") for b in blocks)
    assert "Node name: verb_probe" in out.stdout and "Endpoint type: SUBSCRIPTION" in out.stdout
    hz = ros2_bg("topic", "hz", "/joint_states")
    lines = Lines(hz)
    try:
        assert wait_until(lambda: sum(x.startswith("average rate:") for x in lines.lines) >= 2, 20), (
            lines.text()
        )
    finally:
        _stop(hz)
    rates = [float(x.split(":")[1]) for x in lines.lines if x.startswith("average rate:")]
    assert all(22.0 < r < 28.0 for r in rates), rates  # the bridge runs at 25 Hz
    detail = [x for x in lines.lines if x.startswith("\tmin: ")]
    assert detail and re.fullmatch(
        r"\tmin: \d+\.\d{3}s max: \d+\.\d{3}s std dev: \d+\.\d{5}s window: \d+", detail[0]
    ), detail


def test_topic_pub_once_and_times(probe: Any) -> None:
    from std_msgs.msg import String

    got: list[str] = []
    probe.create_subscription(String, "/armlab_pub_test", lambda m: got.append(m.data), 10)
    out = ros2("topic", "pub", "--once", "/armlab_pub_test", "std_msgs/msg/String", "{data: hello}")
    assert out.returncode == 0, out.stderr
    assert "publisher: beginning loop\n" in out.stdout
    assert "publishing #1: std_msgs.msg.String(data='hello')\n" in out.stdout
    assert wait_until(lambda: got == ["hello"], 5), got
    out = ros2(
        "topic", "pub", "-t", "3", "-r", "20", "/armlab_pub_test", "std_msgs/msg/String", "data: again"
    )
    assert out.returncode == 0, out.stderr
    assert [x for x in out.stdout.splitlines() if x.startswith("publishing #")] == [
        f"publishing #{k}: std_msgs.msg.String(data='again')" for k in (1, 2, 3)
    ]
    assert wait_until(lambda: got == ["hello"] + ["again"] * 3, 5), got


def test_echo_csv_filter_flow_raw_and_qos(probe: Any) -> None:
    from sensor_msgs.msg import JointState

    pub = probe.create_publisher(JointState, "/armlab_echo_opts", 10)
    procs = {
        "csv": ros2_bg("topic", "echo", "/armlab_echo_opts", "--csv", "--once"),
        "filter": ros2_bg(
            "topic",
            "echo",
            "/armlab_echo_opts",
            "--filter",
            "m[0] >= 3",
            "--count",
            "2",
            "--field",
            "position",
        ),
        "flow": ros2_bg("topic", "echo", "/armlab_echo_opts", JS, "--flow-style", "--once"),
        "raw": ros2_bg("topic", "echo", "/armlab_echo_opts", JS, "--raw", "--once"),
        "qos": ros2_bg(
            "topic",
            "echo",
            "/armlab_echo_opts",
            JS,
            "--qos-reliability",
            "reliable",
            "--qos-depth",
            "5",
            "--qos-history",
            "keep_last",
            "--once",
            "--no-arr",
        ),
    }
    outs = {k: Lines(p) for k, p in procs.items()}
    try:
        k = 0
        end = time.monotonic() + 40
        while any(p.poll() is None for p in procs.values()) and time.monotonic() < end:
            m = JointState(name=["slew"], position=[float(k)])
            m.header.stamp.sec = k
            pub.publish(m)
            k += 1
            time.sleep(0.05)
        assert all(p.wait(timeout=5) == 0 for p in procs.values()), {n: o.text() for n, o in outs.items()}
    finally:
        for p in procs.values():
            _stop(p)
    txt = {
        n: "\n".join(x for x in o.text().splitlines() if not x.startswith("WARNING")) for n, o in outs.items()
    }
    sec, nsec, frame, name, pos, vel, eff = txt["csv"].split(",")
    assert (nsec, frame, name, vel, eff) == ("0", "", "slew", "", "") and float(pos) == float(sec)
    docs = [yaml.safe_load(d) for d in txt["filter"].split("---") if d.strip()]
    assert len(docs) == 2 and all(d[0] >= 3 for d in docs) and docs[1][0] == docs[0][0] + 1
    flow = txt["flow"].splitlines()
    assert flow[1] == "---" and flow[0].startswith("{header: {stamp: {sec: ") and "name: [slew]" in flow[0]
    # the CDR bytes as Python prints them (ros2cli's --raw: str(bytes)); quoted with " when they hold
    # a ' (0x27: the message whose stamp is 39 s)
    raw = txt["raw"]
    assert raw.endswith("\n---") and raw.startswith(("b'", 'b"'))
    assert ast.literal_eval(raw[: -len("\n---")]).startswith(b"\x00\x01\x00\x00")
    q = yaml.safe_load(txt["qos"].split("---")[0])
    assert q["position"] == "<sequence type: double, length: 1>"
    assert q["name"] == "<sequence type: string, length: 1>"


def test_interface_show_prints_the_installed_definitions() -> None:
    from arm_supervisor.interface_cli import interface_path

    trig = Path(interface_path("std_srvs/srv/Trigger")).read_text().splitlines()
    out = ros2("interface", "show", "std_srvs/srv/Trigger")
    assert out.returncode == 0 and out.stdout.splitlines() == [x.rstrip() for x in trig]
    out = ros2("interface", "show", "--no-comments", "sensor_msgs/msg/JointState")
    # ros2cli keeps a bare '#' line: rosidl_adapter's parser records no comment text for it
    assert [x for x in out.stdout.splitlines() if x != "#"] == [
        "std_msgs/Header header",
        "\tbuiltin_interfaces/Time stamp",
        "\t\tint32 sec",
        "\t\tuint32 nanosec",
        "\tstring frame_id",
        "string[] name",
        "float64[] position",
        "float64[] velocity",
        "float64[] effort",
    ]
    full = ros2("interface", "show", "sensor_msgs/msg/JointState").stdout.splitlines()
    own = Path(interface_path("sensor_msgs/msg/JointState")).read_text().splitlines()
    assert [x for x in full if not x.startswith("\t")] == [x.rstrip() for x in own]  # top level: verbatim
    assert "\tstring frame_id" in full and not any(x.startswith("\t#") for x in full)
    allc = ros2("interface", "show", "--all-comments", "sensor_msgs/msg/JointState").stdout.splitlines()
    assert any(x.startswith("\t#") for x in allc)  # Header's own comments, nested
    piped = ros2("interface", "show", "-", stdin="std_srvs/srv/Trigger\n")
    assert piped.stdout == ros2("interface", "show", "std_srvs/srv/Trigger").stdout


def _graph_tries(probe: Any, topic_tries: int, node_tries: int) -> list[str]:
    from std_msgs.msg import String

    probe.create_publisher(String, "/armlab_graph_probe", 10)
    want_topics = {
        "/joint_states",
        "/arm/status",
        "/arm/command",
        "/armlab_graph_probe",
        "/rosout",
        "/parameter_events",
    }
    want_nodes = {"/daq_bridge", "/verb_probe"}
    misses: list[str] = []

    def one(job: tuple[str, int]) -> None:
        verb, k = job
        out = ros2(verb, "list")
        lost = (want_topics if verb == "topic" else want_nodes) - set(out.stdout.split())
        if out.returncode or lost:
            misses.append(f"{verb} list try {k}: missing {sorted(lost)} (exit {out.returncode})")

    jobs = [("topic", k) for k in range(topic_tries)] + [("node", k) for k in range(node_tries)]
    with ThreadPoolExecutor(max_workers=4) as pool:  # four tools at once on two cores: a loaded machine
        list(pool.map(one, jobs))
    return misses


@pytest.mark.quiet_machine  # discovery timing: the claim holds for this machine, not shared with a worker
def test_topic_list_sees_the_whole_running_graph_20_of_20(probe: Any) -> None:
    """Each of 20 ``ros2 topic list`` (and 5 ``ros2 node list``) sees every topic and node."""
    misses = _graph_tries(probe, 20, 5)
    assert not misses, misses


@pytest.mark.slow
def test_topic_and_node_list_20_of_20_each(probe: Any) -> None:
    """20 ``ros2 topic list`` and 20 ``ros2 node list``, four at a time (~40 s)."""
    misses = _graph_tries(probe, 20, 20)
    assert not misses, misses
