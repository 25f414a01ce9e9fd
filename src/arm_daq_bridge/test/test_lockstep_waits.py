"""The lockstep loop's waits (arm_daq_bridge.lockstep) over a real Bridge (the Table 2 simulated plant).

The waits end when the values they wait for are submitted (from another thread, as the node's
stream callbacks do, under the lock, with ``wake``), on a state change, on shutdown, or after
their timeout; and return at once when there is nothing to wait for.
"""
from __future__ import annotations

import threading
import time

from arm_daq_bridge.bridge import Bridge
from arm_daq_bridge.factory import Settings, make_bridge
from arm_daq_bridge.lockstep import LockstepWaits
from arm_description.interfaces import JOINT_NAMES

T = 40_000_000  # ns, 25 Hz


def _active(k: int = 3) -> tuple[Bridge, LockstepWaits, threading.RLock]:
    b = make_bridge(Settings(timing="lockstep", control="direct"))
    b.open()
    for i in range(k):
        b.sense(i * T)
        b.actuate()
    assert b.activate()[0]
    b.sense(k * T)  # the loop is at sample k, after activation
    lock = threading.RLock()
    return b, LockstepWaits(lock, b, threading.Event()), lock


def _later(delay: float, fn: object) -> threading.Thread:
    def run() -> None:
        time.sleep(delay)
        fn()  # type: ignore[operator]
    th = threading.Thread(target=run, daemon=True)
    th.start()
    return th


def test_first_values_returns_at_once_when_inactive_or_values_are_in() -> None:
    b = make_bridge(Settings(timing="lockstep", control="direct"))
    b.open()
    b.sense(0)
    waits = LockstepWaits(threading.RLock(), b, threading.Event())
    t0 = time.monotonic()
    assert waits.first_values(5.0) is False  # inactive: nothing to wait for
    b2, waits2, _ = _active()
    assert b2.submit(JOINT_NAMES, [1.0, 0, 0, 0], 3 * T)
    assert waits2.first_values(5.0) is False  # this sample's values are in
    assert time.monotonic() - t0 < 1.0
    assert not waits.waiting and not waits2.waiting


def test_first_values_waits_for_a_late_first_command_and_is_woken_by_it() -> None:
    b, waits, lock = _active()

    def stream() -> None:
        with lock:
            assert b.submit(JOINT_NAMES, [0.0] * 4, 3 * T)
            waits.wake()

    _later(0.3, stream)
    t0 = time.monotonic()
    assert waits.first_values(5.0) is False
    took = time.monotonic() - t0
    assert 0.25 <= took < 2.0, took  # it waited for the command, and not until the timeout
    assert b.ready()


def test_first_values_times_out_and_a_state_change_ends_it() -> None:
    b, waits, lock = _active()
    t0 = time.monotonic()
    assert waits.first_values(0.3) is True  # nothing came: the caller writes the watchdog
    assert 0.28 <= time.monotonic() - t0 < 2.0

    def deactivate() -> None:
        with lock:
            b.deactivate()
            waits.wake(force=True)

    _later(0.2, deactivate)
    t0 = time.monotonic()
    assert waits.first_values(5.0) is False
    assert time.monotonic() - t0 < 2.0


def test_a_later_first_stamp_is_a_stream_that_begins_later() -> None:
    b, waits, _ = _active()
    assert b.submit(JOINT_NAMES, [5.0, 0, 0, 0], 5 * T)  # the client's stream begins two samples on
    assert waits.first_values(5.0) is False  # the samples before are stepped neutral, at once


def test_sample_values_waits_then_times_out_or_is_woken() -> None:
    b, waits, lock = _active()
    assert b.submit(JOINT_NAMES, [1.0, 0, 0, 0], 3 * T)
    b.actuate()  # sample 3 applied: the stream has begun
    b.sense(4 * T)
    assert b.controller.started and not b.ready()
    t0 = time.monotonic()
    assert waits.sample_values(0.3) is True  # timed out: watchdog
    assert 0.28 <= time.monotonic() - t0 < 2.0

    def stream() -> None:
        with lock:
            assert b.submit(JOINT_NAMES, [2.0, 0, 0, 0], 4 * T)
            waits.wake()

    _later(0.2, stream)
    t0 = time.monotonic()
    assert waits.sample_values(5.0) is False
    assert 0.15 <= time.monotonic() - t0 < 2.0
    assert not waits.waiting
