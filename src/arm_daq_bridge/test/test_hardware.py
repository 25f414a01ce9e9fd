"""Real backends on this machine (no drivers): clear errors; I/O against fake devices.

LabJack UE9: a fake UE9 on the loopback network (TCP, the UE9's own port 52360) so that
LabJackPython's real Ethernet path builds, checksums and parses every packet.
NI-DAQmx: a fake C library behind ``nidaqmx._lib.lib_importer`` so that nidaqmx's real Task /
channel / LibraryInterpreter code runs down to the ctypes calls.
"""

from __future__ import annotations

import random
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from fake_devices import FakeDAQmxLibrary, FakeUE9Server  # next to this file, see conftest.py

from arm_daq_bridge.backend import BackendConfigError, BackendIOError, BackendUnavailable
from arm_daq_bridge.bridge import Bridge
from arm_daq_bridge.composite import CompositeBackend, load_channel_map, parse_channel_map
from arm_daq_bridge.factory import Settings, make_bridge
from arm_daq_bridge.labjack_ue9 import UE9Board
from arm_daq_bridge.nidaqmx_backend import NIDAQmxBoard
from arm_daq_bridge.safety import State

MAP = {
    "labjack_ip": "",
    "supply_channel": {"labjack_ue9": 4, "nidaqmx": 4},
    "joints": {
        "slew": {"device": "labjack_ue9", "ai": 0, "ao": 0, "neutral_volts": 2.43, "volts_per_u": 0.0243,
                 "sign": 1},
        "shoulder": {"device": "labjack_ue9", "ai": 1, "ao": 1, "neutral_volts": 2.43, "volts_per_u": 0.0243,
                     "sign": -1},
        "elbow": {"device": "nidaqmx", "ai": 0, "ao": 0, "neutral_volts": 0.0, "volts_per_u": 0.1, "sign": 1},
        "wrist": {"device": "nidaqmx", "ai": 1, "ao": 1, "neutral_volts": 0.0, "volts_per_u": 0.1, "sign": 1},
    },
}


@pytest.fixture
def ue9() -> Iterator[FakeUE9Server]:
    host = f"127.{random.randint(1, 250)}.{random.randint(1, 250)}.{random.randint(2, 250)}"
    srv = FakeUE9Server(host)
    yield srv
    srv.close()


@pytest.fixture
def daqmx(monkeypatch: pytest.MonkeyPatch) -> FakeDAQmxLibrary:
    from nidaqmx import _lib

    fake = FakeDAQmxLibrary("Dev1")
    monkeypatch.setattr(_lib.lib_importer, "_windll", _lib.DaqFunctionImporter(fake))
    monkeypatch.setattr(_lib.lib_importer, "_cdll", _lib.DaqFunctionImporter(fake))
    monkeypatch.setattr(_lib.lib_importer, "_encoding", "utf-8")
    return fake


def test_labjack_without_exodriver_names_what_to_install() -> None:
    with pytest.raises(BackendUnavailable, match="Exodriver"):
        UE9Board().open()


def test_labjack_without_device_at_address() -> None:
    with pytest.raises(BackendUnavailable, match=r"no device at 127\.0\.0\.254"):
        UE9Board("127.0.0.254").open()


def test_nidaqmx_without_runtime_names_what_to_install() -> None:
    with pytest.raises(BackendUnavailable, match="install the NI-DAQmx runtime"):
        NIDAQmxBoard().open()


def test_ue9_feedback_round_trip_through_labjackpython(ue9: FakeUE9Server) -> None:
    board = UE9Board(ue9.host, neutral_volts=(2.43, 2.43), ai_channels=(0, 1, 4))
    board.open()
    # power-up defaults written once (neutral, enabled) and outputs neutral from the first packet
    assert len(ue9.control_config_writes) == 1 and ue9.powerup_enabled == [True, True]
    assert ue9.powerup_dac[0] == int(2.43 * 842.59)
    assert ue9.dac_log[0] == pytest.approx((2.43, 2.43), abs=2e-3) and ue9.dac_enabled == [True, True]
    ue9.ain[0], ue9.ain[1], ue9.ain[4] = 1.234, 3.5, 4.9
    n0 = ue9.feedbacks
    board.set_ao({0: 3.0, 1: 1.0})
    got = board.read_ai()  # one round trip: reads and sends the pending DACs
    assert ue9.feedbacks == n0 + 1
    assert got[0] == pytest.approx(1.234, abs=1e-4) and got[4] == pytest.approx(4.9, abs=1e-4)
    assert ue9.dac_volts == pytest.approx([3.0, 1.0], abs=2e-3)
    board.close()
    assert ue9.dac_volts == pytest.approx([2.43, 2.43], abs=2e-3)
    # a second open finds the power-up defaults already neutral and does not rewrite flash
    board2 = UE9Board(ue9.host, neutral_volts=(2.43, 2.43))
    board2.open()
    board2.close()
    assert len(ue9.control_config_writes) == 1


def test_nidaqmx_on_demand_io_through_library_interpreter(daqmx: FakeDAQmxLibrary) -> None:
    board = NIDAQmxBoard("Dev1", ai_channels=(0, 1, 4), ao_channels=(0, 1), neutral_volts=(0.0, 0.0))
    board.open()
    assert daqmx.ao_log[0] == [0.0, 0.0]  # neutral first
    daqmx.ai[0], daqmx.ai[1], daqmx.ai[4] = 1.5, 2.5, 5.0
    assert board.read_ai() == {0: 1.5, 1: 2.5, 4: 5.0}
    board.set_ao({0: 4.0, 1: -3.0})
    assert daqmx.ao == [4.0, -3.0]
    assert "DAQmxReadAnalogF64" in daqmx.calls and "DAQmxWriteAnalogF64" in daqmx.calls
    daqmx.fail_read = True
    with pytest.raises(BackendIOError, match="device was removed"):
        board.read_ai()
    board.close()
    assert daqmx.ao == [0.0, 0.0]


def test_nidaqmx_wrong_device_name(daqmx: FakeDAQmxLibrary) -> None:
    with pytest.raises(BackendUnavailable, match="connect the USB-6212"):
        NIDAQmxBoard("Dev7").open()


def test_composite_bridge_cycle_on_both_fake_boards(ue9: FakeUE9Server, daqmx: FakeDAQmxLibrary) -> None:
    cmap = parse_channel_map(dict(MAP, labjack_ip=ue9.host))
    s = Settings(backend="composite")
    from arm_daq_bridge.factory import load_arm_for, make_calibration

    arm = load_arm_for(s)
    b = Bridge(CompositeBackend(cmap), make_calibration(s, None), arm)
    b.open()
    ue9.ain[0], ue9.ain[1], ue9.ain[4] = 2.5 * 4.9 / 5, 3.0 * 4.9 / 5, 4.9  # supply sags to 4.9 V
    daqmx.ai[0], daqmx.ai[1], daqmx.ai[4] = 2.0, 2.5, 5.0
    s0 = b.sense(0)
    assert s0 is not None and s0.volts == pytest.approx([2.5, 3.0, 2.0, 2.5], abs=2e-4)  # ratiometric
    b.activate()
    b.submit(["slew", "shoulder", "elbow", "wrist"], [50, 50, -20, 10], 0)
    b.actuate()
    assert daqmx.ao == pytest.approx([-2.0, 1.0])  # the 6212 writes at once
    b.sense(40_000_000)  # the UE9's DACs go out with the next round trip
    assert ue9.dac_volts == pytest.approx([2.43 + 1.215, 2.43 - 1.215], abs=2e-3)  # sign -1 on shoulder
    b.estop()
    assert ue9.dac_volts == pytest.approx([2.43, 2.43], abs=2e-3) and daqmx.ao == [0.0, 0.0]
    ue9.fail = True  # the UE9 stops answering: I/O error latches (already latched: reason grows)
    b.reset()
    b.submit(["slew", "shoulder", "elbow", "wrist"], [0, 0, 0, 0], 40_000_000)
    assert b.sense(80_000_000) is None and b.state == State.ESTOP and "I/O error" in b.safety.reason
    b.close()


def test_channel_map_errors_name_the_key(tmp_path: Path) -> None:
    bad = dict(MAP, joints=dict(MAP["joints"], slew=dict(MAP["joints"]["slew"], volts_per_u=0.05)))
    with pytest.raises(BackendConfigError, match=r"joints\.slew: u = \+-100 maps to"):
        parse_channel_map(bad)
    dup = dict(MAP, joints=dict(MAP["joints"], wrist=dict(MAP["joints"]["wrist"], ao=0)))
    with pytest.raises(BackendConfigError, match=r"joints\.wrist\.ao: channel 0 of nidaqmx is used twice"):
        parse_channel_map(dup)
    with pytest.raises(BackendConfigError, match="not found"):
        load_channel_map(tmp_path / "none.yaml")
    example = Path(__file__).parents[1] / "arm_daq_bridge" / "config" / "channels_example.yaml"
    assert load_channel_map(example).joints[2].device == "nidaqmx"


def test_composite_factory_reports_missing_drivers(tmp_path: Path) -> None:
    import yaml

    f = tmp_path / "map.yaml"
    f.write_text(yaml.safe_dump(dict(MAP, labjack_ip="")))
    b = make_bridge(Settings(backend="composite", channel_map_file=str(f)))
    with pytest.raises(BackendUnavailable, match=r"Exodriver|NI-DAQmx"):
        b.open()
    assert not b.is_open


def test_table_encoding_of_the_conditioning_board() -> None:
    """A measured, asymmetric and inverted board: volts interpolated from the table."""
    table = [[-100, 4.8], [0, 2.4], [100, 0.4]]
    m = parse_channel_map(dict(MAP, joints=dict(MAP["joints"], shoulder={
        "device": "labjack_ue9", "ai": 1, "ao": 1, "encoding": "table", "volts_table": table})))
    ch = m.joints[1]
    assert ch.neutral_volts == pytest.approx(2.4)
    assert ch.ao_volts(50.0) == pytest.approx(1.4) and ch.ao_volts(-25.0) == pytest.approx(3.0)
    with pytest.raises(BackendConfigError, match=r"strictly increasing"):
        parse_channel_map(dict(MAP, joints=dict(MAP["joints"], shoulder={
            "device": "labjack_ue9", "ai": 1, "ao": 1, "encoding": "table",
            "volts_table": [[-100, 4.8], [100, 0.4], [50, 1.0]]})))
    with pytest.raises(BackendConfigError, match=r"cover u = -100\.\.100"):
        parse_channel_map(dict(MAP, joints=dict(MAP["joints"], shoulder={
            "device": "labjack_ue9", "ai": 1, "ao": 1, "encoding": "table",
            "volts_table": [[-50, 4.0], [100, 0.4]]})))
    with pytest.raises(BackendConfigError, match=r"outside the labjack_ue9 output range"):
        parse_channel_map(dict(MAP, joints=dict(MAP["joints"], shoulder={
            "device": "labjack_ue9", "ai": 1, "ao": 1, "encoding": "table",
            "volts_table": [[-100, 6.0], [100, 0.4]]})))


def test_ue9_immediate_writes_spend_a_second_round_trip(ue9: FakeUE9Server) -> None:
    board = UE9Board(ue9.host, neutral_volts=(2.43, 2.43), immediate_writes=True)
    board.open()
    n0 = ue9.feedbacks
    board.set_ao({0: 4.0})
    assert ue9.feedbacks == n0 + 1 and ue9.dac_volts[0] == pytest.approx(4.0, abs=2e-3)
    board.close()


def _abandon(board: UE9Board) -> Any:
    """Drop the board's handle as a killed process would (no neutral, no disarm); return it."""
    dev, board.dev = board.dev, None
    return dev


def _close_abandoned(dev: Any) -> None:
    import atexit

    dev.close()
    atexit.unregister(dev.close)


def _dac_bits(word_lo: int, word_hi: int) -> tuple[int, bool]:
    return word_lo | ((word_hi & 0xF) << 8), bool(word_hi & 0x80)


def test_ue9_open_arms_the_device_watchdog_with_neutral_dacs_and_close_disarms_it(
        ue9: FakeUE9Server) -> None:
    board = UE9Board(ue9.host, neutral_volts=(2.43, 1.5), watchdog_timeout=3)
    board.open()
    assert len(ue9.watchdog_writes) == 1 and board.watchdog_armed
    p = ue9.watchdog_writes[0]
    assert p[7] == 0x03  # WatchdogOptions: update DAC0 and DAC1 on timeout, no reset, no DIO
    assert p[8] | (p[9] << 8) == 3  # TimeoutPeriod, s
    assert _dac_bits(p[12], p[13]) == (int(2.43 * 842.59), True)
    assert _dac_bits(p[14], p[15]) == (int(1.5 * 842.59), True)
    board.set_ao({0: 4.0, 1: 1.0})
    board.read_ai()
    assert len(ue9.watchdog_writes) == 1  # per-sample traffic writes no watchdog (flash) settings
    board.close()
    assert ue9.dac_volts == pytest.approx([2.43, 1.5], abs=2e-3)  # neutral first ...
    assert len(ue9.watchdog_writes) == 2 and ue9.watchdog_writes[1][7] == 0  # ... then disarmed
    assert ue9.watchdog[0] == 0 and not board.watchdog_armed


def test_ue9_watchdog_fed_by_feedback_trips_to_neutral_when_the_bridge_goes_silent(
        ue9: FakeUE9Server) -> None:
    import time

    ue9.watchdog_second = 0.1  # the fake's watchdog tick: 2 "s" timeout = 0.2 s wall
    board = UE9Board(ue9.host, neutral_volts=(2.43, 2.43), watchdog_timeout=2)
    board.open()
    board.set_ao({0: 4.0, 1: 1.0})
    end = time.monotonic() + 0.5
    while time.monotonic() < end:  # sample traffic well inside the timeout keeps it quiet
        board.read_ai()
        time.sleep(0.01)
    assert ue9.watchdog_trips == 0 and ue9.dac_volts == pytest.approx([4.0, 1.0], abs=2e-3)
    t_silent = time.monotonic()  # the bridge is "killed": no close(), no neutral write, just silence
    while ue9.watchdog_trips == 0 and time.monotonic() < t_silent + 5.0:
        time.sleep(0.01)
    assert ue9.watchdog_trip_after[0] >= 0.2  # not before the timeout after the last packet
    assert ue9.watchdog_trips >= 1 and ue9.dac_volts == pytest.approx([2.43, 2.43], abs=2e-3)
    assert ue9.dac_enabled == [True, True]
    # a new bridge finds the watchdog still armed with its settings: no flash rewrite
    killed = _abandon(board)
    board2 = UE9Board(ue9.host, neutral_volts=(2.43, 2.43), watchdog_timeout=2)
    board2.open()
    assert len(ue9.watchdog_writes) == 1 and board2.watchdog_armed
    board2.close()
    assert ue9.watchdog[0] == 0
    _close_abandoned(killed)


@pytest.mark.parametrize("bad", [0.5, -1, 65536, 1.5, "1", True, None, float("nan")])
def test_bad_ue9_watchdog_timeouts_are_refused_naming_the_key(bad: object) -> None:
    with pytest.raises(BackendConfigError, match=r"<dict>: labjack_watchdog_timeout: must be 0 \(disabled\) "
                                                 r"or a whole number of seconds 1\.\.65535"):
        parse_channel_map(dict(MAP, labjack_watchdog_timeout=bad))
    with pytest.raises(BackendConfigError, match="labjack_watchdog_timeout"):
        UE9Board(watchdog_timeout=bad)


def test_ue9_watchdog_timeout_from_the_channel_map(ue9: FakeUE9Server) -> None:
    assert parse_channel_map(MAP).labjack_watchdog_timeout == 1  # armed by default
    cmap = parse_channel_map(dict(MAP, labjack_ip=ue9.host, labjack_watchdog_timeout=65535.0))
    board = CompositeBackend(cmap).boards["labjack_ue9"]
    assert board.watchdog_timeout == 65535
    board.open()
    assert ue9.watchdog[1] | (ue9.watchdog[2] << 8) == 65535
    board.close()


def test_ue9_watchdog_timeout_zero_warns_and_disarms_a_leftover_watchdog(
        ue9: FakeUE9Server, caplog: pytest.LogCaptureFixture) -> None:
    armed = UE9Board(ue9.host, neutral_volts=(2.43, 2.43), watchdog_timeout=5)
    armed.open()
    killed = _abandon(armed)  # a killed session leaves it armed
    assert ue9.watchdog[0] == 0x03
    board = UE9Board(ue9.host, neutral_volts=(2.43, 2.43), watchdog_timeout=0)
    with caplog.at_level("WARNING", logger="arm_daq_bridge.labjack_ue9"):
        board.open()
    assert "labjack_watchdog_timeout is 0, the device watchdog is off" in caplog.text
    assert ue9.watchdog[0] == 0 and not board.watchdog_armed
    n = len(ue9.watchdog_writes)
    board.close()
    assert len(ue9.watchdog_writes) == n  # nothing to disarm
    _close_abandoned(killed)
