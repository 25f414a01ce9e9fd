"""The listing rule of the front-end's verbs (:func:`arm_supervisor.rosgraph_cli.settled`), ROS-free.

``settled`` polls a snapshot; with ``need_others=False`` it never touches the node, so these run
without a graph. The 20/20 claims against real graphs are in test_ros2_verbs.py and
test_topic_cli_graph.py; the measurements behind the numbers in bench/bench_discovery.py.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import pytest

from arm_supervisor import rosgraph_cli


def _clock_snapshot(changes_until: float) -> Callable[[], int]:
    """Make a snapshot that changes every poll until ``changes_until`` (monotonic), then stays put."""
    count = [0]

    def snap() -> int:
        if time.monotonic() < changes_until:
            count[0] += 1
        return count[0]

    return snap


def test_a_young_process_waits_until_it_is_min_age_old(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(rosgraph_cli, "_joined", time.monotonic())
    t0 = time.monotonic()
    rosgraph_cli.settled(None, lambda: 1, timeout=5, need_others=False, settle=0.2, min_age=0.8)
    dt = time.monotonic() - t0
    assert 0.8 <= dt < 1.2, dt  # the graph was quiet from the start: the age decides


def test_an_old_process_still_waits_for_a_quiet_graph(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(rosgraph_cli, "_joined", time.monotonic() - 10)
    t0 = time.monotonic()
    got = rosgraph_cli.settled(
        None, _clock_snapshot(t0 + 0.5), timeout=5, need_others=False, settle=0.3, min_age=2.0
    )
    dt = time.monotonic() - t0
    assert got > 0
    # the last change at ~0.45-0.5 s, then 0.3 s of quiet; the age counts from joining, not the call
    assert 0.7 <= dt < 1.3, dt


def test_the_timeout_bounds_the_wait_and_returns_the_last_snapshot(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(rosgraph_cli, "_joined", time.monotonic())
    t0 = time.monotonic()
    snap = _clock_snapshot(t0 + 60)  # never quiet
    got = rosgraph_cli.settled(None, snap, timeout=0.6, need_others=False, settle=0.3, min_age=0.1)
    dt = time.monotonic() - t0
    assert 0.6 <= dt < 1.0, dt
    assert got >= 8  # the last snapshot seen (one per 50 ms poll), not the first
