#!/usr/bin/env python3
"""System benchmark: the whole graph as its users meet it, figures side by side in one run.

Run (the network rule applies: it starts the graph's processes)::

    source tools/ros_env.sh && source install/setup.bash \\
        && tools/in_netns.sh .venv/bin/python bench/bench_system.py [--quick] [--soak-seconds S]

Prints:

1. the raw rclpy pub/sub floor: JointState at 25 Hz from this process to a subscriber process
   (receive wall time minus the stamp set just before publishing);
2. the whole graph at 25 Hz real time (``graph --timing realtime``, the paper's move; references
   streamed 0.5 s ahead of the bridge, the servo in the bridge's sample loop): how far ahead of its
   sample each reference reached the recorder (the bridge's host), samples that lacked their values
   (the bridge's own counters), and the bridge's period error (publish-time differences of
   /joint_states), |error| p99;
3. peak RSS (VmHWM) per node of that run;
4. lockstep speed in x real time for the paper's move (graph, lockstep) and for a 2000-sample
   identification (``identify --plant physics``; ``--quick``: 500 samples);
5. recorder throughput and loss at 25 Hz (``--soak-seconds``, default 60 s; the issue's 10 minutes is
   ``--soak-seconds 600``) and at 1 kHz for 60 s (``--quick``: 10 s), next to the writers alone
   (functions of bench/bench_recorder.py);
6. FEM cost per sample next to Pinocchio RNEA (bench/bench_fem.py's ``run``; skipped with --quick), and
   the DBM feedforward's cost per sample next to an SRIV and an OE fit of 2000 samples
   (bench/bench_dbm.py's ``simulate``/``oe_fit``).

2b. the highest rate the full graph sustains in real time, recorder on: the same move with the
   bridge's ``rate`` and the arm file's ``sample_time`` (move, bridge, FEM) set to 25, 100, 250, 500,
   1000 Hz (``--quick``: 25, 100, 250), stopping at the first rate where the move fails; a rate is
   sustained when no sample of the run lacked its values at its stamp (the bridge's
   ``watchdog_misses`` and ``late_samples`` over the run: 0);
2c. the stall test: at 25 Hz real time, the supervisor (``move``) SIGSTOPped for 0.3 s mid-move with
   the default lookahead (0.5 s): samples that lacked their values (must be 0);
4. (above) also the ``graph`` command's wall time end to end (start-up, move, shutdown, bag check;
   ``--no-compare``) and the identification's.
"""

from __future__ import annotations

import argparse
import importlib.util
import io
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
for _pkg in ("arm_description", "arm_supervisor", "arm_fem_model", "arm_dbm_model", "arm_daq_bridge"):
    sys.path.insert(0, str(ROOT / "src" / _pkg))

from arm_description.rosenv import require_network_env  # noqa: E402

SUB_SCRIPT = """
import sys, time, json, rclpy
from sensor_msgs.msg import JointState
from arm_description.ros_common import control_qos
rclpy.init()
n = rclpy.create_node('floor_sub')
lat = []
def cb(m):
    lat.append(time.time_ns() - (m.header.stamp.sec * 10**9 + m.header.stamp.nanosec))
n.create_subscription(JointState, '/bench_floor', cb, control_qos())
print('ready', flush=True)
end = time.monotonic() + float(sys.argv[1])
while time.monotonic() < end:
    rclpy.spin_once(n, timeout_sec=0.05)
print(json.dumps(lat), flush=True)
"""


def stats_ms(x: list[float] | np.ndarray) -> str:
    """median / p99 / max of values in ms."""
    a = np.asarray(x, dtype=float)
    if a.size == 0:
        return "no data"
    return (
        f"median {np.median(a):.3f} ms, p99 {np.percentile(a, 99):.3f} ms, max {a.max():.3f} ms (n={a.size})"
    )


def floor(seconds: float) -> np.ndarray:
    """One-hop JointState latency at 25 Hz between two processes (ms)."""
    import rclpy
    from sensor_msgs.msg import JointState

    from arm_description.ros_common import control_qos, ns_to_time

    env = dict(
        os.environ,
        PYTHONPATH=os.pathsep.join([str(ROOT / "src" / "arm_description"), os.environ.get("PYTHONPATH", "")]),
    )
    sub = subprocess.Popen(
        [sys.executable, "-c", SUB_SCRIPT, str(seconds + 8)],
        stdout=subprocess.PIPE,
        text=True,
        env=env,
        start_new_session=True,
    )
    assert sub.stdout is not None
    sub.stdout.readline()
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("floor_pub", context=ctx)
    pub = node.create_publisher(JointState, "/bench_floor", control_qos())
    end = time.monotonic() + 15
    while pub.get_subscription_count() < 1 and time.monotonic() < end:
        time.sleep(0.05)
    time.sleep(0.5)
    msg = JointState(
        name=["slew", "shoulder", "elbow", "wrist"], position=[0.1] * 4, velocity=[0.0] * 4, effort=[0.0] * 4
    )
    t0 = time.monotonic()
    for k in range(int(seconds * 25)):
        msg.header.stamp = ns_to_time(time.time_ns())
        pub.publish(msg)
        delay = t0 + (k + 1) / 25 - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    out, _ = sub.communicate(timeout=seconds + 30)
    node.destroy_node()
    rclpy.shutdown(context=ctx)
    return np.asarray(json.loads(out.strip().splitlines()[-1]), dtype=float) / 1e6


def vmhwm_kb(pid: int) -> int | None:
    """Peak resident set (VmHWM, kB) of a live process."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1])
    except OSError:
        return None
    return None


def run_graph(
    out: Path, timing: str, move_args: list[str], rate: float = 25.0, stall: float = 0.0
) -> dict[str, Any]:
    """The graph in this process's manager; returns wall time, exit status and peak RSS per node."""
    import argparse as _ap

    from arm_supervisor import graph
    from arm_supervisor.procman import ProcessManager

    env = dict(os.environ)
    ns = _ap.Namespace(
        plant="physics",
        feedforward="none",
        timing=timing,
        models=None,
        seed=None,
        no_compare=True,
        wait_timeout=60.0,
        out=str(out),
        open_loop=False,
        rig=None,
        rig_seed=None,
        dbm_model=None,
        foxglove=False,
    )
    specs, _info = graph.build_specs(ns, move_args, out, env)
    if rate != 25.0:
        # The supervisor maps stamps to samples with the arm file's sample_time: give the move (and
        # the bridge, FEM) an arm file with T = 1/rate; the bridge's rate follows (later -p override
        # the params files). The plan keeps its 81 samples: it runs faster.
        from arm_description.params import default_arm_path

        text = Path(default_arm_path()).read_text()
        arm = out.parent / f"arm_{int(rate)}.yaml"
        arm.write_text(re.sub(r"(?m)^sample_time:.*$", f"sample_time: {1.0 / rate!r}", text))
        afile = ["-p", f"arm_file:={arm}"]
        extra = {
            "daq_bridge": ["-p", f"rate:={rate!r}", *afile],
            # the DBM models are 25 Hz models (Table 2, identified at 0.04 s): only the FEM at other rates
            "move": [*afile, "-p", "models:=[fem]"],
            "fem_feedforward": afile,
        }
        specs = [replace(s, argv=(*s.argv, *extra.get(s.name, []))) for s in specs]
    profile = graph.share_file("arm_supervisor", "config/fastdds_discovery.xml", env)
    if profile is not None and "FASTRTPS_DEFAULT_PROFILES_FILE" not in env:
        env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(profile)
    out.mkdir(parents=True, exist_ok=True)  # build_specs wrote out/params already
    log = io.StringIO()
    pm = ProcessManager(specs, env=env, out=log, log_dir=out / "logs", drain_time=1.0, task_grace=5.0)
    pids: dict[str, int] = {}
    peak: dict[str, int] = {}
    pm.on_start = lambda name, pid: pids.__setitem__(name, pid)
    done = threading.Event()

    def sample() -> None:
        while not done.is_set():
            for name, pid in list(pids.items()):
                v = vmhwm_kb(pid)
                if v is not None:
                    peak[name] = max(peak.get(name, 0), v)
            done.wait(0.1)

    th = threading.Thread(target=sample, daemon=True)
    th.start()
    stalled: list[float] = []

    def stall_move() -> None:  # SIGSTOP the supervisor mid-move for `stall` s (2c)
        while not done.is_set() and "streaming" not in log.getvalue():
            done.wait(0.01)
        if done.wait(1.5) or "move" not in pids:
            return
        os.kill(pids["move"], signal.SIGSTOP)
        t = time.monotonic()
        time.sleep(stall)
        os.kill(pids["move"], signal.SIGCONT)
        stalled.append(time.monotonic() - t)

    if stall > 0:
        threading.Thread(target=stall_move, daemon=True).start()
    t0 = time.monotonic()
    res = pm.run(install_signal_handlers=False)
    wall = time.monotonic() - t0
    done.set()
    th.join()
    return {
        "returncode": res.returncode,
        "wall": wall,
        "rss_kb": peak,
        "log": log.getvalue(),
        "stalled": stalled,
    }


def bag_times(bag: Path) -> dict[str, list[tuple[int, int, int]]]:
    """topic -> [(header stamp ns, log time ns, publish time ns)] (rosbags decodes the stamps)."""
    from mcap.reader import make_reader
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    out: dict[str, list[tuple[int, int, int]]] = {}
    mcap = next(bag.glob("*.mcap"))
    with open(mcap, "rb") as fh:
        for schema, channel, message in make_reader(fh).iter_messages():
            if channel.topic in (
                "/clock",
                "/arm/status",
                "/arm/planned_trajectory",
                "/robot_description",
                "/tf",
                "/tf_static",
            ):
                continue
            m: Any = store.deserialize_cdr(message.data, schema.name if schema else "")
            st = m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
            out.setdefault(channel.topic, []).append((st, message.log_time, message.publish_time))
    return out


def run_window(bag: Path) -> tuple[int, int]:
    """Stamps (first, last) of the run: the samples move streamed after activation (summary.json)."""
    summary = json.loads((bag.parent / "summary.json").read_text())
    origin = int(summary["origin_stamp_ns"])
    period = round(float(summary["sample_time_s"]) * 1e9)
    return origin, origin + (int(summary["samples_total"]) - 1) * period


def reference_lead(bag: Path) -> np.ndarray:
    """How long before its sample's /joint_states went out each run reference reached the recorder (ms)."""
    t = bag_times(bag)
    js = {s: pub for s, _log, pub in t["/joint_states"]}
    lo, hi = run_window(bag)
    return np.array(
        [(js[s] - log) / 1e6 for s, log, _pub in t["/arm/reference"] if lo <= s <= hi and s in js]
    )


def periods_ms(bag: Path) -> np.ndarray:
    """/joint_states publish-time differences over the run (ms)."""
    lo, hi = run_window(bag)
    pubs = sorted(pub for s, _l, pub in bag_times(bag)["/joint_states"] if lo <= s <= hi)
    return np.diff(np.array(pubs, dtype=float)) / 1e6


def statuses(bag: Path) -> list[dict[str, str]]:
    """Every /arm/status in the bag, as key/values."""
    from mcap.reader import make_reader
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    out: list[dict[str, str]] = []
    with open(next(bag.glob("*.mcap")), "rb") as fh:
        for schema, _channel, message in make_reader(fh).iter_messages(topics=["/arm/status"]):
            m: Any = store.deserialize_cdr(message.data, schema.name if schema else "")
            for st in m.status:
                out.append({kv.key: kv.value for kv in st.values})
    return out


def missed_samples(bag: Path) -> tuple[int, int, dict[str, str]]:
    """(samples of the run that lacked their values, samples of the run, the run's last active status).

    The bridge counts a sample that lacked its stream values at its stamp (held or neutral:
    ``watchdog_misses``) and stream samples that arrived after their window (``late_samples``); both
    are cumulative since start, and nothing is missing before activation, so the last status while
    active (or the deactivation's) holds the run's counts.
    """
    lo, hi = run_window(bag)
    active = [v for v in statuses(bag) if v.get("state") in ("active", "watchdog", "estop")]
    last = active[-1] if active else {}
    first = active[0] if active else {}

    def count(v: dict[str, str]) -> int:
        return int(v.get("watchdog_misses", "0")) + int(v.get("late_samples", "0"))

    missed = count(last) - count(first)  # since the activation (the status sent at the transition)
    n = sum(1 for s, _l, _p in bag_times(bag)["/joint_states"] if lo <= s <= hi)
    return missed, n, last


def rate_sweep(tmp: Path, rates: list[float]) -> None:
    """The paper's move through the full graph in real time at each rate; stop at the first failure."""
    best = 0.0
    print(
        "   rate    move     run samples  missed  late  reference lead min / median ms   period |error| p99"
    )
    for rate in rates:
        out = tmp / f"rate_{int(rate)}"
        r = run_graph(out, "realtime", [], rate=rate)
        bag = out / "bag"
        if not (bag / "metadata.yaml").is_file() or not (out / "summary.json").is_file():
            print(f"   {rate:5.0f} Hz  graph exit {r['returncode']}, no bag or summary")
            break
        ok = r["returncode"] == 0
        missed, n_run, st = missed_samples(bag)
        lead = reference_lead(bag)
        per = periods_ms(bag)
        err = np.percentile(np.abs(per - 1000.0 / rate), 99) if per.size else float("nan")
        q = f"{lead.min():.1f} / {np.median(lead):.1f}" if lead.size else "-"
        print(
            f"   {rate:5.0f} Hz  {'done  ' if ok else 'FAILED'}  {n_run:11d}  {missed:6d}  "
            f"{st.get('late_samples', '?'):>4s}  {q:>30s}   {err:.3f} ms"
        )
        if ok and missed == 0:
            best = rate
        if not ok or missed:
            reason = [ln for ln in r["log"].splitlines() if "error:" in ln or "FAILED" in ln][:1]
            print(
                f"   -> {'the move fails' if not ok else 'samples missed'} at {rate:g} Hz "
                f"({'; '.join(reason) or 'see the bridge counters'}); higher rates not tried"
            )
            break
    print(f"   highest rate without a missed sample in this run: {f'{best:g} Hz' if best else 'none'}")


def lockstep_speed(bag: Path) -> tuple[float, int]:
    """Simulated s per wall s over the run's /joint_states (bridge publish times), and their count."""
    lo, hi = run_window(bag)
    js = sorted((s, pub) for s, _l, pub in bag_times(bag)["/joint_states"] if lo <= s <= hi)
    return (js[-1][0] - js[0][0]) / max(1, js[-1][1] - js[0][1]), len(js)


def dbm_and_oe(repeat: int = 5) -> None:
    """DBM feedforward per sample (plan inversion + lookups, Table 2 models) and SRIV vs OE fits."""
    from arm_dbm_model.feedforward import FeedforwardPlanner
    from arm_dbm_model.models_io import load_models
    from arm_description.interfaces import JOINT_NAMES
    from arm_description.trajectory import plan_paper_move

    traj = plan_paper_move()
    names = list(JOINT_NAMES)
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        ff = FeedforwardPlanner(load_models())
        ff.set_plan(names, traj.t, traj.q)
        t1 = time.perf_counter()
        for k in range(len(traj.t)):
            ff.lookup(names, float(traj.t[k]), traj.q[k].tolist())
        t2 = time.perf_counter()
        times.append((t1 - t0, t2 - t1))
    inv, look = min(a for a, _ in times), min(b for _, b in times)
    n = len(traj.t)
    print(
        f"   DBM: load + invert the paper's plan ({n} samples, Table 2 linear) {1e3 * inv:.2f} ms "
        f"= {1e6 * inv / n:.1f} µs/sample; lookup per reference sample {1e6 * look / n:.1f} µs"
    )
    bd = _load_bench("bench_dbm")
    true = bd.table2()["slew"]
    u, y = bd.simulate(true, seed=1)[:2]
    fits = (
        ("SRIV", lambda: bd.sriv(u, y, true.structure)),
        ("OE (scipy least_squares)", lambda: bd.oe_fit(u, y, true.structure)),
    )
    for name, fn in fits:
        fn()
        best = min(_timed(fn) for _ in range(repeat))
        print(
            f"   {name:26s} fit of 2000 samples (slew [2 1 1]): {1e3 * best:7.2f} ms = "
            f"{1e6 * best / 2000:.2f} µs/sample"
        )


def _timed(fn: Any) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def _load_bench(name: str) -> Any:
    spec = importlib.util.spec_from_file_location(name, ROOT / "bench" / f"{name}.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _exe(pkg: str, exe: str) -> str:
    from arm_supervisor.graph import find_executable

    return find_executable(pkg, exe)


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and print the figures."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="short version (~3 min)")
    ap.add_argument(
        "--soak-seconds",
        type=float,
        default=None,
        help="recorder run at 25 Hz (default 60 s, --quick 10 s; the issue's soak is 600)",
    )
    args = ap.parse_args(argv)
    require_network_env(os.environ)
    soak = args.soak_seconds if args.soak_seconds is not None else (10.0 if args.quick else 60.0)
    khz = 10.0 if args.quick else 60.0
    ident_n = 500 if args.quick else 2000
    print(
        f"bench_system ({'quick' if args.quick else 'full'}; recorder soak {soak:g} s at 25 Hz, "
        f"{khz:g} s at 1 kHz; identification {ident_n} samples). Machine shared with other jobs: noisy."
    )
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        fl = floor(10.0 if args.quick else 30.0)
        print("\n1. raw rclpy pub/sub floor (JointState, 25 Hz, two processes):")
        print(f"   one hop: {stats_ms(fl)}")

        rt = run_graph(tmp / "rt", "realtime", [])
        print(
            "\n2. full graph, real time 25 Hz, paper's move (graph --timing realtime; references 0.5 s "
            "ahead, the servo in the bridge's loop):"
        )
        if rt["returncode"] != 0:
            print(f"   graph exited {rt['returncode']}; log tail:\n{rt['log'][-1500:]}")
        if (tmp / "rt" / "bag" / "metadata.yaml").is_file() and (tmp / "rt" / "summary.json").is_file():
            lead = reference_lead(tmp / "rt" / "bag")
            missed, n_run, st = missed_samples(tmp / "rt" / "bag")
            per = periods_ms(tmp / "rt" / "bag")
            print(f"   each reference reached the bridge's host before its sample by: {stats_ms(lead)}")
            print(
                f"   samples of the run that lacked their values: {missed} of {n_run} (bridge: watchdog "
                f"misses {st.get('watchdog_misses')}, late {st.get('late_samples')})"
            )
            print(
                f"   bridge period: mean {per.mean():.3f} ms, min {per.min():.3f} ms, "
                f"max {per.max():.3f} ms; "
                f"|error| median {np.median(np.abs(per - 40.0)):.3f} ms, "
                f"p99 {np.percentile(np.abs(per - 40.0), 99):.3f} ms (target <= 1 ms)"
            )
            print(
                f"   bridge's own figures: period p99 {st.get('period_p99_ms')} ms, max "
                f"{st.get('period_max_ms')} ms, I/O mean {st.get('io_mean_ms')} ms, "
                f"overruns {st.get('overruns')}"
            )
        rates = [25.0, 100.0, 250.0] if args.quick else [25.0, 100.0, 250.0, 500.0, 1000.0]
        print(
            "\n2b. highest rate the full graph sustains in real time, recorder on (bridge rate and arm "
            "sample_time set; the plan keeps its 81 samples, so it runs faster in time):"
        )
        rate_sweep(tmp, rates)
        st_run = run_graph(tmp / "stall", "realtime", [], stall=0.3)
        print("\n2c. stall test: move SIGSTOPped mid-move at 25 Hz real time, default lookahead 0.5 s:")
        if st_run["stalled"] and (tmp / "stall" / "summary.json").is_file():
            missed, n_run, st = missed_samples(tmp / "stall" / "bag")
            print(
                f"   stalled {st_run['stalled'][0]:.3f} s; graph exit {st_run['returncode']}; samples that "
                f"lacked their values: {missed} of {n_run} (target 0)"
            )
        else:
            print(f"   the stall did not happen (graph exit {st_run['returncode']})")
        print("\n3. peak RSS per node (VmHWM) in the 25 Hz run:")
        for name, kb in sorted(rt["rss_kb"].items()):
            print(f"   {name:16s} {kb / 1024:7.1f} MiB")

        print("\n4. lockstep speed (default rig, the graph's defaults):")
        walls = []
        for i in range(1 if args.quick else 3):
            t0 = time.monotonic()
            res = subprocess.run(
                [_exe("arm_supervisor", "graph"), "--out", str(tmp / f"ls{i}"), "--no-compare"],
                capture_output=True,
                text=True,
                timeout=300,
            )
            walls.append(time.monotonic() - t0)
            if res.returncode != 0 or not (tmp / f"ls{i}" / "summary.json").is_file():
                print(f"   graph exited {res.returncode}: {res.stdout[-800:]}")
                break
            speed, n = lockstep_speed(tmp / f"ls{i}" / "bag")
            print(
                f"   paper's move (graph, {n} run samples incl. holds): {speed:.1f}x real time "
                "inside the move; "
                f"graph wall time incl. start-up and shutdown {walls[-1]:.1f} s (--no-compare)"
            )
        t0 = time.monotonic()
        res = subprocess.run(
            [_exe("arm_supervisor", "graph"), "--out", str(tmp / "lsr")],
            capture_output=True,
            text=True,
            timeout=300,
        )
        print(
            f"   with the comparison report: graph wall time {time.monotonic() - t0:.1f} s "
            f"(exit {res.returncode})"
        )
        for fit in (False, True):
            t0 = time.monotonic()
            out_dir = tmp / f"ident{int(fit)}"
            res = subprocess.run(
                [
                    _exe("arm_supervisor", "identify"),
                    "--plant",
                    "physics",
                    "--samples",
                    str(ident_n),
                    *([] if fit else ["--no-fit"]),
                    "--out",
                    str(out_dir),
                ],
                capture_output=True,
                text=True,
                timeout=900,
            )
            wall = time.monotonic() - t0
            if res.returncode == 0 and (out_dir / "bag" / "metadata.yaml").is_file():
                info = json.loads((out_dir / "identify.json").read_text())
                lo, hi = int(info["first_stamp_ns"]), int(info["last_stamp_ns"])
                js = sorted(
                    (s_, p_) for s_, _l, p_ in bag_times(out_dir / "bag")["/joint_states"] if lo <= s_ <= hi
                )
                sp = (js[-1][0] - js[0][0]) / max(1, js[-1][1] - js[0][1])
                print(
                    f"   identification ({ident_n} samples, {ident_n * 0.04:.0f} s simulated"
                    f"{', with the fit' if fit else ', --no-fit'}): {sp:.1f}x real time during the "
                    "experiment; "
                    f"whole command end to end {wall:.1f} s"
                )
            else:
                print(f"   identify exited {res.returncode}: {res.stderr[-800:]}")

        print(f"\n5. recorder (bench_recorder.py functions), 25 Hz for {soak:g} s and 1 kHz for {khz:g} s:")
        br = _load_bench("bench_recorder")
        br.bench_writers(20_000 if args.quick else 100_000, tmp)
        rec = _exe("arm_supervisor", "recorder")
        br.bench_recorder(25.0, soak, tmp, rec)
        br.bench_recorder(1000.0, khz, tmp, rec)

        if not args.quick:
            print("\n6. model cost per sample (bench/bench_fem.py run/report):")
            try:
                bf = _load_bench("bench_fem")
                print(bf.report(bf.run(3, 2000)))
            except Exception as exc:  # another engineer's bench; report, do not hide the rest
                print(f"   bench_fem failed: {exc!r}")
        print("\n6b. DBM cost per sample and an OE fit (bench/bench_dbm.py functions):")
        try:
            dbm_and_oe(2 if args.quick else 5)
        except Exception as exc:
            print(f"   DBM/OE figures failed: {exc!r}")
    shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
