"""Hardware backend routing each joint to a board by a per-joint channel map (YAML).

The UE9 has two DACs and the USB-6212 two AO channels, so four motors need both boards
(docs/DESIGN.md section 6). Channel map file (``armlab-channels/1``)::

    format: armlab-channels/1
    labjack_ip: 192.168.1.209        # Ethernet UE9 (empty: USB via the Exodriver)
    nidaqmx_device: Dev1
    supply_channel: {labjack_ue9: 4, nidaqmx: 4}   # AI reading the 5 V pot supply per board
    labjack_immediate_writes: false  # true: a 2nd UE9 round trip per sample, no output delay
    labjack_watchdog_timeout: 1      # s, UE9 device watchdog -> DACs neutral (1..65535; 0: off)
    joints:
      slew:     {device: labjack_ue9, ai: 0, ao: 0, neutral_volts: 2.43, volts_per_u: 0.0243, sign: 1}
      shoulder: {device: labjack_ue9, ai: 1, ao: 1, neutral_volts: 2.43, volts_per_u: 0.0243, sign: -1}
      elbow:    {device: nidaqmx, ai: 0, ao: 0, neutral_volts: 0.0, volts_per_u: 0.1, sign: 1}
      wrist:    {device: nidaqmx, ai: 1, ao: 1, neutral_volts: 0.0, volts_per_u: 0.1, sign: 1}

Direction encoding of the conditioning board, per joint, one of:

* ``encoding: offset`` (default): AO volts = neutral_volts + sign * volts_per_u * u (below neutral
  one direction, above it the other; sign flips a motor);
* ``encoding: table``: ``volts_table: [[u, volts], ...]`` measured on the rig, strictly increasing
  in u, covering -100..100, interpolated linearly (asymmetric scales, an inverted board, a
  pre-compensated dead band...); its value at u = 0 is the neutral level.

Every u in [-100, 100] must map inside the board's output range, which is checked on load.

Pot readings are ratiometric: v = V_wiper * 5 V / V_supply with V_supply read each sample on
the board's supply channel (nominal 5 V if none is configured); a supply below 4 V is an I/O
error.
"""

from __future__ import annotations

import contextlib
import itertools
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from arm_description.interfaces import JOINT_NAMES

from .backend import POT_SUPPLY, Backend, BackendConfigError, BackendIOError, Vector, check_u, read_yaml
from .labjack_ue9 import DAC_MAX_VOLTS, WATCHDOG_DEFAULT_S, WATCHDOG_KEY, UE9Board, check_watchdog_timeout
from .nidaqmx_backend import AO_RANGE, NIDAQmxBoard

FORMAT = "armlab-channels/1"
DEVICES = ("labjack_ue9", "nidaqmx")
AO_LIMITS = {"labjack_ue9": (0.0, DAC_MAX_VOLTS), "nidaqmx": AO_RANGE}
MIN_SUPPLY = 4.0


@dataclass(frozen=True)
class JointChannel:
    """Where one joint's pot and motor are wired, and how u maps to volts."""

    device: str
    ai: int
    ao: int
    neutral_volts: float
    volts_per_u: float
    sign: float
    table: tuple[tuple[float, float], ...] = ()

    def ao_volts(self, u: float) -> float:
        """Output volts for u."""
        if self.table:
            return _interp(u, self.table)
        return self.neutral_volts + self.sign * self.volts_per_u * u


@dataclass(frozen=True)
class ChannelMap:
    """The whole map."""

    joints: tuple[JointChannel, ...]
    labjack_ip: str = ""
    nidaqmx_device: str = "Dev1"
    supply_channel: Mapping[str, int] | None = None
    labjack_immediate_writes: bool = False
    labjack_watchdog_timeout: int = WATCHDOG_DEFAULT_S


def _int(path: str, v: Any) -> int:
    if isinstance(v, bool) or not isinstance(v, int):
        raise BackendConfigError(f"{path}: must be an integer, got {v!r}")
    return v


def _num(path: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
        raise BackendConfigError(f"{path}: must be a finite number, got {v!r}")
    return float(v)


def _interp(u: float, table: tuple[tuple[float, float], ...]) -> float:
    us = np.array([r[0] for r in table], dtype=float)
    vs = np.array([r[1] for r in table], dtype=float)
    return float(np.interp(float(u), us, vs))


def _table(path: str, v: Any) -> tuple[tuple[float, float], ...]:
    pairs = isinstance(v, list) and all(isinstance(r, (list, tuple)) and len(r) == 2 for r in v)
    if not pairs or len(v) < 2:
        raise BackendConfigError(f"{path}: must be a list of at least two [u, volts] pairs, got {v!r}")
    rows = tuple((_num(f"{path}[{i}][0]", r[0]), _num(f"{path}[{i}][1]", r[1])) for i, r in enumerate(v))
    us = [r[0] for r in rows]
    if any(b <= a for a, b in itertools.pairwise(us)):
        raise BackendConfigError(f"{path}: u must be strictly increasing, got {us}")
    if us[0] > -100.0 or us[-1] < 100.0:
        raise BackendConfigError(f"{path}: must cover u = -100..100, got {us[0]:g}..{us[-1]:g}")
    return rows


def parse_channel_map(data: Any, source: str = "<dict>") -> ChannelMap:
    """Validate a parsed channel map."""
    if not isinstance(data, Mapping):
        raise BackendConfigError(f"{source}: must be a mapping")
    if data.get("format", FORMAT) != FORMAT:
        raise BackendConfigError(f"{source}: format: expected {FORMAT!r}, got {data.get('format')!r}")
    joints = data.get("joints")
    if not isinstance(joints, Mapping) or sorted(map(str, joints)) != sorted(JOINT_NAMES):
        raise BackendConfigError(f"{source}: joints: need exactly {list(JOINT_NAMES)}, got "
                                 f"{sorted(joints) if isinstance(joints, Mapping) else joints!r}")
    out = []
    used: set[tuple[str, str, int]] = set()
    for name in JOINT_NAMES:
        node = joints[name]
        p = f"{source}: joints.{name}"
        if not isinstance(node, Mapping):
            raise BackendConfigError(f"{p}: must be a mapping")
        dev = node.get("device")
        if dev not in DEVICES:
            raise BackendConfigError(f"{p}.device: must be one of {list(DEVICES)}, got {dev!r}")
        encoding = node.get("encoding", "offset")
        if encoding == "offset":
            for key in ("ai", "ao", "neutral_volts", "volts_per_u", "sign"):
                if key not in node:
                    raise BackendConfigError(f"{p}.{key}: missing")
            ch = JointChannel(dev, _int(f"{p}.ai", node["ai"]), _int(f"{p}.ao", node["ao"]),
                              _num(f"{p}.neutral_volts", node["neutral_volts"]),
                              _num(f"{p}.volts_per_u", node["volts_per_u"]), _num(f"{p}.sign", node["sign"]))
            if ch.sign not in (1.0, -1.0):
                raise BackendConfigError(f"{p}.sign: must be 1 or -1, got {node['sign']!r}")
            if ch.volts_per_u <= 0:
                raise BackendConfigError(f"{p}.volts_per_u: must be > 0, got {node['volts_per_u']!r}")
        elif encoding == "table":
            for key in ("ai", "ao", "volts_table"):
                if key not in node:
                    raise BackendConfigError(f"{p}.{key}: missing")
            table = _table(f"{p}.volts_table", node["volts_table"])
            ch = JointChannel(dev, _int(f"{p}.ai", node["ai"]), _int(f"{p}.ao", node["ao"]),
                              _interp(0.0, table), 0.0, 1.0, table)
        else:
            raise BackendConfigError(f"{p}.encoding: must be 'offset' or 'table', got {encoding!r}")
        lo, hi = AO_LIMITS[dev]
        ends = (ch.ao_volts(-100.0), ch.ao_volts(100.0))
        if min(ends) < lo - 1e-9 or max(ends) > hi + 1e-9:
            raise BackendConfigError(f"{p}: u = +-100 maps to {ends[0]:.3f}..{ends[1]:.3f} V, outside "
                                     f"the {dev} output range [{lo}, {hi}] V")
        for kind, num in (("ai", ch.ai), ("ao", ch.ao)):
            if (dev, kind, num) in used:
                raise BackendConfigError(f"{p}.{kind}: channel {num} of {dev} is used twice")
            used.add((dev, kind, num))
        out.append(ch)
    supply = data.get("supply_channel")
    if supply is not None:
        if not isinstance(supply, Mapping) or any(k not in DEVICES for k in supply):
            raise BackendConfigError(
                f"{source}: supply_channel: must map devices {list(DEVICES)} to AI numbers")
        supply = {k: _int(f"{source}: supply_channel.{k}", v) for k, v in supply.items()}
        for dev, num in supply.items():
            if (dev, "ai", num) in used:
                raise BackendConfigError(f"{source}: supply_channel.{dev}: AI {num} is also a pot channel")
    immediate = data.get("labjack_immediate_writes", False)
    if not isinstance(immediate, bool):
        raise BackendConfigError(
            f"{source}: labjack_immediate_writes: must be true or false, got {immediate!r}")
    wdt = check_watchdog_timeout(data.get(WATCHDOG_KEY, WATCHDOG_DEFAULT_S), f"{source}: {WATCHDOG_KEY}")
    return ChannelMap(tuple(out), str(data.get("labjack_ip", "") or ""),
                      str(data.get("nidaqmx_device", "Dev1") or "Dev1"), supply, immediate, wdt)


def load_channel_map(path: str | Path) -> ChannelMap:
    """Read and validate a channel map file."""
    p = Path(path)
    data = read_yaml(p, "channel map file")
    return parse_channel_map(data, str(p))


def default_channel_map(device: str) -> ChannelMap:
    """All four pots on one board (AI0-3); motors on AO0, AO1 only exist twice: slew, shoulder.

    A single board cannot drive four motors; this map exists so that a single-board backend
    can be opened to read the pots. Elbow and wrist outputs are refused at open.
    """
    neutral = 2.43 if device == "labjack_ue9" else 0.0
    vpu = 0.0243 if device == "labjack_ue9" else 0.1
    joints = tuple(JointChannel(device, i, i if i < 2 else -1, neutral, vpu, 1.0) for i in range(4))
    return ChannelMap(joints)


class CompositeBackend(Backend):
    """Routes joints to UE9 / USB-6212 boards."""

    name = "composite"

    def __init__(self, cmap: ChannelMap, boards: Mapping[str, Any] | None = None) -> None:
        """Build the boards the map needs (or use ``boards`` given by tests)."""
        self.cmap = cmap
        devices = sorted({j.device for j in cmap.joints})
        self.name = "+".join(devices) if len(devices) > 1 else devices[0]
        supply = dict(cmap.supply_channel or {})
        self.boards: dict[str, Any] = dict(boards or {})
        for dev in devices:
            if dev in self.boards:
                continue
            ai = [j.ai for j in cmap.joints if j.device == dev] + ([supply[dev]] if dev in supply else [])
            aos = sorted({j.ao for j in cmap.joints if j.device == dev and j.ao >= 0})
            neutral = {j.ao: j.neutral_volts for j in cmap.joints if j.device == dev and j.ao >= 0}
            if dev == "labjack_ue9":
                nv = [neutral.get(0, 0.0), neutral.get(1, 0.0)]
                self.boards[dev] = UE9Board(cmap.labjack_ip, nv, ai,
                                            immediate_writes=cmap.labjack_immediate_writes,
                                            watchdog_timeout=cmap.labjack_watchdog_timeout)
            else:
                self.boards[dev] = NIDAQmxBoard(cmap.nidaqmx_device, ai, aos, [neutral[c] for c in aos])
        self.supply = supply
        self.outputs_ok = all(j.ao >= 0 for j in cmap.joints)

    def describe(self) -> str:
        """Boards and addresses."""
        parts = []
        for dev in self.boards:
            where = self.cmap.labjack_ip or "USB" if dev == "labjack_ue9" else self.cmap.nidaqmx_device
            parts.append(f"{dev}@{where}")
        return ", ".join(parts)

    def open(self) -> None:
        """Open every board (each goes neutral first); on failure close the opened ones."""
        opened = []
        try:
            for board in self.boards.values():
                board.open()
                opened.append(board)
        except Exception:
            for board in opened:
                with contextlib.suppress(Exception):
                    board.close()
            raise

    def read(self) -> np.ndarray:
        """Ratiometric pot volts, joint order."""
        readings = {dev: board.read_ai() for dev, board in self.boards.items()}
        out = np.zeros(4)
        for i, j in enumerate(self.cmap.joints):
            vs = POT_SUPPLY
            if j.device in self.supply:
                vs = readings[j.device][self.supply[j.device]]
                if not vs >= MIN_SUPPLY:
                    raise BackendIOError(f"{j.device}: pot supply reads {vs:.3f} V (< {MIN_SUPPLY} V)")
            out[i] = readings[j.device][j.ai] * POT_SUPPLY / vs
        return out

    def ao_volts(self, u: Vector) -> dict[str, dict[int, float]]:
        """Board -> {AO channel: volts} for u."""
        arr = check_u(u)
        per: dict[str, dict[int, float]] = {}
        for j, uj in zip(self.cmap.joints, arr):
            if j.ao < 0:
                if uj != 0.0:
                    name = JOINT_NAMES[self.cmap.joints.index(j)]
                    raise BackendIOError(f"no output channel for joint {name}")
                continue
            per.setdefault(j.device, {})[j.ao] = j.ao_volts(float(uj))
        return per

    def write(self, u: Vector) -> None:
        """Set the outputs for u."""
        for dev, volts in self.ao_volts(u).items():
            self.boards[dev].set_ao(volts)

    def neutral(self) -> None:
        """Every board neutral now."""
        errors = []
        for board in self.boards.values():
            try:
                board.neutral()
            except Exception as exc:
                errors.append(str(exc))
        if errors:
            raise BackendIOError("; ".join(errors))

    def close(self) -> None:
        """Neutral and release every board."""
        for board in self.boards.values():
            with contextlib.suppress(Exception):
                board.close()
