"""``ros_common.run_node``: the one main() shape of every node, run for real in a child process.

A tiny node script built on ``run_node`` is started under the network rule; the checks are the
exit status and what it printed for help, a bad ROS argument, a bad parameter, an error type
mapped to a status or to a handler that reports it itself, and SIGINT/SIGTERM (the finish hook
runs with the context still valid, so a message published there reaches a subscriber, and the
status is what finish or spin said).
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path
from typing import Any

import pytest

NODE = textwrap.dedent('''
    import sys
    import rclpy
    from rclpy.node import Node
    from std_msgs.msg import String
    from arm_description.ros_common import run_node

    mode = sys.argv[1]

    class Demo(Node):
        def __init__(self):
            super().__init__("demo")
            self.value = self.declare_parameter("value", 1.0).value
            if mode == "boom":
                raise LookupError("no such device")
            if mode == "handled":
                raise KeyError("the handler reports this itself")
            self.pub = self.create_publisher(String, "run_node_demo", 10)
            self.timer = self.create_timer(0.05, self.tick)
            self.ticks = 0

        def tick(self):
            self.ticks += 1
            if self.ticks == 2:
                print("spinning", flush=True)
            if mode == "self-stop" and self.ticks == 4:
                self.stop.set("done")

    def make(stop):
        node = Demo()
        node.stop = stop
        return node

    def finish(node, executor, stop, status):
        node.pub.publish(String(data=f"bye {stop.reason} {status}"))
        print(f"finish reason={stop.reason} status={status} ok={rclpy.ok()}", flush=True)
        node.get_logger().info("finished")
        return 7 if mode == "self-stop" else None

    def handled(exc):
        print(f"handled {type(exc).__name__}: {exc}", flush=True)
        return 6

    sys.exit(run_node("demo", sys.argv, make, help=lambda: print("usage: demo") or 0,
                      finish=finish, errors={KeyError: handled, LookupError: 5}))
''')


@pytest.fixture
def demo(tmp_path: Path, ros_process: Any) -> Any:
    script = tmp_path / "demo_node.py"
    script.write_text(NODE)

    # the source tree's arm_description first (the module under test), the workspace after it
    src = str(Path(__file__).resolve().parents[1])
    path = os.pathsep.join(p for p in (src, os.environ.get("PYTHONPATH", "")) if p)

    def start(*args: str) -> subprocess.Popen[str]:
        return ros_process([sys.executable, str(script), *args], env={"PYTHONPATH": path})
    return start


def _wait_line(proc: subprocess.Popen[str], text: str, timeout: float = 20.0) -> list[str]:
    lines: list[str] = []
    end = time.monotonic() + timeout
    assert proc.stdout is not None
    while time.monotonic() < end:
        line = proc.stdout.readline()
        if not line:
            break
        lines.append(line)
        if text in line:
            return lines
    pytest.fail(f"no {text!r} in {lines}")


def test_help_prints_and_starts_nothing(demo: Any) -> None:
    proc = demo("run", "--help")
    out, _ = proc.communicate(timeout=30)
    assert proc.returncode == 0
    assert out.strip() == "usage: demo"


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_stops_cleanly_with_context_valid(demo: Any, rclpy_context: Any, sig: signal.Signals) -> None:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import String

    node = rclpy.create_node("listener", context=rclpy_context)
    got: list[str] = []
    node.create_subscription(String, "run_node_demo", lambda m: got.append(m.data), 10)
    ex = SingleThreadedExecutor(context=rclpy_context)
    ex.add_node(node)
    proc = demo("run")
    try:
        _wait_line(proc, "spinning")
        end = time.monotonic() + 10
        while time.monotonic() < end and node.count_publishers("run_node_demo") == 0:
            ex.spin_once(timeout_sec=0.05)
        time.sleep(0.5)  # let the pair match both ways
        proc.send_signal(sig)
        out, _ = proc.communicate(timeout=20)
        end = time.monotonic() + 3
        while time.monotonic() < end and not got:
            ex.spin_once(timeout_sec=0.05)
    finally:
        ex.shutdown(timeout_sec=0)
        node.destroy_node()
    assert proc.returncode == 0, out
    assert f"finish reason={sig.name} status=0 ok=True" in out
    assert "finished" in out  # logged through rclpy after the signal: the context was still valid
    assert "Traceback" not in out
    assert got == [f"bye {sig.name} 0"]


def test_node_can_end_its_own_spin_and_finish_sets_the_status(demo: Any) -> None:
    proc = demo("self-stop")
    out, _ = proc.communicate(timeout=30)
    assert proc.returncode == 7, out
    assert "finish reason=done status=0" in out


def test_bad_parameter_exits_2_with_its_name(demo: Any) -> None:
    proc = demo("run", "--ros-args", "-p", "value:=abc")
    out, _ = proc.communicate(timeout=30)
    assert proc.returncode == 2, out
    assert "value" in out and "Traceback" not in out
    assert "finish" not in out


def test_bad_ros_arguments_exit_2(demo: Any) -> None:
    proc = demo("run", "--ros-args", "-p")
    out, _ = proc.communicate(timeout=30)
    assert proc.returncode == 2, out
    assert "bad ROS arguments" in out and "Traceback" not in out


def test_mapped_error_type_gives_its_status(demo: Any) -> None:
    proc = demo("boom")
    out, _ = proc.communicate(timeout=30)
    assert proc.returncode == 5, out
    assert "error: demo: no such device" in out and "Traceback" not in out


def test_error_type_mapped_to_a_handler_reports_and_exits_with_its_status(demo: Any) -> None:
    """A handler reports the error itself and returns the status; run_node prints nothing then.

    The handler of the first key the exception is an instance of runs (KeyError before LookupError).
    """
    proc = demo("handled")
    out, _ = proc.communicate(timeout=30)
    assert proc.returncode == 6, out
    assert "handled KeyError: 'the handler reports this itself'" in out
    assert "error: demo:" not in out and "Traceback" not in out
