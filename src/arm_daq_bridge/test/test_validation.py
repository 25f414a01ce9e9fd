"""Every refusal of the bridge's inputs names the key; the composite backend's safety checks.

Covered: calibration and channel-map documents, settings, inputs u, board configurations.

The composite tests use board stand-ins at the board interface (``open``/``read_ai``/``set_ao``/
``neutral``/``close``): what is tested is the composite's routing and ratiometric arithmetic;
the real UE9 and NI-DAQmx boards are tested against fake devices in test_hardware.py.
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from arm_daq_bridge.backend import BackendConfigError, BackendIOError, check_u
from arm_daq_bridge.calibration import JointCalibration, load_calibration, parse_calibration
from arm_daq_bridge.composite import (
    CompositeBackend,
    default_channel_map,
    load_channel_map,
    parse_channel_map,
)
from arm_daq_bridge.factory import Settings, make_bridge
from arm_daq_bridge.labjack_ue9 import UE9Board
from arm_daq_bridge.nidaqmx_backend import NIDAQmxBoard

NAMES = ("slew", "shoulder", "elbow", "wrist")
CAL: dict[str, Any] = {
    "format": "armlab-calibration/1",
    "joints": {n: {"gain": 1.07, "offset": -2.67, "travel": [0.02, 4.98]} for n in NAMES},
}
CMAP: dict[str, Any] = {
    "supply_channel": {"labjack_ue9": 4},
    "joints": {
        "slew": {"device": "labjack_ue9", "ai": 0, "ao": 0, "neutral_volts": 2.43, "volts_per_u": 0.0243,
                 "sign": 1},
        "shoulder": {"device": "labjack_ue9", "ai": 1, "ao": 1, "neutral_volts": 2.43,
                     "volts_per_u": 0.0243, "sign": -1},
        "elbow": {"device": "nidaqmx", "ai": 0, "ao": 0, "neutral_volts": 0.0, "volts_per_u": 0.1, "sign": 1},
        "wrist": {"device": "nidaqmx", "ai": 1, "ao": 1, "neutral_volts": 0.0, "volts_per_u": 0.1, "sign": 1},
    },
}


def _with(doc: dict[str, Any], path: tuple[str, ...], value: Any) -> dict[str, Any]:
    """Return a deep copy of ``doc`` with the entry at ``path`` replaced (or deleted for ``...``)."""
    out = copy.deepcopy(doc)
    node = out
    for key in path[:-1]:
        node = node[key]
    if value is Ellipsis:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return out


def test_valid_documents_parse() -> None:
    cal = parse_calibration(CAL)
    assert cal.joints[3] == JointCalibration(1.07, -2.67, (0.02, 4.98))
    cmap = parse_channel_map(CMAP)
    assert [j.device for j in cmap.joints] == ["labjack_ue9", "labjack_ue9", "nidaqmx", "nidaqmx"]
    assert cmap.supply_channel == {"labjack_ue9": 4}


def test_joint_calibration_volts_inverts_angle() -> None:
    c = JointCalibration(gain=2.0, offset=-1.0, travel=(0.0, 5.0))
    assert c.volts(3.0) == pytest.approx(2.0)  # (3 - (-1)) / 2
    for v in (0.3, 2.5, 4.7):
        assert c.volts(c.angle(v)) == pytest.approx(v)
    assert c.at_rail(5.2) and c.at_rail(float("nan")) and not c.at_rail(4.9)


@pytest.mark.parametrize("doc,match", [
    ([1, 2], "must be a mapping, got list"),
    (_with(CAL, ("format",), "armlab-calibration/2"), "format: expected 'armlab-calibration/1'"),
    (_with(CAL, ("joints",), ...), "joints: missing or not a mapping"),
    (_with(CAL, ("joints", "gripper"), {"gain": 1.0, "offset": 0.0, "travel": [0, 5]}),
     r"unknown joint\(s\) \['gripper'\]"),
    (_with(CAL, ("joints", "elbow"), ...), r"joints\.elbow: missing"),
    (_with(CAL, ("joints", "wrist", "offset"), ...), r"joints\.wrist\.offset: missing"),
    (_with(CAL, ("joints", "slew", "gain"), 0), r"joints\.slew\.gain: must be non-zero"),
    (_with(CAL, ("joints", "slew", "gain"), "1.0"), r"joints\.slew\.gain: must be a finite number"),
    (_with(CAL, ("joints", "slew", "gain"), True), r"joints\.slew\.gain: must be a finite number"),
    (_with(CAL, ("joints", "shoulder", "travel"), [1.0]),
     r"joints\.shoulder\.travel: must be \[v_min, v_max\]"),
    (_with(CAL, ("joints", "shoulder", "travel"), [4.0, 1.0]),
     r"joints\.shoulder\.travel: v_min must be < v_max"),
    (_with(CAL, ("joints", "shoulder", "travel"), [0.0, float("nan")]),
     r"joints\.shoulder\.travel\[1\]: must be a finite number"),
])
def test_bad_calibration_documents_name_the_key(doc: Any, match: str) -> None:
    with pytest.raises(BackendConfigError, match=match):
        parse_calibration(doc, "cal.yaml")


def test_unreadable_files_are_refused_with_their_path(tmp_path: Path) -> None:
    with pytest.raises(BackendConfigError, match="calibration file not found"):
        load_calibration(tmp_path / "none.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("joints: [unclosed\n")
    with pytest.raises(BackendConfigError, match=f"calibration file {bad}"):
        load_calibration(bad)
    with pytest.raises(BackendConfigError, match=f"channel map file {bad}"):
        load_channel_map(bad)


@pytest.mark.parametrize("doc,match", [
    ("joints", "must be a mapping"),
    (_with(CMAP, ("format",), "v0"), "format: expected 'armlab-channels/1'"),
    (_with(CMAP, ("joints", "wrist"), ...), "joints: need exactly"),
    (_with(CMAP, ("joints", "slew"), 7), r"joints\.slew: must be a mapping"),
    (_with(CMAP, ("joints", "slew", "device"), "arduino"), r"joints\.slew\.device: must be one of"),
    (_with(CMAP, ("joints", "slew", "sign"), ...), r"joints\.slew\.sign: missing"),
    (_with(CMAP, ("joints", "slew", "ai"), 1.5), r"joints\.slew\.ai: must be an integer"),
    (_with(CMAP, ("joints", "slew", "sign"), 0.5), r"joints\.slew\.sign: must be 1 or -1"),
    (_with(CMAP, ("joints", "elbow", "volts_per_u"), -0.1), r"joints\.elbow\.volts_per_u: must be > 0"),
    (_with(CMAP, ("joints", "elbow", "encoding"), "pwm"),
     r"joints\.elbow\.encoding: must be 'offset' or 'table'"),
    (_with(CMAP, ("joints", "elbow"), {"device": "nidaqmx", "ai": 0, "ao": 0, "encoding": "table"}),
     r"joints\.elbow\.volts_table: missing"),
    (_with(CMAP, ("joints", "elbow"), {"device": "nidaqmx", "ai": 0, "ao": 0, "encoding": "table",
                                       "volts_table": [[-100, -5.0]]}), "at least two"),
    (_with(CMAP, ("joints", "elbow"), {"device": "nidaqmx", "ai": 0, "ao": 0, "encoding": "table",
                                       "volts_table": [[-100, -5.0], [-100, 5.0]]}), "strictly increasing"),
    (_with(CMAP, ("joints", "elbow"), {"device": "nidaqmx", "ai": 0, "ao": 0, "encoding": "table",
                                       "volts_table": [[-50, -5.0], [100, 5.0]]}),
     "must cover u = -100..100"),
    (_with(CMAP, ("supply_channel",), {"arduino": 1}), "supply_channel: must map devices"),
    (_with(CMAP, ("supply_channel",), {"labjack_ue9": 1}), "AI 1 is also a pot channel"),
    (_with(CMAP, ("labjack_immediate_writes",), "yes"), "labjack_immediate_writes: must be true or false"),
])
def test_bad_channel_maps_name_the_key(doc: Any, match: str) -> None:
    with pytest.raises(BackendConfigError, match=match):
        parse_channel_map(doc, "map.yaml")


@pytest.mark.parametrize("u,match", [
    ([0.0, 0.0, 0.0], r"expected 4 inputs, got shape \(3,\)"),
    ([0.0, 100.5, 0.0, 0.0], "within"),
    ([0.0, float("nan"), 0.0, 0.0], "finite"),
])
def test_check_u_refuses_bad_inputs(u: list[float], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        check_u(u)
    assert check_u([100, -100, 0, 1.5]).tolist() == [100.0, -100.0, 0.0, 1.5]


@pytest.mark.parametrize("kw,match", [
    ({"plant": "analytic"}, "plant: must be one of"),
    ({"timing": "fast"}, "timing: must be one of"),
    ({"coulomb": (0.0, -0.1, 0.0, 0.0)}, "coulomb: values must be >= 0"),
    ({"lockstep_timeout": 0.0}, r"lockstep_timeout: must be a finite number in \(0, 10\] s"),
    ({"watchdog_samples": 0}, r"watchdog_samples: must be a whole number in \[1, 1000\]"),
    ({"pot_noise_volts": -1e-3}, r"pot_noise_volts: must be a finite number in \[0, 0.5\] V"),
    ({"supply_voltage": -12.0}, "supply_voltage"),
])
def test_more_bad_settings_name_the_key(kw: dict[str, Any], match: str) -> None:
    with pytest.raises(BackendConfigError, match=match):
        make_bridge(Settings(**kw))


def test_single_board_backend_refuses_a_map_for_two_boards(tmp_path: Path) -> None:
    import yaml

    f = tmp_path / "map.yaml"
    f.write_text(yaml.safe_dump(CMAP))
    with pytest.raises(BackendConfigError, match=r"routes joints to \['labjack_ue9', 'nidaqmx'\]"):
        make_bridge(Settings(backend="nidaqmx", channel_map_file=str(f)))


@pytest.mark.parametrize("kw,match", [
    ({"ao_channels": (0, 1), "neutral_volts": (0.0,)}, "one neutral level per AO channel"),
    ({"ao_channels": (0,), "neutral_volts": (11.0,)}, "neutral volts must lie in"),
    ({"ai_channels": (0, 16)}, "AI 0..15 and AO 0..1"),
])
def test_nidaqmx_board_configuration_errors(kw: dict[str, Any], match: str) -> None:
    with pytest.raises(BackendConfigError, match=match):
        NIDAQmxBoard("Dev1", **kw)


def test_nidaqmx_board_refuses_io_before_open() -> None:
    board = NIDAQmxBoard("Dev1")
    with pytest.raises(BackendIOError, match="not open"):
        board.read_ai()
    with pytest.raises(BackendIOError, match="not open"):
        board.set_ao({0: 0.0})


@pytest.mark.parametrize("kw,match", [
    ({"neutral_volts": (2.43,)}, "neutral DAC volts must be two values"),
    ({"neutral_volts": (2.43, 4.9)}, r"neutral DAC volts must be two values in \[0, 4.86\]"),
    ({"ai_channels": (0, 14)}, "AI channels must be 0..13"),
])
def test_ue9_board_configuration_errors(kw: dict[str, Any], match: str) -> None:
    with pytest.raises(BackendConfigError, match=match):
        UE9Board("", **kw)


def test_ue9_board_refuses_io_before_open_and_a_third_dac() -> None:
    board = UE9Board("", (2.43, 2.43))
    with pytest.raises(BackendIOError, match="not open"):
        board.read_ai()
    with pytest.raises(BackendConfigError, match="AO channel must be 0 or 1, got 2"):
        board.set_ao({2: 1.0})
    board.set_ao({0: 9.0, 1: -1.0})  # clipped to the DAC range until the next round trip
    assert board.pending == [4.86, 0.0]


class Board:
    """A board at the composite's interface: fixed AI volts, records opens, closes and AO writes."""

    def __init__(self, ai: dict[int, float], fail_open: bool = False) -> None:
        self.ai, self.fail_open = ai, fail_open
        self.opened = self.closed = False
        self.ao: list[dict[int, float]] = []

    def open(self) -> None:
        if self.fail_open:
            raise BackendIOError("board unplugged")
        self.opened = True

    def close(self) -> None:
        self.closed = True

    def read_ai(self) -> dict[int, float]:
        return dict(self.ai)

    def set_ao(self, volts: dict[int, float]) -> None:
        self.ao.append(dict(volts))

    def neutral(self) -> None:
        pass


def test_composite_read_is_ratiometric_and_refuses_a_low_pot_supply() -> None:
    cmap = parse_channel_map(CMAP)
    ue9 = Board({0: 2.0, 1: 3.0, 4: 4.8})  # pot supply measured at 4.8 V instead of 5 V
    ni = Board({0: 1.0, 1: 4.0})  # no supply channel: the nominal 5 V is assumed
    b = CompositeBackend(cmap, boards={"labjack_ue9": ue9, "nidaqmx": ni})
    assert b.read() == pytest.approx([2.0 * 5.0 / 4.8, 3.0 * 5.0 / 4.8, 1.0, 4.0])
    ue9.ai[4] = 3.2
    with pytest.raises(BackendIOError, match=r"labjack_ue9: pot supply reads 3\.200 V"):
        b.read()
    ue9.ai[4] = float("nan")
    with pytest.raises(BackendIOError, match="pot supply reads nan"):
        b.read()


def test_composite_open_closes_the_opened_boards_when_one_fails() -> None:
    cmap = parse_channel_map(CMAP)
    ue9, ni = Board({}), Board({}, fail_open=True)
    b = CompositeBackend(cmap, boards={"labjack_ue9": ue9, "nidaqmx": ni})
    assert b.describe() == "labjack_ue9@USB, nidaqmx@Dev1"
    with pytest.raises(BackendIOError, match="unplugged"):
        b.open()
    assert ue9.opened and ue9.closed


def test_single_board_default_map_reads_four_pots_and_drives_only_two_motors() -> None:
    cmap = default_channel_map("nidaqmx")
    assert [j.ai for j in cmap.joints] == [0, 1, 2, 3]
    assert [j.ao for j in cmap.joints] == [0, 1, -1, -1]
    board = Board({})
    b = CompositeBackend(cmap, boards={"nidaqmx": board})
    assert not b.outputs_ok
    b.write([10.0, -20.0, 0.0, 0.0])
    assert board.ao == [{0: pytest.approx(1.0), 1: pytest.approx(-2.0)}]
    with pytest.raises(BackendIOError, match="no output channel for joint elbow"):
        b.write([0.0, 0.0, 5.0, 0.0])
    assert np.allclose([j.neutral_volts for j in default_channel_map("labjack_ue9").joints], 2.43)
