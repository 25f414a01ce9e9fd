"""Benchmark of the DAQ bridge: sim speed, lockstep round trip, real-time period jitter.

Run (network rule, built workspace):
    source tools/ros_env.sh && export ROS_DOMAIN_ID=14 && source install/setup.bash \
      && tools/in_netns.sh .venv/bin/python bench/bench_daq.py [--quick]

Prints, side by side in one run:
1. simulated seconds per wall second of the physics and table2 plants, through the ROS-free
   bridge cycle (read -> calibrate -> limits -> write) and for the bare plant;
2. lockstep round trip per sample: the installed daq_bridge (lockstep, active) and an
   in-process servo that answers every /joint_states with an /arm/command;
3. period jitter of the installed daq_bridge at 25 Hz real time, seen by a subscriber and by
   the bridge itself (/arm/status).
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
for pkg in ("arm_description", "arm_daq_bridge"):
    sys.path.insert(0, str(ROOT / "src" / pkg))

from arm_daq_bridge.factory import Settings, make_bridge  # noqa: E402

NAMES = ["slew", "shoulder", "elbow", "wrist"]


def sim_speed(plant: str, n: int, rig: str = "nominal") -> tuple[float, float]:
    """(sim s per wall s through the bridge cycle, same for the bare plant)."""
    b = make_bridge(Settings(plant=plant, table2_model="sdp", rig=rig))
    b.open()
    b.activate()
    dt = b.dt
    t0 = time.perf_counter()
    for k in range(n):
        b.sense(k * 40_000_000)
        b.submit(NAMES, [30 * math.sin(k / 10), 20 * math.sin(k / 13), 20 * math.cos(k / 7), 10.0],
                 k * 40_000_000)
        b.actuate()
    bridge_rate = n * dt / (time.perf_counter() - t0)
    return bridge_rate, bare_speed(plant, n, rig)


def bare_speed(plant: str, n: int, rig: str = "nominal", stepping: str = "") -> float:
    """Sim s per wall s of the bare plant (read, write), optionally with a PhysicsSim stepping."""
    bridge = make_bridge(Settings(plant=plant, rig=rig))
    plant_obj, dt = bridge.backend, bridge.dt
    if stepping:
        plant_obj.stepping = stepping  # type: ignore[attr-defined]
    plant_obj.open()
    t0 = time.perf_counter()
    for k in range(n):
        plant_obj.read()
        plant_obj.write([30 * math.sin(k / 10), 0.0, 0.0, 0.0])
    return n * dt / (time.perf_counter() - t0)


def exe() -> str:
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        p = Path(prefix) / "lib" / "arm_daq_bridge" / "daq_bridge"
        if prefix and p.is_file():
            return str(p)
    sys.exit("error: daq_bridge not installed (make build, then source install/setup.bash)")


def ros_run(args: list[str], n_samples: int, answer: bool, timeout: float
            ) -> tuple[np.ndarray, list[dict[str, str]]]:
    """Start daq_bridge with args; return arrival times (s) of /joint_states and status values."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor
    from sensor_msgs.msg import JointState

    from arm_description.ros_common import control_qos

    rclpy.init()
    node = rclpy.create_node("bench_daq")
    arrivals: list[float] = []
    status: list[dict[str, str]] = []
    pub = node.create_publisher(JointState, "/arm/command", control_qos())

    def on_state(msg: JointState) -> None:
        arrivals.append(time.perf_counter())
        if answer:
            cmd = JointState()
            cmd.header.stamp = msg.header.stamp
            cmd.name = NAMES
            cmd.effort = [max(-50.0, min(50.0, 2.0 * (20.0 - math.degrees(msg.position[0])))), 0.0, 0.0, 0.0]
            pub.publish(cmd)

    node.create_subscription(JointState, "/joint_states", on_state, control_qos())
    node.create_subscription(DiagnosticArray, "/arm/status",
                             lambda m: status.append({kv.key: kv.value for kv in m.status[0].values}),
                             control_qos())
    proc = subprocess.Popen([exe(), "--ros-args", *args, "-p", f"max_samples:={n_samples}"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT, start_new_session=True)
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    end = time.monotonic() + timeout
    try:
        while proc.poll() is None and time.monotonic() < end:
            ex.spin_once(timeout_sec=0.01)
        for _ in range(20):
            ex.spin_once(timeout_sec=0.01)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGINT)
            proc.wait(timeout=10)
        node.destroy_node()
        rclpy.shutdown()
    return np.asarray(arrivals), status


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer samples")
    args = ap.parse_args()
    n_sim = 500 if args.quick else 2500
    print(f"# bench_daq: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f} (shared machine)")
    print("## 1. simulated seconds per wall second")
    for plant, rig in (("physics", "nominal"), ("physics", "default"), ("table2", "nominal")):
        br, bare = sim_speed(plant, n_sim, rig)
        label = f"{plant} {rig} rig" if plant == "physics" else plant
        print(f"plant {label:20s}: bridge cycle {br:8.1f} x real time   bare plant {bare:8.1f} x real time"
              f"   ({n_sim} samples, {1e3 * 0.04 / bare:.3f} ms per 40 ms sample)")
    ref = bare_speed("physics", n_sim // 5, "default", "reference")
    print(f"plant physics default rig, per-step Python loop (stepping=reference): bare plant {ref:8.1f}"
          f" x real time   ({n_sim // 5} samples, {1e3 * 0.04 / ref:.3f} ms per 40 ms sample)")
    n_ls = 300 if args.quick else 1000
    print("## 2. lockstep round trip per sample (bridge process <-> in-process servo)")
    arr, _ = ros_run(["-p", "timing:=lockstep", "-p", "start_active:=true"], n_ls, answer=True, timeout=120)
    d = np.diff(arr[len(arr) // 10:]) * 1e3
    print(f"lockstep: {len(arr)} samples, round trip median {np.median(d):.3f} ms, p99 "
          f"{np.percentile(d, 99):.3f} ms, max {d.max():.3f} ms -> {1e3 / np.median(d):.0f} samples/s "
          f"({1e3 / np.median(d) * 0.04:.1f} x real time)")
    n_rt = 250 if args.quick else 750
    print("## 3. real-time period jitter at 25 Hz")
    arr, status = ros_run(["-p", "timing:=realtime", "-p", "status_every:=25"], n_rt, answer=True,
                          timeout=n_rt * 0.04 + 30)
    d = np.diff(arr[5:]) * 1e3
    err = np.abs(d - 40.0)
    print(f"subscriber: {len(arr)} samples, period mean {d.mean():.3f} ms, |error| median "
          f"{np.median(err):.3f} ms, p99 {np.percentile(err, 99):.3f} ms, max {err.max():.3f} ms")
    if status:
        s = status[-1]
        print(f"bridge itself: period p99 {s['period_p99_ms']} ms, max {s['period_max_ms']} ms, "
              f"I/O mean {s['io_mean_ms']} ms, max {s['io_max_ms']} ms, overruns {s['overruns']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
