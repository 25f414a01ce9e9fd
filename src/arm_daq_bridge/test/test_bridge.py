"""Every state change and safety path of the ROS-free bridge cycle, on the physics simulation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from arm_daq_bridge.backend import BackendIOError
from arm_daq_bridge.bridge import Bridge
from arm_daq_bridge.factory import Settings, make_bridge
from arm_daq_bridge.safety import SafetyConfig, State, limit_clamp

NAMES = ["slew", "shoulder", "elbow", "wrist"]
T = 40_000_000


def make(**kw: object) -> Bridge:
    s = Settings(**kw)  # type: ignore[arg-type]
    b = make_bridge(s)
    b.open()
    return b


def run(b: Bridge, k: int, u: list[float] | None) -> None:
    """Sample k with the command u stamped t_k (None: no command)."""
    b.sense(k * T)
    if u is not None:
        b.submit(NAMES, u, k * T)
    b.actuate()


def test_inactive_never_moves_and_active_moves() -> None:
    b = make()
    start = b.backend.theta().copy()  # type: ignore[attr-defined]
    for k in range(10):
        run(b, k, [50, 50, 50, 50])
    assert b.state == State.INACTIVE
    assert np.allclose(b.backend.theta(), start, atol=1e-4)  # type: ignore[attr-defined]
    assert b.activate()[0] and b.state == State.ACTIVE
    for k in range(10, 20):
        run(b, k, [50, 0, 0, 0])
    assert b.backend.theta()[0] - start[0] > math.radians(5)  # type: ignore[attr-defined]
    s = b.sense(20 * T)
    assert s is not None and s.effort[0] == 50.0  # effort = u applied in the previous interval


def test_watchdog_after_two_missed_samples_and_resume() -> None:
    b = make()
    b.activate()
    run(b, 0, [20, 0, 0, 0])
    run(b, 1, None)  # one miss: the last command is held
    assert b.state == State.ACTIVE and b.applied[0] == 20
    run(b, 2, None)  # second miss: neutral, watchdog
    assert b.state == State.WATCHDOG and not np.any(b.applied)
    run(b, 3, None)
    assert b.state == State.WATCHDOG and not np.any(b.applied)
    run(b, 4, [10, 0, 0, 0])  # a fresh command resumes
    assert b.state == State.ACTIVE and b.applied[0] == 10


def test_lockstep_timeout_is_immediate_watchdog() -> None:
    b = make()
    b.activate()
    run(b, 0, [20, 0, 0, 0])
    b.sense(T)
    b.actuate(timeout=True)
    assert b.state == State.WATCHDOG and not np.any(b.applied)


@pytest.mark.parametrize("names,u", [
    (NAMES, [math.nan, 0, 0, 0]),
    (NAMES, [0, math.inf, 0, 0]),
    (NAMES, [0, 0, 100.5, 0]),
    (["slew", "shoulder", "elbow", "hand"], [0, 0, 0, 0]),
    (NAMES, [0, 0, 0]),
    (["slew", "slew", "elbow", "wrist"], [0, 0, 0, 0]),
])
def test_bad_command_latches_estop_in_any_state(names: list[str], u: list[float]) -> None:
    for active in (False, True):
        b = make()
        if active:
            b.activate()
        run(b, 0, [30, 0, 0, 0])
        b.sense(T)
        assert not b.submit(names, u, T)
        b.actuate()
        assert b.state == State.ESTOP and "bad command" in b.safety.reason
        assert not np.any(b.applied)


def test_estop_latched_reset_needs_zero_command_then_inactive() -> None:
    b = make()
    b.activate()
    run(b, 0, [30, 0, 0, 0])
    assert b.estop()[0] and b.state == State.ESTOP and not np.any(b.applied)
    assert not b.activate()[0]  # latched
    assert not b.deactivate()[0] and b.state == State.ESTOP
    run(b, 1, [30, 0, 0, 0])
    assert not np.any(b.applied)  # e-stop never moves
    ok, msg = b.reset()
    assert not ok and "not zero" in msg
    run(b, 2, [0, 0, 0, 0])
    ok, msg = b.reset()
    assert ok and b.state == State.INACTIVE
    assert not b.reset()[0]  # nothing to reset
    assert b.activate()[0] and b.state == State.ACTIVE
    assert b.deactivate()[0] and b.state == State.INACTIVE


def test_reset_without_any_command_since_latch() -> None:
    b = make()
    b.estop()
    assert b.reset()[0]


class FaultyPots:
    """Wraps the real sim backend and injects hardware faults (open wiper, I/O errors)."""

    def __init__(self, inner: object) -> None:
        self.inner = inner
        self.open_wiper: int | None = None
        self.fail_read = False
        self.fail_write = False

    def __getattr__(self, name: str) -> object:
        return getattr(self.inner, name)

    def read(self) -> np.ndarray:
        if self.fail_read:
            raise BackendIOError("AIN read timed out")
        v = self.inner.read()  # type: ignore[attr-defined]
        if self.open_wiper is not None:
            v[self.open_wiper] = 5.0  # an open wiper floats to the rail
        return v

    def write(self, u: object) -> None:
        if self.fail_write:
            raise BackendIOError("DAC write failed")
        self.inner.write(u)  # type: ignore[attr-defined]


@pytest.mark.parametrize("fault", ["open_wiper", "fail_read", "fail_write"])
def test_hardware_faults_latch_estop(fault: str) -> None:
    b = make()
    wrapped = FaultyPots(b.backend)
    b.backend = wrapped  # type: ignore[assignment]
    b.activate()
    run(b, 0, [30, 0, 0, 0])
    if fault == "open_wiper":
        wrapped.open_wiper = 2
    else:
        setattr(wrapped, fault, True)
    s = b.sense(T)
    b.submit(NAMES, [30, 0, 0, 0], T)
    b.actuate()
    assert b.state == State.ESTOP
    if fault == "open_wiper":
        assert "elbow pot at a rail" in b.safety.reason
        assert s is not None and np.all(np.isfinite(s.position))
        b.submit(NAMES, [0, 0, 0, 0], T)
        assert not b.reset()[0]  # the fault is still there
        wrapped.open_wiper = None
        b.sense(2 * T)
        b.submit(NAMES, [0, 0, 0, 0], 2 * T)
        assert b.reset()[0]
    elif fault == "fail_read":
        assert s is None and "I/O error on read" in b.safety.reason
    else:
        assert "I/O error on write" in b.safety.reason


def test_repeated_overruns_latch_only_when_active() -> None:
    b = make(overrun_limit=3)
    for k in range(5):
        b.sense(k * T)
        b.actuate(overrun=True)
    assert b.state == State.INACTIVE
    b.activate()
    for k in range(5, 7):
        b.sense(k * T)
        b.submit(NAMES, [0, 0, 0, 0], k * T)
        b.actuate(overrun=True)
    assert b.state == State.ACTIVE
    b.sense(6 * T)
    b.actuate(overrun=False)  # an on-time sample resets the count
    for k in range(7, 9):
        b.sense(k * T)
        b.submit(NAMES, [0, 0, 0, 0], k * T)
        b.actuate(overrun=True)
    assert b.state == State.ACTIVE
    b.sense(9 * T)
    b.actuate(overrun=True)
    assert b.state == State.ESTOP and "overruns" in b.safety.reason


def test_overruns_in_watchdog_are_counted_not_latched_and_latch_once_driving() -> None:
    """Watchdog: the outputs are neutral, late samples hold nothing else; active again: they latch."""
    b = make(overrun_limit=3)
    b.activate()
    k = 0
    while b.state != State.WATCHDOG:  # no command: the start timeout trips the watchdog
        b.sense(k * T)
        b.actuate()
        k += 1
    for _ in range(6):  # a stall, then the loop catching up: six late samples in a row
        b.sense(k * T)
        u = b.actuate(overrun=True)
        assert b.state == State.WATCHDOG and not u.any()
        k += 1
    assert b.safety.overruns == 0  # none counts towards the latch
    for _ in range(4):  # a fresh command re-arms it (the first sample); 3 late ones while driving latch
        b.sense(k * T)
        b.submit(NAMES, [10, 0, 0, 0], k * T)
        b.actuate(overrun=True)
        k += 1
    assert b.state == State.ESTOP and "3 consecutive overruns" in b.safety.reason


def test_stale_commands_are_ignored_and_future_ones_wait_for_their_sample() -> None:
    b = make()
    b.activate()
    run(b, 5, [10, 0, 0, 0])
    b.sense(6 * T)
    assert not b.submit(NAMES, [20, 0, 0, 0], 5 * T)  # already applied stamp
    assert b.submit(NAMES, [30, 0, 0, 0], 7 * T)  # streamed ahead: buffered
    assert b.counters.ignored_commands == 1
    b.actuate()  # sample 6 has no command: the last one (10) is held, one miss
    assert b.applied[0] == 10 and b.counters.watchdog_misses == 1
    b.sense(7 * T)
    b.actuate()
    assert b.applied[0] == 30 and b.state == State.ACTIVE


def test_soft_limit_full_speed_slew_stops_inside_the_limit() -> None:
    """Full slew speed towards the upper limit: the stopping-distance margin prevents overrun."""
    b = make(initial_positions=(120.0, 90.0, 0.0, 0.0), pot_noise_volts=0.0)
    b.activate()
    upper = b.upper[0]
    peak = -math.inf
    for k in range(60):
        run(b, k, [100, 0, 0, 0])
        peak = max(peak, float(b.backend.theta()[0]))  # type: ignore[attr-defined]
    assert peak <= upper
    assert b.counters.limit_clamps > 0
    # motion away from the limit is still allowed (one-sided)
    th = float(b.backend.theta()[0])  # type: ignore[attr-defined]
    for k in range(60, 70):
        run(b, k, [-50, 0, 0, 0])
    assert float(b.backend.theta()[0]) < th - math.radians(5)  # type: ignore[attr-defined]


def test_fixed_margin_without_stopping_distance_overruns() -> None:
    """The same run with stop_time 0 (a fixed margin only) does overrun: the margin matters."""
    b = make(initial_positions=(120.0, 90.0, 0.0, 0.0), pot_noise_volts=0.0, stop_time=(0.0,) * 4,
             driver_tau=(0.3, 0.0, 0.0, 0.05))
    b.activate()
    peak = -math.inf
    for k in range(60):
        run(b, k, [100, 0, 0, 0])
        peak = max(peak, float(b.backend.theta()[0]))  # type: ignore[attr-defined]
    assert peak > b.upper[0]


def test_limit_clamp_couples_absolute_motor_angles() -> None:
    """theta3 = q3 - q2: near theta3's upper limit u3 <= 0 and u2 >= 0."""
    lower = np.radians([-170, -30, -150, -120])
    upper = np.radians([170, 150, 150, 120])
    theta = np.radians([0, 60, 149, 0])
    u, hits = limit_clamp(np.array([10.0, -50, 50, 50]), theta, np.zeros(4), lower, upper, SafetyConfig())
    assert hits == ["elbow:upper"]
    assert u.tolist() == [10.0, 0.0, 0.0, 50.0]
    u, _ = limit_clamp(np.array([10.0, 50, -50, 50]), theta, np.zeros(4), lower, upper, SafetyConfig())
    assert u.tolist() == [10.0, 50.0, -50.0, 50.0]


# ---------------------------------------------------------------------- old and replayed commands

def test_replayed_old_commands_never_apply_to_a_freshly_activated_bridge() -> None:
    """Commands stamped long before the current sample (a replayed bag): ignored, counted, u = 0."""
    b = make()
    start = b.backend.theta().copy()  # type: ignore[attr-defined]
    k0 = 1000  # the bridge has been running 40 s; the bag's commands are stamped 1 s + j T
    for k in range(k0, k0 + 3):
        run(b, k, None)
    assert b.activate()[0]
    for j in range(64):
        k = k0 + 3 + j
        b.sense(k * T)
        assert not b.submit(NAMES, [21.4, 21.4, 0, 0], 25 * T + j * T)  # recorded at 1 s + j T
        b.actuate()
        assert not np.any(b.applied), f"an old command was applied at sample {k}"
    assert b.counters.stale_commands == 64 and b.counters.ignored_commands == 64
    assert b.counters.commands == 0 and b.state == State.WATCHDOG
    assert np.allclose(b.backend.theta(), start, atol=1e-3)  # type: ignore[attr-defined]


@pytest.mark.parametrize("max_age,accepted", [(None, [0]), (0.0, [0]), (0.04, [0, 1]), (0.12, [0, 1, 2, 3])])
def test_command_max_age_is_the_window(max_age: float | None, accepted: list[int]) -> None:
    """A command stamped ``lag`` samples before t_k applies iff lag T <= command_max_age (default T/2)."""
    for lag in range(5):
        b = make(command_max_age=max_age)
        b.sense(0)
        b.activate()
        k = 10
        b.sense(k * T)
        ok = b.submit(NAMES, [10, 0, 0, 0], (k - lag) * T)
        b.actuate()
        assert ok == (lag in accepted), (max_age, lag)
        assert (b.applied[0] == 10) == (lag in accepted)
        assert b.counters.ignored_commands == (0 if lag in accepted else 1)


def test_activation_moves_the_floor_to_the_current_sample() -> None:
    """With a wide window (0.5 s) a command stamped before the activation sample is still refused."""
    b = make(command_max_age=0.5)
    for k in range(10):
        run(b, k, [10, 0, 0, 0])  # inactive: nothing applied, nothing remembered
    b.sense(10 * T)
    assert b.activate()[0]
    for old in (7, 8, 9):
        assert not b.submit(NAMES, [30, 0, 0, 0], old * T)
    b.actuate()
    assert not np.any(b.applied)
    b.sense(11 * T)
    assert b.submit(NAMES, [30, 0, 0, 0], 10 * T)  # stamped at the activation sample: fresh
    b.actuate()
    assert b.applied[0] == 30
    assert b.counters.stale_commands == 3


def test_lockstep_command_of_the_activation_sample_still_applies() -> None:
    """Activated between sense(t_k) and the command stamped t_k (the lockstep handshake): applied."""
    b = make(timing="lockstep")
    b.sense(5 * T)
    assert b.activate()[0]
    assert not b.ready()  # lockstep: the bridge would wait for this sample's command
    assert b.submit(NAMES, [15, 0, 0, 0], 5 * T) and b.ready()
    b.actuate()
    assert b.applied[0] == 15 and b.state == State.ACTIVE


def _tripped(max_age: float | None) -> Bridge:
    """Commands applied up to sample 104, none at 105 and 106: the watchdog trips at 106."""
    b = make(command_max_age=max_age)
    b.sense(100 * T)
    b.activate()
    for k in range(100, 105):
        run(b, k, [20, 0, 0, 0])
    run(b, 105, None)
    run(b, 106, None)
    assert b.state == State.WATCHDOG
    return b


@pytest.mark.parametrize("max_age", [None, 0.5])
def test_a_command_delayed_past_a_watchdog_trip_does_not_rearm(max_age: float | None) -> None:
    """The command of sample 105 arrives 400 ms late (at sample 115): it neither re-arms nor moves.

    Newer than the last applied one (104), so only its age (default window) or, with the window
    widened to 0.5 s, the floor moved at the trip (106) keeps it out.
    """
    b = _tripped(max_age)
    for k in range(107, 115):
        run(b, k, None)
    b.sense(115 * T)
    assert not b.submit(NAMES, [20, 0, 0, 0], 105 * T)  # 10 T = 400 ms old
    b.actuate()
    assert b.state == State.WATCHDOG and not np.any(b.applied)
    assert b.counters.stale_commands == 1
    run(b, 116, [5, 0, 0, 0])  # a fresh one re-arms (the watchdog is not a latch)
    assert b.state == State.ACTIVE and b.applied[0] == 5


@pytest.mark.parametrize("how", ["estop-reset", "deactivate"])
def test_reset_and_deactivation_move_the_floor(how: str) -> None:
    b = make(command_max_age=0.5)
    b.activate()
    for k in range(5):
        run(b, k, [20, 0, 0, 0])
    b.sense(5 * T)
    if how == "estop-reset":
        b.estop()
        b.submit(NAMES, [0, 0, 0, 0], 5 * T)
        assert b.reset()[0]
    else:
        assert b.deactivate()[0]
    b.actuate()
    b.sense(6 * T)
    assert b.activate()[0]
    assert not b.submit(NAMES, [20, 0, 0, 0], 4 * T)  # from before the reset / deactivation
    b.actuate()
    assert not np.any(b.applied)


def test_a_pending_command_that_aged_out_before_actuate_is_dropped() -> None:
    """Submitted in its window, but the next sample came first: at actuate it is too old."""
    b = make(command_max_age=0.0)
    b.activate()
    b.sense(3 * T)
    assert b.submit(NAMES, [20, 0, 0, 0], 3 * T)
    b.sense(4 * T)  # the loop moved on before actuating (a late sample)
    b.actuate()
    assert not np.any(b.applied) and b.counters.late_samples == 1


def test_command_max_age_must_be_finite_and_bounded() -> None:
    from arm_daq_bridge.backend import BackendConfigError

    for bad in (math.nan, math.inf, -0.01, 0.6):
        with pytest.raises(BackendConfigError, match=r"command_max_age: .*\[0, 0.5\] s"):
            make_bridge(Settings(command_max_age=bad))


# ---------------------------------------------------------------------- e-stop reason, neutral outputs

def test_estop_reason_keeps_the_first_and_counts_the_rest() -> None:
    """5058 distinct bad commands: the reason stays the first one plus a count (not 326 KB)."""
    b = make()
    b.activate()
    run(b, 0, [10, 0, 0, 0])
    for i in range(5058):
        b.sense((i + 1) * T)
        b.submit(NAMES, [0, 0, 100.0 + (i + 1) * 1e-3, 0], (i + 1) * T)
        b.actuate()
    reason = b.safety.reason
    assert reason.startswith("bad command: command outside [-100, 100]: [0.0, 0.0, 100.001, 0.0]")
    assert reason.endswith("(+5057 more)") and len(reason) < 200, reason
    assert b.counters.bad_commands == 5058


def test_estop_reason_same_fault_again_is_not_counted_and_long_reasons_are_cut() -> None:
    from arm_daq_bridge.safety import REASON_MAX, Safety

    s = Safety()
    s.estop("elbow pot at a rail (5.000 V)")
    for _ in range(100):
        s.estop("elbow pot at a rail (5.000 V)")  # every sample while the wiper is open
    assert s.reason == "elbow pot at a rail (5.000 V)"
    s.estop("I/O error on write: x")
    assert s.reason == "elbow pot at a rail (5.000 V) (+1 more)"
    assert s.reset(None)[0] and s.reason == "reset requested"
    s.estop("bad command: " + "x" * 100_000)
    assert len(s.reason) == REASON_MAX and s.reason.endswith("...")


@pytest.mark.parametrize("plant", ["physics", "table2"])
def test_neutral_clears_the_last_output_the_node_reports(plant: str) -> None:
    """After deactivate/close the simulated outputs are zero and last_u says so (the shutdown line)."""
    b = make(plant=plant)
    b.activate()
    run(b, 0, [40, -30, 20, 10])
    assert b.backend.last_u.tolist() == [40, -30, 20, 10]  # type: ignore[attr-defined]
    b.deactivate()
    assert b.backend.last_u.tolist() == [0, 0, 0, 0]  # type: ignore[attr-defined]
    run(b, 1, [40, 0, 0, 0])  # inactive: writes zero
    b.activate()
    run(b, 2, [40, 0, 0, 0])
    b.estop()
    assert b.backend.last_u.tolist() == [0, 0, 0, 0]  # type: ignore[attr-defined]
    b.close()
    assert b.backend.last_u.tolist() == [0, 0, 0, 0]  # type: ignore[attr-defined]
