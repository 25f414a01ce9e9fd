"""Fault test: the recorder runs out of disk space in the middle of a recording.

A publisher (in this process) streams /joint_states with 2000 random positions per message
(16 kB that zstd cannot shrink) at 50 Hz, numbered by header stamp, to a ``recorder`` whose bag
directory cannot grow past ~2 MB, in two ways:

* ``tmpfs`` (root only): the bag lives on a 2 MiB tmpfs mounted in a private mount namespace of
  the recorder (``unshare -m``; nothing outside the test sees it); afterwards the bag is copied out;
* ``rlimit``: RLIMIT_FSIZE = 2 MiB on the recorder process (SIGXFSZ ignored so writes fail with
  EFBIG instead of killing it), for machines where mounting is not permitted.

Expected: the recorder notices (``error: ...`` on stderr naming the cause (ENOSPC / EFBIG), no
traceback) and exits by itself with a non-zero status (so the graph's process manager stops the
run: a run that cannot be recorded must not go on); the part already written stays readable:
after ``bag reindex`` the bag opens with ``rosbags`` and holds a contiguous run of the published
samples from the first recorded one (nothing invented, no gap), at least everything flushed
before the disk filled (>= 1 s of samples).
"""

from __future__ import annotations

import os
import resource
import shutil
import signal
import subprocess
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from systest import exe

pytestmark = pytest.mark.ros

LIMIT = 2 * 1024 * 1024
RATE = 50.0
WIDTH = 2000


def _can_mount() -> bool:
    if os.geteuid() != 0 or shutil.which("unshare") is None:
        return False
    return subprocess.run(["unshare", "-m", "true"], capture_output=True).returncode == 0


def _fsize_limit() -> None:
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (LIMIT, LIMIT))


class Streamer:
    """Publish big /joint_states at RATE in a thread; remember the stamps published."""

    def __init__(self) -> None:
        import rclpy
        from rclpy.context import Context
        from sensor_msgs.msg import JointState

        from arm_description.ros_common import control_qos

        self.ctx = Context()
        rclpy.init(context=self.ctx)
        self.node = rclpy.create_node("disk_filler", context=self.ctx)
        self.pub = self.node.create_publisher(JointState, "/joint_states", control_qos())
        self.JointState = JointState
        self.sent: list[int] = []
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)

    def wait_matched(self, timeout: float = 20.0) -> None:
        end = time.monotonic() + timeout
        while self.pub.get_subscription_count() < 1:
            assert time.monotonic() < end, "the recorder never subscribed to /joint_states"
            time.sleep(0.05)
        time.sleep(0.3)

    def _run(self) -> None:
        from arm_description.ros_common import ns_to_time

        rng = np.random.default_rng(0)
        k = 0
        t0 = time.monotonic()
        while not self.stop.is_set():
            msg = self.JointState()
            stamp = 1_000_000_000 + k * 20_000_000
            msg.header.stamp = ns_to_time(stamp)
            msg.name = [f"j{i}" for i in range(4)]
            msg.position = rng.standard_normal(WIDTH).tolist()
            self.pub.publish(msg)
            self.sent.append(stamp)
            k += 1
            delay = t0 + k / RATE - time.monotonic()
            if delay > 0:
                time.sleep(delay)

    def close(self) -> None:
        import rclpy

        self.stop.set()
        if self.thread.is_alive():
            self.thread.join(timeout=5)
        self.node.destroy_node()
        rclpy.shutdown(context=self.ctx)


def _run_recorder(method: str, tmp: Path, env: dict[str, str]) -> tuple[int | None, str, Path, Streamer]:
    recorder = exe("arm_supervisor", "recorder")
    copy = tmp / "copied"
    copy.mkdir()
    if method == "tmpfs":
        mnt = tmp / "small_disk"
        mnt.mkdir()
        pidfile = tmp / "recorder.pid"
        script = (
            'set -e; mount -t tmpfs -o size=2m armlab_full "$MNT"; set +e; '
            '"$@" & echo $! > "$PIDFILE"; wait $!; rc=$?; cp -a "$MNT/bag" "$COPY/"; exit $rc'
        )
        argv = [
            "unshare",
            "-m",
            "--propagation",
            "private",
            "bash",
            "-c",
            script,
            "bash",
            recorder,
            "--ros-args",
            "-p",
            f"output:={mnt / 'bag'}",
            "-p",
            "topics:=[/joint_states]",
        ]
        penv = {**env, "MNT": str(mnt), "PIDFILE": str(pidfile), "COPY": str(copy)}
        proc = subprocess.Popen(
            argv,
            env=penv,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            start_new_session=True,
        )
        bag = copy / "bag"
    else:
        bag = copy / "bag"
        proc = subprocess.Popen(
            [recorder, "--ros-args", "-p", f"output:={bag}", "-p", "topics:=[/joint_states]"],
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            start_new_session=True,
            preexec_fn=_fsize_limit,
        )
        pidfile = None
    streamer = Streamer()
    try:
        streamer.wait_matched()
        streamer.thread.start()
        try:
            out, _ = proc.communicate(timeout=15)  # ~3 s of stream fill the 2 MB; then it must stop
            code: int | None = proc.returncode
        except subprocess.TimeoutExpired:
            code = None  # still recording into a full disk: stop it, keep what it says
            if pidfile is not None and pidfile.is_file():
                os.kill(int(pidfile.read_text()), signal.SIGINT)
            else:
                os.killpg(proc.pid, signal.SIGINT)
            try:
                out, _ = proc.communicate(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                out, _ = proc.communicate()
    finally:
        streamer.stop.set()
    return code, out, bag, streamer


@pytest.mark.parametrize("method", ["tmpfs", "rlimit"])
def test_recorder_reports_a_full_disk_and_what_it_wrote_stays_readable(method: str, tmp_path: Path) -> None:
    """Expected: error naming the cause, non-zero exit by itself, a readable prefix after reindex."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    from arm_description.rosenv import network_env_problem

    if method == "tmpfs" and not _can_mount():
        pytest.skip("mounting a tmpfs needs root (unshare -m)")
    env = dict(os.environ)
    problem = network_env_problem(env)
    if problem is not None:
        pytest.fail(f"refusing to start a ROS process: {problem}", pytrace=False)
    env["PYTHONUNBUFFERED"] = "1"
    code, out, bag, streamer = _run_recorder(method, tmp_path, env)
    print(out[-2500:])  # shown with -s / on failure: what the recorder said
    sent = list(streamer.sent)
    streamer.close()
    assert len(sent) * WIDTH * 8 > LIMIT, "the stream did not run long enough to fill the disk"
    # 1. the part written before the disk filled is recoverable
    assert bag.is_dir(), out[-3000:]
    # the copy of a bag whose writer hit the disk limit: repair it (bag reindex), then read it
    res = subprocess.run(
        [exe("arm_supervisor", "bag"), "reindex", str(bag), "--no-backup"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert res.returncode == 0, res.stdout + res.stderr
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        got: list[Any] = [reader.deserialize(raw, c.msgtype) for c, _t, raw in reader.messages()]
    stamps = [m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec for m in got]
    assert len(stamps) >= RATE, f"only {len(stamps)} samples survived"
    first = sent.index(stamps[0])
    assert stamps == sent[first : first + len(stamps)], "the recovered samples are not a contiguous run"
    # 2. the recorder said what happened and stopped by itself
    assert "Traceback" not in out, out[-3000:]
    assert "No space left" in out or "File too large" in out or "space" in out.lower(), out[-3000:]
    assert "error:" in out, out[-3000:]
    assert code is not None, f"the recorder kept running on a full disk:\n{out[-3000:]}"
    assert code != 0, out[-3000:]
