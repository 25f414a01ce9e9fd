"""Who can reach an armlab participant: the sockets Fast DDS binds, and a third host that tries.

``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` limits where a participant announces itself, not who
can connect. The test process already runs in a private network namespace (host A,
``tools/in_netns.sh``). It makes a second one (host C: ``unshare -n sleep``) joined by a veth pair,
10.200.0.1/24 in A and 10.200.0.3/24 in C (addresses that exist only in these two namespaces), so
that A has a non-loopback interface to bind to. C plays a third machine on the lab network: default
transports, ``ROS_STATIC_PEERS`` = A's address, the same domain. In A a talker and a listener run
with the profile under test; in C a talker and a listener too; then

* every UDP socket of A's processes (``/proc/<pid>/fd`` socket inodes against
  ``/proc/<pid>/net/udp{,6}``) is read: with the shipped profile every socket on a port Fast DDS
  receives on is bound to 127.0.0.1; the only non-loopback ones are the send-only sockets (ephemeral
  ports) of the unrestricted UDPv4 transport rmw_fastrtps appends in LOCALHOST mode, and datagrams
  C sends to them stay unread in the kernel queue (nothing reads them);
* C sends a datagram to each of A's DDS receive ports: refused (ICMP port unreachable);
* C's and A's talkers and listeners: nothing crosses in either direction.

Negative control (so that the test can fail): the same discovery timing without the allowlist
binds 0.0.0.0 on the DDS ports, C's datagrams are accepted, and C joins A's graph both ways. The
two-host profile (``dds_profile --interface 10.200.0.1``) binds loopback and that address only, and
then C, on that link, does join: the allowlist limits interfaces, not hosts (docs/DEPLOY.md).

The three scenarios run at once, each on a ROS domain of its own (no other test worker's), so that
their listeners' 16 s overlap (one module fixture, ~18 s instead of 3 x 17 s).

Root only (network namespaces); skipped unless ``ARMLAB_IN_NETNS=1`` and uid 0.
"""

from __future__ import annotations

import ipaddress
import json
import os
import shutil
import signal
import socket
import struct
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import pytest

pytestmark = [pytest.mark.ros, pytest.mark.root]

ADDR_A, ADDR_C = "10.200.0.1", "10.200.0.3"
VETH_A, VETH_C = "armlabDA", "armlabDC"
LOOPBACK = ipaddress.IPv4Network("127.0.0.0/8")

TALKER = (
    "import sys, time, rclpy\nfrom std_msgs.msg import String\nrclpy.init()\n"
    "n = rclpy.create_node('dds_probe_talker')\np = n.create_publisher(String, sys.argv[1], 10)\n"
    "end = time.monotonic() + float(sys.argv[2])\nwhile time.monotonic() < end:\n"
    "    p.publish(String(data='hello'))\n    time.sleep(0.05)\n"
)
LISTENER = (
    "import sys, time, rclpy\nfrom std_msgs.msg import String\nrclpy.init()\n"
    "n = rclpy.create_node('dds_probe_listener')\ngot = []\n"
    "n.create_subscription(String, sys.argv[1], lambda m: got.append(1), 10)\n"
    "end = time.monotonic() + float(sys.argv[2])\nwhile time.monotonic() < end:\n"
    "    rclpy.spin_once(n, timeout_sec=0.1)\nprint('received', len(got), flush=True)\n"
)
#: From C: datagrams to each port of ADDR_A (three rounds, 0.7 s apart); "refused" when an ICMP
#: port-unreachable came back (nothing bound there), else "accepted".
UDP_PROBE = (
    "import json, socket, sys, time\nports = [int(p) for p in sys.argv[2:]]\nsocks = {}\n"
    "for p in ports:\n    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)\n"
    "    s.connect((sys.argv[1], p))\n    socks[p] = s\nres = {p: 'accepted' for p in ports}\n"
    "for _ in range(3):\n    for p, s in socks.items():\n        try:\n"
    "            s.send(b'armlab-probe')\n        except ConnectionRefusedError:\n"
    "            res[p] = 'refused'\n    time.sleep(0.7)\n    for p, s in socks.items():\n        try:\n"
    "            s.recv(64, socket.MSG_DONTWAIT)\n        except ConnectionRefusedError:\n"
    "            res[p] = 'refused'\n        except BlockingIOError:\n            pass\n"
    "print(json.dumps(res))\n"
)
#: The discovery timing of the shipped profile without its transport part: the negative control.
CONTROL_PROFILE = """<?xml version="1.0" encoding="UTF-8"?>
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="control" is_default_profile="true">
    <rtps><builtin><discovery_config>
      <initialAnnouncements><count>20</count><period><sec>0</sec><nanosec>100000000</nanosec></period>
      </initialAnnouncements>
      <leaseAnnouncement><sec>0</sec><nanosec>500000000</nanosec></leaseAnnouncement>
    </discovery_config></builtin></rtps>
  </participant>
</profiles>
"""


def _skip_reason() -> str | None:
    if os.environ.get("ARMLAB_IN_NETNS") != "1":
        return "not inside a private network namespace (run through tools/in_netns.sh / make test)"
    if os.geteuid() != 0:
        return "needs root (network namespaces, veth)"
    for tool in ("ip", "unshare", "nsenter"):
        if shutil.which(tool) is None:
            return f"{tool} not found"
    return None


def _run(cmd: list[str]) -> None:
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=10)
    if res.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)}: {res.stderr.strip()}")


@pytest.fixture(scope="module")
def host_c(netns_lock: None) -> Iterator[int]:
    """A second network namespace joined to this one by a veth pair; yields the pid holding it."""
    reason = _skip_reason()
    if reason:
        pytest.skip(reason)
    links = subprocess.run(["ip", "-o", "link"], capture_output=True, text=True).stdout
    assert all(": lo:" in ln for ln in links.splitlines() if ln.strip()), (
        f"not a private namespace with loopback only, refusing to add interfaces:\n{links}"
    )
    holder = subprocess.Popen(["unshare", "-n", "sleep", "600"], start_new_session=True)
    in_c = ["nsenter", "-t", str(holder.pid), "-n"]
    ratelimit = Path("/proc/sys/net/ipv4/icmp_ratelimit")  # this namespace's own setting
    old_limit = ratelimit.read_text().strip()
    try:
        time.sleep(0.2)
        _run([*in_c, "ip", "link", "set", "lo", "up"])
        _run(["ip", "link", "add", VETH_A, "type", "veth", "peer", "name", VETH_C])
        _run(["ip", "link", "set", VETH_C, "netns", str(holder.pid)])
        _run(["ip", "addr", "add", f"{ADDR_A}/24", "dev", VETH_A])
        _run(["ip", "link", "set", VETH_A, "up"])
        _run([*in_c, "ip", "addr", "add", f"{ADDR_C}/24", "dev", VETH_C])
        _run([*in_c, "ip", "link", "set", VETH_C, "up"])
        ratelimit.write_text("0\n")  # every probe of a closed port gets its ICMP answer
        yield holder.pid
    finally:
        ratelimit.write_text(old_limit + "\n")
        holder.kill()
        holder.wait(timeout=5)
        subprocess.run(["ip", "link", "del", VETH_A], capture_output=True)  # gone with C anyway


def udp_sockets(pid: int) -> list[dict[str, Any]]:
    """The UDP sockets process ``pid`` holds: bound address, port, receive queue (bytes)."""
    inodes = set()
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        try:
            target = os.readlink(fd)
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(target[8:-1])
    out = []
    for table in ("udp", "udp6"):
        for line in Path(f"/proc/{pid}/net/{table}").read_text().splitlines()[1:]:
            f = line.split()
            if f[9] not in inodes:
                continue
            hexaddr, hexport = f[1].split(":")
            raw = bytes.fromhex(hexaddr)
            if table == "udp":
                addr = socket.inet_ntop(socket.AF_INET, struct.pack("<I", int(hexaddr, 16)))
            else:  # four host-order 32-bit words
                addr = socket.inet_ntop(
                    socket.AF_INET6, b"".join(raw[i:i + 4][::-1] for i in range(0, 16, 4))
                )
            out.append({"table": table, "addr": addr, "port": int(hexport, 16), "inode": f[9],
                        "rx_queue": int(f[4].split(":")[1], 16)})
    return out


def dds_ports(domain: int) -> set[int]:
    """The RTPS well-known UDP ports of ``domain`` (RTPS 2.2, 9.6.1.1; 120 participants)."""
    pb = 7400 + 250 * domain
    return {pb, pb + 1} | {pb + 10 + 2 * p for p in range(120)} | {pb + 11 + 2 * p for p in range(120)}


def ephemeral_range() -> range:
    lo, hi = map(int, Path("/proc/sys/net/ipv4/ip_local_port_range").read_text().split())
    return range(lo, hi + 1)


def _loopback(addr: str) -> bool:
    ip = ipaddress.ip_address(addr)
    if isinstance(ip, ipaddress.IPv6Address):
        return ip.is_loopback or (ip.ipv4_mapped is not None and ip.ipv4_mapped in LOOPBACK)
    return ip in LOOPBACK


def scenario(
    host_c: int,
    ros_process: Callable[..., subprocess.Popen[Any]],
    ros_env: dict[str, str],
    profile_a: Path,
    profile_c: Path,
) -> dict[str, Any]:
    """Talker+listener in A (``profile_a``) and in C (``profile_c``, static peer A); read A's sockets
    while they run and probe them from C. Returns sockets, probe results and the message counts."""
    in_c = ["nsenter", "-t", str(host_c), "-n"]
    py = sys.executable
    env_a = {"FASTRTPS_DEFAULT_PROFILES_FILE": str(profile_a), "PYTHONUNBUFFERED": "1"}
    env_c = {"FASTRTPS_DEFAULT_PROFILES_FILE": str(profile_c), "PYTHONUNBUFFERED": "1",
             "ROS_STATIC_PEERS": ADDR_A}
    # the talkers outlive the measurements (stopped by the fixture); the listeners count for 16 s
    a_talk = ros_process([py, "-c", TALKER, "/probe_from_a", "60"], env=env_a)
    a_listen = ros_process([py, "-c", LISTENER, "/probe_from_c", "16"], env=env_a)
    ros_process([*in_c, py, "-c", TALKER, "/probe_from_c", "60"], env=env_c)
    c_listen = ros_process([*in_c, py, "-c", LISTENER, "/probe_from_a", "16"], env=env_c)
    time.sleep(6.0)  # both sides up, discovery announcements sent, matching (if any) done
    socks = {p.pid: udp_sockets(p.pid) for p in (a_talk, a_listen)}
    shm = {p.pid: "/dev/shm/fastrtps_" in Path(f"/proc/{p.pid}/maps").read_text() for p in (a_talk, a_listen)}
    domain = int(ros_env["ROS_DOMAIN_ID"])
    recv_ports = sorted({s["port"] for ss in socks.values() for s in ss
                         if s["port"] in dds_ports(domain) or s["port"] not in ephemeral_range()})
    other_ports = sorted({s["port"] for ss in socks.values() for s in ss
                          if not _loopback(s["addr"]) and s["port"] not in recv_ports})
    probe = subprocess.run([*in_c, py, "-c", UDP_PROBE, ADDR_A, *map(str, recv_ports + other_ports)],
                           capture_output=True, text=True, timeout=60)
    assert probe.returncode == 0, probe.stderr
    time.sleep(1.0)  # give a reader, if there were one, time to drain what C sent
    after = {p.pid: udp_sockets(p.pid) for p in (a_talk, a_listen)}
    counts = {}
    for name, proc in (("a_heard_c", a_listen), ("c_heard_a", c_listen)):
        out, _ = proc.communicate(timeout=60)
        assert proc.returncode == 0, out
        assert "XMLPARSER" not in out, f"the profile did not load:\n{out}"
        counts[name] = int(out.split("received")[-1].split()[0])
    return {"sockets": socks, "after": after, "shm": shm, "probe": json.loads(probe.stdout),
            "recv_ports": recv_ports, "other_ports": other_ports, "counts": counts, "domain": domain}


def shipped_profile(env: dict[str, str]) -> Path:
    from arm_supervisor import graph

    p = graph.share_file("arm_supervisor", "config/fastdds_discovery.xml", env)
    assert p is not None, "config/fastdds_discovery.xml is not installed (make build)"
    return p


def spare_domains(n: int) -> list[int]:
    """This worker's ROS domain and ``n - 1`` more that no other test worker uses (conftest.py gives
    worker w the domain (base - 1 + w * stride) % 101 + 1, stride = 101 // workers)."""
    mine = int(os.environ["ROS_DOMAIN_ID"])
    count = max(1, int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1") or 1))
    stride = max(1, 101 // count)
    taken = {(mine - 1 + k * stride) % 101 + 1 for k in range(-count, count + 1)}
    out, d = [mine], mine
    while len(out) < n:
        d = d % 101 + 1
        assert d != mine, "no spare ROS domain left"
        if d not in taken:
            out.append(d)
    return out


@pytest.fixture(scope="module")
def runs(host_c: int, tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Any]]:
    """The three scenarios at once, each on a domain of its own: name -> result (or its exception)."""
    from arm_description.rosenv import network_env_problem
    from arm_supervisor.ddsprofile import main

    tmp = tmp_path_factory.mktemp("dds")
    control = tmp / "control.xml"
    control.write_text(CONTROL_PROFILE)
    two_host = tmp / "two_host.xml"
    assert main(["--interface", ADDR_A, "--out", str(two_host)]) == 0
    base = dict(os.environ)
    plans = {"shipped": (shipped_profile(base), control), "control": (control, control),
             "two_host": (two_host, control)}
    procs: list[subprocess.Popen[Any]] = []

    def starter(scenario_env: dict[str, str]) -> Callable[..., subprocess.Popen[Any]]:
        def start(args: list[str], env: dict[str, str] | None = None) -> subprocess.Popen[Any]:
            full = {**scenario_env, **(env or {})}
            problem = network_env_problem(full)
            if problem is not None:
                pytest.fail(f"refusing to start a ROS process: {problem}", pytrace=False)
            proc = subprocess.Popen(args, env=full, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                    text=True, start_new_session=True)
            procs.append(proc)
            return proc

        return start

    results: dict[str, Any] = {}
    try:
        with ThreadPoolExecutor(len(plans)) as pool:
            futures = {}
            for (name, (prof_a, prof_c)), domain in zip(plans.items(), spare_domains(len(plans))):
                env = {**base, "ROS_DOMAIN_ID": str(domain)}
                futures[name] = pool.submit(scenario, host_c, starter(env), env, prof_a, prof_c)
            for name, fut in futures.items():
                try:
                    results[name] = fut.result()
                except BaseException as exc:  # each test reports its own scenario's failure
                    results[name] = exc
        yield results
    finally:
        for proc in procs:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGINT)
        for proc in procs:
            try:
                proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(timeout=5)


def result(runs: dict[str, Any], name: str) -> dict[str, Any]:
    r = runs[name]
    if isinstance(r, BaseException):
        raise r
    assert isinstance(r, dict)
    return r


def test_the_scenarios_ran_on_domains_of_their_own(runs: dict[str, Any]) -> None:
    domains = [result(runs, name)["domain"] for name in ("shipped", "control", "two_host")]
    assert len(set(domains)) == 3 and all(1 <= d <= 101 for d in domains), domains


def test_shipped_profile_listens_on_loopback_only_and_a_third_host_cannot_join(runs: dict[str, Any]) -> None:
    """Expected: every receive socket on 127.0.0.1; C's datagrams refused; 0 messages either way."""
    r = result(runs, "shipped")
    socks = [s for ss in r["sockets"].values() for s in ss]
    assert socks, "no UDP sockets seen: the processes did not start DDS"
    dds = dds_ports(r["domain"])
    assert any(s["port"] in dds for s in socks)
    eph = ephemeral_range()
    for s in socks:
        if s["port"] in dds or s["port"] not in eph:  # a port Fast DDS chose to receive on
            assert _loopback(s["addr"]), f"receive socket not on loopback: {s}\n{socks}"
        else:
            assert s["addr"] in ("0.0.0.0", "127.0.0.1", ADDR_A, "::"), s
    # nothing listens for C on A's address: every DDS port refuses
    assert r["recv_ports"] and all(r["probe"][str(p)] == "refused" for p in r["recv_ports"]), r["probe"]
    # the send-only sockets of rmw's own transport accept C's datagram but nobody reads it
    after = {s["inode"]: s for ss in r["after"].values() for s in ss}
    for s in socks:
        if not _loopback(s["addr"]) and s["inode"] in after:
            assert after[s["inode"]]["rx_queue"] > 0, f"datagram to {s} was read: {after[s['inode']]}"
    assert all(r["shm"].values()), f"shared memory transport not in use: {r['shm']}"
    assert r["counts"] == {"a_heard_c": 0, "c_heard_a": 0}, r["counts"]


def test_without_the_allowlist_dds_listens_on_every_interface_and_the_third_host_joins(
    runs: dict[str, Any],
) -> None:
    """Negative control: the same discovery timing without the transport part (what shipped before)."""
    r = result(runs, "control")
    dds = dds_ports(r["domain"])
    wild = [s for ss in r["sockets"].values() for s in ss
            if s["port"] in dds and s["addr"] in ("0.0.0.0", "::")]
    assert wild, r["sockets"]
    assert any(r["probe"][str(s["port"])] == "accepted" for s in wild), r["probe"]
    assert r["counts"]["a_heard_c"] > 10 and r["counts"]["c_heard_a"] > 10, r["counts"]


def test_two_host_profile_binds_loopback_and_the_named_address_only(runs: dict[str, Any]) -> None:
    """``dds_profile --interface 10.200.0.1``: receive sockets on 127.0.0.1 and 10.200.0.1 only; a host
    on that link (C) then reaches A: the allowlist limits interfaces, not hosts (docs/DEPLOY.md)."""
    r = result(runs, "two_host")
    dds = dds_ports(r["domain"])
    eph = ephemeral_range()
    recv = [s for ss in r["sockets"].values() for s in ss if s["port"] in dds or s["port"] not in eph]
    assert {s["addr"] for s in recv} == {"127.0.0.1", ADDR_A}, recv
    assert r["counts"]["a_heard_c"] > 10 and r["counts"]["c_heard_a"] > 10, r["counts"]
