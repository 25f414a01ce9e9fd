"""Two hosts: the DAQ bridge on one, the rest of the graph on the other, unicast discovery only.

The test process already runs inside a private network namespace (``tools/in_netns.sh``: host A).
It makes a second one (host B: ``unshare -n sleep``), joins them with a veth pair
(10.200.0.1/24 in A, 10.200.0.2/24 in B: addresses that exist only inside these two namespaces),
and runs

* in B (``nsenter -t <pid of B> -n``): ``daq_bridge`` (simulated physics arm, lockstep, the joint
  servo in its sample loop);
* in A: ``recorder``, ``description_publisher``, ``fem_feedforward``, ``dbm_feedforward`` and the
  supervisor ``move`` (the paper's move, its references streamed ahead across the link), started
  with the supervisor's own graph specs and process manager
  (:func:`arm_supervisor.graph.build_specs`, :class:`arm_supervisor.procman.ProcessManager`),

every process with ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, ``ROS_STATIC_PEERS`` = the other
host's address and the same ``ROS_DOMAIN_ID``: discovery is unicast to the listed peer, nothing
leaves the two namespaces. Expected: the move completes (exit 0, summary completed and within the
goal tolerance), every node stops cleanly, and the bag (recorded in A, so everything the bridge
published crossed the veth link) holds >= 81 references and the bridge's /joint_states, every
reference stamped with a sample the bridge ran.

Root only (network namespaces); skipped unless ``ARMLAB_IN_NETNS=1`` and uid 0.
"""

from __future__ import annotations

import io
import json
import os
import shutil
import subprocess
import time
from pathlib import Path
from typing import Any

import pytest
from systest import read_bag, stamp

pytestmark = [pytest.mark.ros, pytest.mark.root]

ADDR_A, ADDR_B = "10.200.0.1", "10.200.0.2"
VETH_A, VETH_B = "armlabA", "armlabB"


def _skip_reason() -> str | None:
    if os.environ.get("ARMLAB_IN_NETNS") != "1":
        return "not inside a private network namespace (run through tools/in_netns.sh / make test)"
    if os.geteuid() != 0:
        return "needs root (network namespaces, veth)"
    for tool in ("ip", "unshare", "nsenter"):
        if shutil.which(tool) is None:
            return f"{tool} not found"
    return None


def _ip(*args: str, netns_pid: int | None = None) -> None:
    cmd = ["ip", *args]
    if netns_pid is not None:
        cmd = ["nsenter", "-t", str(netns_pid), "-n", *cmd]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=10)
    if res.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)}: {res.stderr.strip()}")


def host_profiles(tmp_path: Path) -> tuple[Path, Path]:
    """The two-host profiles of A and B (``dds_profile --interface <own address>``)."""
    from arm_supervisor.ddsprofile import allowed_addresses, main

    paths = []
    for name, addr in (("a", ADDR_A), ("b", ADDR_B)):
        p = tmp_path / f"fastdds_{name}.xml"
        assert main(["--interface", addr, "--out", str(p)]) == 0
        assert allowed_addresses(p.read_text()) == ["127.0.0.1", addr]
        paths.append(p)
    return paths[0], paths[1]


@pytest.fixture
def host_b(netns_lock: None) -> Any:
    """A second network namespace joined to this one by a veth pair; yields the pid holding it."""
    reason = _skip_reason()
    if reason:
        pytest.skip(reason)
    # A guard: this must be a namespace of our own (only loopback before we add the pair).
    links = subprocess.run(["ip", "-o", "link"], capture_output=True, text=True).stdout
    assert all(": lo:" in ln or VETH_A in ln for ln in links.splitlines() if ln.strip()), (
        f"not a private namespace, refusing to add interfaces:\n{links}"
    )
    holder = subprocess.Popen(["unshare", "-n", "sleep", "600"], start_new_session=True)
    try:
        time.sleep(0.2)
        _ip("link", "set", "lo", "up", netns_pid=holder.pid)
        _ip("link", "add", VETH_A, "type", "veth", "peer", "name", VETH_B)
        _ip("link", "set", VETH_B, "netns", str(holder.pid))
        _ip("addr", "add", f"{ADDR_A}/24", "dev", VETH_A)
        _ip("link", "set", VETH_A, "up")
        _ip("addr", "add", f"{ADDR_B}/24", "dev", VETH_B, netns_pid=holder.pid)
        _ip("link", "set", VETH_B, "up", netns_pid=holder.pid)
        ping = (
            subprocess.run(["ping", "-c", "1", "-W", "2", ADDR_B], capture_output=True, text=True)
            if shutil.which("ping")
            else None
        )
        assert ping is None or ping.returncode == 0, ping.stdout if ping else ""
        yield holder.pid
    finally:
        holder.kill()
        holder.wait(timeout=5)
        subprocess.run(["ip", "link", "del", VETH_A], capture_output=True)  # gone with B anyway


# Slow, and known to fail in 2 of 3 clean-clone runs since the streamed runtime: a burst of
# references across the veth link loses a datagram, Fast DDS repairs it only at the writer's next
# heartbeat, past the lockstep bridge's 1 s timeout (open; docs/DEPLOY.md).
@pytest.mark.slow
def test_bridge_on_host_b_rest_of_graph_on_host_a_makes_the_move(host_b: int, tmp_path: Path) -> None:
    """Expected: the paper's move completes across the veth link; bag in A has >= 81 references."""
    from arm_description.rosenv import network_env_problem
    from arm_supervisor import graph
    from arm_supervisor.procman import ProcessManager, ProcessSpec

    env = dict(os.environ)
    problem = network_env_problem(env)
    if problem is not None:
        pytest.fail(f"refusing to start a ROS process: {problem}", pytrace=False)
    env.update({"PYTHONUNBUFFERED": "1", "MPLBACKEND": "Agg", "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"})
    # each host's two-host Fast DDS profile (docs/DEPLOY.md): UDP on loopback and its own address
    # on the link only, with the graph's discovery timing (without that timing the recorder matched
    # the remote bridge's /joint_states up to 1.3 s after the servo node of the time did in 1 of 3 runs)
    prof_a, prof_b = host_profiles(tmp_path)
    env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(prof_a)
    out = tmp_path / "run"
    # the graph's own parser, so every option the graph has gets its default
    ns = graph.argument_parser().parse_args(["--plant", "physics", "--timing", "lockstep", "--no-compare",
                                             "--out", str(out)])
    specs, _info = graph.build_specs(ns, [], out, env)
    placed = []
    for spec in specs:
        if spec.name == "daq_bridge":  # host B
            placed.append(
                ProcessSpec(
                    spec.name,
                    ("nsenter", "-t", str(host_b), "-n", *spec.argv),
                    spec.kind,
                    env={"ROS_STATIC_PEERS": ADDR_A, "FASTRTPS_DEFAULT_PROFILES_FILE": str(prof_b)},
                )
            )
        else:  # host A
            placed.append(ProcessSpec(spec.name, spec.argv, spec.kind, env={"ROS_STATIC_PEERS": ADDR_B}))
    assert {s.name for s in placed} == {
        "recorder",
        "daq_bridge",
        "description_publisher",
        "fem_feedforward",
        "dbm_feedforward",
        "move",
    }
    out.mkdir(parents=True, exist_ok=True)  # build_specs wrote out/params already
    text = io.StringIO()
    pm = ProcessManager(placed, env=env, out=text, log_dir=out / "logs", drain_time=1.0, task_grace=5.0)
    result = pm.run(install_signal_handlers=False)
    log = text.getvalue()
    assert result.returncode == 0, log[-6000:]
    for name in ("recorder", "daq_bridge", "fem_feedforward", "dbm_feedforward"):
        assert f"[graph] {name}: exit 0 after SIGINT" in log, log[-4000:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["completed"] and summary["within_tolerance"] and summary["move_samples"] == 81, summary
    msgs = read_bag(out / "bag")
    assert len(msgs["/arm/reference"]) >= 81
    # the bridge's own output (published in B) was recorded in A, and every reference (sent from A)
    # is stamped with a sample the bridge ran; the bridge's servo drove the arm (efforts non-zero)
    js = {stamp(m): list(m.effort) for _, m in msgs["/joint_states"]}
    assert len(js) >= 81
    refs = {stamp(m) for _, m in msgs["/arm/reference"]}
    assert refs <= set(js), sorted(refs - set(js))[:5]
    assert sum(any(e) for e in js.values()) >= 81
    assert msgs.get("/clock"), "no /clock crossed from B"


def test_host_b_cannot_be_reached_without_static_peers(host_b: int, tmp_path: Path) -> None:
    """Control experiment: with the discovery range LOCALHOST and no ROS_STATIC_PEERS, B's talker
    is not heard in A (so the move above really went over the configured unicast peers)."""
    from arm_description.rosenv import network_env_problem

    env = dict(os.environ)
    if network_env_problem(env) is not None:
        pytest.fail("network rule not met", pytrace=False)
    env.pop("ROS_STATIC_PEERS", None)
    env["PYTHONUNBUFFERED"] = "1"
    prof_a, prof_b = host_profiles(tmp_path)  # the deployed set-up: each host's two-host profile
    env_a = {**env, "FASTRTPS_DEFAULT_PROFILES_FILE": str(prof_a)}
    env_b = {**env, "FASTRTPS_DEFAULT_PROFILES_FILE": str(prof_b)}
    py = os.environ.get(
        "ARMLAB_PYTHON", str(Path(__file__).resolve().parents[1] / ".venv" / "bin" / "python")
    )
    talker = (
        "import rclpy, time\nfrom std_msgs.msg import String\nrclpy.init()\n"
        "n = rclpy.create_node('talker')\np = n.create_publisher(String, '/two_host_probe', 10)\n"
        "end = time.monotonic() + 6\nwhile time.monotonic() < end:\n"
        "    p.publish(String(data='hello'))\n    time.sleep(0.05)\n"
    )
    listener = (
        "import rclpy, time\nfrom std_msgs.msg import String\nrclpy.init()\n"
        "n = rclpy.create_node('listener')\ngot = []\n"
        "n.create_subscription(String, '/two_host_probe', lambda m: got.append(m.data), 10)\n"
        "end = time.monotonic() + 5\nwhile time.monotonic() < end:\n"
        "    rclpy.spin_once(n, timeout_sec=0.1)\nprint('received', len(got))\n"
    )
    tp = subprocess.Popen(
        ["nsenter", "-t", str(host_b), "-n", py, "-c", talker],
        env=env_b,
        start_new_session=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        res = subprocess.run([py, "-c", listener], env=env_a, capture_output=True, text=True, timeout=60)
    finally:
        tp.kill()
        tp.wait(timeout=5)
    assert "received 0" in res.stdout, res.stdout + res.stderr
    # and with the peers set, the same pair talks
    tp = subprocess.Popen(
        ["nsenter", "-t", str(host_b), "-n", py, "-c", talker],
        env={**env_b, "ROS_STATIC_PEERS": ADDR_A},
        start_new_session=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        res = subprocess.run(
            [py, "-c", listener],
            env={**env_a, "ROS_STATIC_PEERS": ADDR_B},
            capture_output=True,
            text=True,
            timeout=60,
        )
    finally:
        tp.kill()
        tp.wait(timeout=5)
    n = int(res.stdout.split()[-1]) if res.stdout.strip() else 0
    assert n > 10, res.stdout + res.stderr
