"""The bridge's stream buffers and per-sample controller (arm_daq_bridge.stream, .control), no ROS."""

from __future__ import annotations

import numpy as np
import pytest

from arm_daq_bridge.control import ControlConfig, Controller
from arm_daq_bridge.servo import DEFAULT_KI, DEFAULT_KP, PIServo, ServoError, ServoGains
from arm_daq_bridge.stream import StreamBuffer

T = 40_000_000
H = T // 2
V = (0.1, 0.2, 0.3, 0.4)


def win(k: int) -> tuple[int, int]:
    return k * T - H, k * T + H


# ---------------------------------------------------------------------- StreamBuffer


def test_a_sample_is_taken_at_its_own_sample_only() -> None:
    b = StreamBuffer("reference")
    for k in (5, 6, 7):
        assert b.put(k * T, (float(k),) * 4, earliest_ns=0, floor_ns=0) == ""
    assert b.take(*win(4)) is None  # nothing stamped for sample 4: nothing taken, nothing lost
    assert len(b) == 3
    assert b.take(*win(5)) == (5 * T, (5.0,) * 4)
    assert b.take(*win(7)) == (7 * T, (7.0,) * 4)  # sample 6 was never taken: it is late, dropped
    assert b.counts.late == 1 and b.counts.taken == 2 and len(b) == 0


@pytest.mark.parametrize(("stamp", "earliest", "floor", "why"), [
    (10 * T, 0, 11 * T, "stale"),       # before the floor (a state change after it was sent)
    (10 * T, 11 * T, 0, "late"),        # its window has passed
])
def test_refusals_are_named_and_counted(stamp: int, earliest: int, floor: int, why: str) -> None:
    b = StreamBuffer("command")
    assert b.put(stamp, V, earliest, floor) == why
    assert getattr(b.counts, why) == 1 and len(b) == 0


def test_a_sample_at_or_before_the_last_taken_is_stale() -> None:
    b = StreamBuffer("command")
    b.put(3 * T, V, 0, 0)
    assert b.take(*win(3)) is not None
    assert b.put(3 * T, V, 0, 0) == "stale"  # the same stamp again (a replay): never applied twice
    assert b.put(2 * T, V, 0, 0) == "stale"


def test_the_newest_word_for_a_stamp_wins_and_capacity_is_bounded() -> None:
    b = StreamBuffer("reference", capacity=3)
    b.put(T, (1.0,) * 4, 0, 0)
    b.put(T, (2.0,) * 4, 0, 0)
    assert len(b) == 1 and b.take(*win(1)) == (T, (2.0,) * 4)
    for k in range(2, 5):
        assert b.put(k * T, V, 0, 0) == ""
    assert b.put(5 * T, V, 0, 0) == "full" and b.counts.full == 1
    assert b.put(4 * T, V, 0, 0) == ""  # replacing a buffered stamp is not growth
    assert b.clear() == 3 and len(b) == 0


def test_has_and_earliest() -> None:
    b = StreamBuffer("fem")
    assert not b.has(*win(1)) and b.earliest() is None
    b.put(3 * T, V, 0, 0)
    assert b.has(*win(3)) and not b.has(*win(2)) and b.earliest() == 3 * T


# ---------------------------------------------------------------------- Controller


def test_needs_follow_the_choice() -> None:
    assert ControlConfig().needs == ("reference",)
    assert ControlConfig(feedforward="fem").needs == ("reference", "fem")
    assert ControlConfig(control="open_loop", feedforward="dbm").needs == ("dbm",)
    assert ControlConfig(control="direct", feedforward="fem").needs == ("command",)
    with pytest.raises(ServoError, match="open_loop applies the feedforward alone"):
        ControlConfig(control="open_loop")
    with pytest.raises(ServoError, match="control: must be one of"):
        ControlConfig(control="torque")
    with pytest.raises(ServoError, match="feedforward: must be one of"):
        ControlConfig(feedforward="both")


def _put(c: Controller, stream: str, k: int, values: tuple[float, ...]) -> None:
    assert c.streams[stream].put(k * T, values, 0, 0) == ""


def test_servo_output_is_the_pi_of_the_buffered_reference_plus_the_feedforward() -> None:
    c = Controller(ControlConfig(feedforward="fem"), 0.04)
    ref = PIServo(ServoGains(DEFAULT_KP, DEFAULT_KI), 0.04)  # the same servo, run by hand
    theta = np.array([0.0, 0.1, -0.2, 0.05])
    for k in range(1, 6):
        r = (0.01 * k, 0.1, -0.2 + 0.01 * k, 0.05)
        ff = (5.0, -3.0, 2.0 * k, 0.0)
        _put(c, "reference", k, r)
        _put(c, "fem", k, ff)
        step = c.step(*win(k), theta)
        assert step.fresh and not step.missing and step.reference == r
        np.testing.assert_allclose(step.u, ref.step(r, theta, ff), rtol=0, atol=1e-12)


def test_a_missing_sample_holds_the_last_values_and_says_which_stream() -> None:
    c = Controller(ControlConfig(feedforward="dbm"), 0.04)
    theta = np.zeros(4)
    _put(c, "reference", 1, V)
    _put(c, "dbm", 1, (10.0, 0.0, 0.0, 0.0))
    first = c.step(*win(1), theta)
    _put(c, "reference", 2, V)  # the DBM sample of 2 never comes
    held = c.step(*win(2), theta)
    assert first.fresh and not held.fresh and held.missing == ("dbm",)
    assert held.reference == V and c.missed_samples == 1
    assert held.u[0] > first.u[0] - 1e-9  # the same reference and feedforward, the integral grew


def test_before_the_streams_begin_the_output_is_neutral_and_waiting() -> None:
    c = Controller(ControlConfig(control="open_loop", feedforward="fem"), 0.04)
    _put(c, "fem", 5, (30.0, 0.0, 0.0, 0.0))
    assert c.begins_later(win(3)[1]) and not c.ready(*win(3))
    step = c.step(*win(3), np.zeros(4))
    assert step.waiting and not step.fresh and not np.any(step.u)
    assert c.ready(*win(5))
    step = c.step(*win(5), np.zeros(4))
    assert step.fresh and step.u[0] == 30.0  # open loop: the feedforward alone, no feedback


def test_direct_input_applies_the_command_and_reset_forgets_everything() -> None:
    c = Controller(ControlConfig(control="direct"), 0.04)
    _put(c, "command", 1, (-7.0, 1.0, 2.0, 3.0))
    _put(c, "command", 2, (1.0, 1.0, 1.0, 1.0))
    assert c.step(*win(1), np.zeros(4)).u.tolist() == [-7.0, 1.0, 2.0, 3.0]
    assert c.started and c.reset() == 1  # the sample of 2 is dropped: it was sent before the change
    assert not c.started and c.step(*win(2), np.zeros(4)).waiting


def test_samples_of_streams_not_in_use_are_not_used() -> None:
    c = Controller(ControlConfig(), 0.04)
    assert c.uses("reference") and not c.uses("fem") and not c.uses("command")
    c.configure(ControlConfig(control="direct"))
    assert c.uses("command") and not c.uses("reference")
