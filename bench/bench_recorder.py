#!/usr/bin/env python3
"""Recorder throughput: the writers alone, then the recorder node at 25 Hz and 1 kHz.

Run (the network rule applies: it starts a recorder process and a publisher)::

    source tools/ros_env.sh && source install/setup.bash \
        && tools/in_netns.sh .venv/bin/python bench/bench_recorder.py

Prints, side by side in one run: messages/s of rosbags' MCAP writer and of armlab's bag.writer.BagWriter
(writing the same JointState CDR payloads, zstd chunks for BagWriter, flush every 0.5 s), and
for the recorder process at 25 Hz and 1 kHz: messages sent/recorded, its CPU use, and the
receive-minus-publish latency it recorded.
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT / "src" / "arm_supervisor"), str(ROOT / "src" / "arm_description")]

from arm_description.rosenv import require_network_env  # noqa: E402
from arm_supervisor.bag.info import bag_info  # noqa: E402
from arm_supervisor.bag.reader import read_messages  # noqa: E402
from arm_supervisor.bag.writer import BagWriter  # noqa: E402


def payloads(n: int) -> list[bytes]:
    """JointState CDR payloads (4 joints), serialized by rosbags."""
    import numpy as np
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY).types
    store = get_typestore(Stores.ROS2_JAZZY)
    out = []
    rng = np.random.default_rng(1)
    for k in range(n):
        m = ts["sensor_msgs/msg/JointState"](
            header=ts["std_msgs/msg/Header"](stamp=ts["builtin_interfaces/msg/Time"](sec=k, nanosec=0),
                                             frame_id=""),
            name=["slew", "shoulder", "elbow", "wrist"], position=rng.random(4),
            velocity=rng.random(4), effort=rng.random(4))
        out.append(bytes(store.serialize_cdr(m, "sensor_msgs/msg/JointState")))
    return out


def bench_writers(n: int, tmp: Path) -> None:
    from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    data = payloads(1000)
    store = get_typestore(Stores.ROS2_JAZZY)
    t = time.perf_counter()
    with Writer(tmp / "rosbags", version=9, storage_plugin=StoragePlugin.MCAP) as w:
        c = w.add_connection("/joint_states", "sensor_msgs/msg/JointState", typestore=store)
        for k in range(n):
            w.write(c, 10**18 + k * 1000, data[k % 1000])
    t_rosbags = time.perf_counter() - t
    t = time.perf_counter()
    wz = Writer(tmp / "rosbags_zstd", version=9, storage_plugin=StoragePlugin.MCAP)
    wz.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    with wz:
        c = wz.add_connection("/joint_states", "sensor_msgs/msg/JointState", typestore=store)
        for k in range(n):
            wz.write(c, 10**18 + k * 1000, data[k % 1000])
    t_rosbags_z = time.perf_counter() - t
    t = time.perf_counter()
    with BagWriter(tmp / "ours") as bw:
        bw.add_topic("/joint_states", "sensor_msgs/msg/JointState")
        for k in range(n):
            bw.write("/joint_states", 10**18 + k * 1000, data[k % 1000])
    t_ours = time.perf_counter() - t
    size_r = sum(p.stat().st_size for p in (tmp / "rosbags").iterdir())
    size_b = sum(p.stat().st_size for p in (tmp / "ours").iterdir())
    size_z = sum(p.stat().st_size for p in (tmp / "rosbags_zstd").iterdir())
    print(f"writers, {n} JointState messages ({len(data[0])} B each):")
    print(f"  rosbags Writer (MCAP, uncompressed)  {n / t_rosbags:10.0f} msg/s   {size_r / 1e6:6.2f} MB")
    print(f"  rosbags Writer (MCAP, zstd chunks)   {n / t_rosbags_z:10.0f} msg/s   {size_z / 1e6:6.2f} MB")
    print(f"  bag.writer.BagWriter (MCAP, zstd)    {n / t_ours:10.0f} msg/s   {size_b / 1e6:6.2f} MB"
          f"   speed ours/rosbags-zstd {t_rosbags_z / t_ours:.2f}x")


def cpu_seconds(pid: int) -> float:
    """utime + stime of a process (and its waited-for children) from /proc."""
    with open(f"/proc/{pid}/stat") as fh:
        f = fh.read().rsplit(")", 1)[1].split()
    tck = os.sysconf("SC_CLK_TCK")
    return (int(f[11]) + int(f[12])) / tck


def bench_recorder(rate: float, seconds: float, tmp: Path, exe: str) -> None:
    import rclpy
    from sensor_msgs.msg import JointState

    from arm_description.ros_common import qos_for

    out = tmp / f"rec_{int(rate)}"
    proc = subprocess.Popen([exe, "--ros-args", "-p", f"output:={out}"], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True)
    assert proc.stdout is not None
    while "recording to" not in (line := proc.stdout.readline()):
        if not line:
            raise SystemExit("recorder did not start")
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("bench_pub", context=ctx)
    pub = node.create_publisher(JointState, "/joint_states", qos_for("/joint_states"))
    end = time.monotonic() + 15
    while pub.get_subscription_count() < 1 and time.monotonic() < end:
        time.sleep(0.05)
    time.sleep(1.0)
    msg = JointState(name=["slew", "shoulder", "elbow", "wrist"], position=[0.1] * 4, velocity=[0.2] * 4,
                     effort=[0.3] * 4)
    n = int(rate * seconds)
    cpu0, w0 = cpu_seconds(proc.pid), time.monotonic()
    t0 = time.monotonic()
    for k in range(n):
        msg.header.stamp.sec = k
        pub.publish(msg)
        delay = t0 + (k + 1) / rate - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    time.sleep(0.5)
    cpu1, w1 = cpu_seconds(proc.pid), time.monotonic()
    os.killpg(proc.pid, signal.SIGINT)
    rest, _ = proc.communicate(timeout=20)
    if os.environ.get("BENCH_DEBUG"):
        print(rest)
    node.destroy_node()
    rclpy.shutdown(context=ctx)
    msgs = list(read_messages(out, ["/joint_states"]))
    if os.environ.get("BENCH_DEBUG"):
        got = [m.data for m in msgs]
        from rosbags.typesys import Stores, get_typestore
        st = get_typestore(Stores.ROS2_JAZZY)
        ks = [st.deserialize_cdr(d, "sensor_msgs/msg/JointState").header.stamp.sec for d in got]
        missing = sorted(set(range(n)) - set(ks))
        print("missing", len(missing), missing[:20], missing[-20:])
    lat = sorted((m.log_time - m.publish_time) / 1e6 for m in msgs)
    p99 = lat[int(0.99 * (len(lat) - 1))] if lat else float("nan")
    print(f"  recorder at {rate:6.0f} Hz for {seconds:.0f} s: sent {n}, recorded {len(msgs)}, "
          f"CPU {100 * (cpu1 - cpu0) / (w1 - w0):5.1f} % of one core, "
          f"latency median {statistics.median(lat) if lat else float('nan'):.2f} ms p99 {p99:.2f} ms, "
          f"{bag_info(out).chunk_count} chunks")


def main() -> int:
    """Run the benchmark."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-n", type=int, default=100_000, help="messages for the writer comparison")
    ap.add_argument("--seconds", type=float, default=4.0, help="duration of each recorder run")
    ap.add_argument("--rates", type=float, nargs="+", default=[25.0, 1000.0],
                    help="recorder runs at these rates, Hz (10-minute soak: --rates 25 --seconds 600)")
    ap.add_argument("--no-writers", action="store_true", help="skip the writer comparison")
    args = ap.parse_args()
    require_network_env(os.environ)
    exe = shutil.which("recorder") or str(ROOT / "install" / "arm_supervisor" / "lib" / "arm_supervisor"
                                          / "recorder")
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        if not args.no_writers:
            bench_writers(args.n, tmp)
        print("recorder node (separate process, raw subscription, BagWriter):")
        for rate in args.rates:
            bench_recorder(rate, args.seconds, tmp, exe)
    return 0


if __name__ == "__main__":
    sys.exit(main())
