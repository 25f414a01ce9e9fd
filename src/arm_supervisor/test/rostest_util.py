"""Helpers for the recorder/bag/topic tests that run real ROS processes."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any


class Lines:
    """Collect a child process' stdout lines in a background thread."""

    def __init__(self, proc: Any) -> None:
        self.proc = proc
        self.lines: list[str] = []
        self._t = threading.Thread(target=self._run, daemon=True)
        self._t.start()

    def _run(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.append(line.rstrip("\n"))

    def wait_for(self, text: str, timeout: float) -> bool:
        """Wait for a line containing ``text``; True once it was printed."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if any(text in x for x in self.lines):
                return True
            if self.proc.poll() is not None:
                time.sleep(0.2)
                return any(text in x for x in self.lines)
            time.sleep(0.05)
        return False

    def text(self) -> str:
        """Everything printed so far."""
        self._t.join(timeout=2.0) if self.proc.poll() is not None else None
        return "\n".join(self.lines)


class Spinner:
    """Spin an in-process node in a thread (rclpy executor)."""

    def __init__(self, node: Any, context: Any) -> None:
        from rclpy.executors import SingleThreadedExecutor

        self.ex = SingleThreadedExecutor(context=context)
        self.ex.add_node(node)
        self._stop = False
        self._t = threading.Thread(target=self._run, daemon=True)
        self._t.start()

    def _run(self) -> None:
        while not self._stop:
            try:
                self.ex.spin_once(timeout_sec=0.05)
            except Exception:  # context shut down at teardown
                return

    def stop(self) -> None:
        """Stop spinning."""
        self._stop = True
        self._t.join(timeout=2.0)


def wait_until(cond: Callable[[], bool], timeout: float, period: float = 0.05) -> bool:
    """Poll ``cond`` until it holds or ``timeout`` s passed."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(period)
    return cond()
