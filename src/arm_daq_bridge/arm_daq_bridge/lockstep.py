"""When the lockstep sample loop waits, and for what (docs/DESIGN.md section 7); never imports rclpy.

In lockstep the simulated plant is stepped as soon as the values of the sample are in, not at wall
pace. Two waits, both woken by :meth:`LockstepWaits.wake` (the stream callbacks and the services
call it under the node's lock) and both ended by a state change or a shutdown:

* :meth:`LockstepWaits.first_values`: active, and no stream has begun. Clients stream from the
  newest sample they saw as soon as the activation is answered (``move``, ``identify``), so the
  first values are on their way: the sample the stream begins with is stepped with them, whatever
  the machine's load (a neutral sample stepped at wall pace meanwhile could have been it). Bounded
  by ``start_timeout`` s of wall clock; then the sample is written with the watchdog.
* :meth:`LockstepWaits.sample_values`: the stream has begun and this sample's values are missing.
  Bounded by ``lockstep_timeout`` s; then the watchdog (neutral).
"""

from __future__ import annotations

import threading
import time
from typing import Any

from .safety import State


class LockstepWaits:
    """The lockstep loop's waits for stream values, over the node's lock and its bridge."""

    def __init__(self, lock: Any, bridge: Any, stopping: threading.Event) -> None:
        """``lock`` guards ``bridge``; ``stopping`` is set at shutdown."""
        self.lock = lock
        self.bridge = bridge
        self.stopping = stopping
        self.event = threading.Event()
        self.waiting = False  # the loop waits in one of the two: wake() sets the event

    def wake(self, force: bool = False) -> None:
        """Wake a waiting loop once the values it waits for are in (or the state changed); under the lock.

        ``force``: wake it whatever (a service call changed the state, or a shutdown).
        """
        if force or (self.waiting and (self.bridge.ready() or self.bridge.state != State.ACTIVE)):
            self.event.set()

    def first_values(self, timeout: float) -> bool:
        """Active, no stream begun, nothing buffered: wait; True if nothing came within ``timeout`` s.

        Returns False at once when there is nothing to wait for (inactive, stream begun, values in,
        shutting down).
        """
        end = time.monotonic() + timeout
        while True:
            with self.lock:
                if (self.bridge.state != State.ACTIVE or self.bridge.controller.started
                        or self.bridge.ready() or self.stopping.is_set()):
                    self.waiting = False
                    return False
                left = end - time.monotonic()
                if left <= 0:
                    self.waiting = False
                    return True
                self.waiting = True
                self.event.clear()
            self.event.wait(min(left, 0.1))

    def sample_values(self, timeout: float) -> bool:
        """Wait for this sample's values (the stream has begun); True if none came in ``timeout`` s."""
        end = time.monotonic() + timeout
        try:
            while True:
                left = end - time.monotonic()
                with self.lock:
                    ready = self.bridge.ready() or self.bridge.state != State.ACTIVE
                    if ready or left <= 0 or self.stopping.is_set():
                        return not ready
                    self.waiting = True
                    self.event.clear()
                self.event.wait(left)
        finally:
            self.waiting = False
