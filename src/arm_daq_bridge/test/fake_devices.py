"""Fake devices at the lowest level each vendor library allows (test helpers).

* :class:`FakeUE9Server`: a TCP server speaking the UE9's low-level protocol on the UE9's data
  port 52360 (and accepting the stream port 52361) at a loopback address. LabJackPython's own
  code opens it over Ethernet (``UE9TCPHandle``), builds and checksums every packet, and parses
  the responses: commConfig, controlConfig, readMem (calibration blocks), feedback, and
  watchdogConfig / watchdogRead. The watchdog is emulated as the user's guide (5.3.13) states it:
  any incoming Control command (0xF8 packet) resets its timer; once armed, ``TimeoutPeriod``
  seconds (scaled by ``watchdog_second``, so tests need not wait whole seconds) without one
  set the DACs to the configured values, on a thread of the fake's own.
* :class:`FakeDAQmxLibrary`: stands in for the NI-DAQmx C library (``libnidaqmx.so``) behind
  ``nidaqmx._lib.lib_importer``: nidaqmx's real ``LibraryInterpreter`` calls these C entry
  points (DAQmxCreateTask, DAQmxCreateAIVoltageChan, DAQmxReadAnalogF64, DAQmxWriteAnalogF64...)
  with its ctypes arguments, exactly as it would call the driver.
"""

from __future__ import annotations

import ctypes
import socket
import struct
import threading
import time
from typing import Any

import numpy as np
from LabJackPython import setChecksum  # type: ignore[import-untyped]

AIN_SLOPE = 0.000077503  # gain-1 unipolar slope, V/bit (LabJackPython's default constants)
AIN_OFFSET = -0.012
DAC_SLOPE = 842.59
DAC_OFFSET = 0.0


class FakeUE9Server:
    """A UE9 on the loopback network: pots as AIN volts, DAC volts recorded."""

    def __init__(self, host: str = "127.0.0.1") -> None:
        self.host = host
        self.ain = [2.5] * 14
        self.dac_volts = [float("nan"), float("nan")]
        self.dac_enabled = [False, False]
        self.dac_log: list[tuple[float, float]] = []
        self.feedbacks = 0
        self.control_config_writes: list[list[int]] = []
        self.powerup_dac = [0, 0]
        self.powerup_enabled = [False, False]
        self.fail = False
        self.watchdog_writes: list[list[int]] = []  # WatchdogConfig packets received
        self.watchdog = [0] * 9  # options, period lo/hi, DIOA, DIOB, DAC0 lo/hi, DAC1 lo/hi
        self.watchdog_second = 1.0  # wall seconds per watchdog tick
        self.watchdog_trips = 0
        self.watchdog_trip_after: list[float] = []  # wall s since the last Control packet, per trip
        self.last_control = time.monotonic()
        self._socks = []
        for port in (52360, 52361):
            s = socket.socket()
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            s.bind((host, port))
            s.listen(4)
            self._socks.append(s)
        self._stop = False
        self._threads = [threading.Thread(target=self._accept, args=(s, i == 0), daemon=True)
                         for i, s in enumerate(self._socks)]
        self._threads.append(threading.Thread(target=self._watchdog_loop, daemon=True))
        for t in self._threads:
            t.start()

    def _watchdog_loop(self) -> None:
        while not self._stop:
            time.sleep(0.005)
            opts, period = self.watchdog[0], self.watchdog[1] | (self.watchdog[2] << 8)
            silent = time.monotonic() - self.last_control
            if opts and silent >= period * self.watchdog_second:
                for i, lo in enumerate((5, 7)):
                    if opts & (1 << i):
                        hi = self.watchdog[lo + 1]
                        self.dac_volts[i] = ((self.watchdog[lo] | ((hi & 0xF) << 8)) - DAC_OFFSET) / DAC_SLOPE
                        self.dac_enabled[i] = bool(hi & 0x80)
                self.watchdog_trips += 1
                self.watchdog_trip_after.append(silent)
                self.last_control = time.monotonic()  # the timer restarts after acting

    def close(self) -> None:
        self._stop = True
        for s in self._socks:
            s.close()

    def _accept(self, srv: socket.socket, data_port: bool) -> None:
        while not self._stop:
            try:
                conn, _ = srv.accept()
            except OSError:
                return
            if data_port:
                threading.Thread(target=self._serve, args=(conn,), daemon=True).start()

    def _serve(self, conn: socket.socket) -> None:
        with conn:
            while not self._stop:
                try:
                    pkt = list(conn.recv(256))
                except OSError:
                    return
                if not pkt:
                    return
                if self.fail:
                    return  # the device stops answering
                resp = self._respond(pkt)
                if resp is not None:
                    conn.sendall(bytes(resp))

    def _respond(self, p: list[int]) -> list[int] | None:
        if p[1] == 0xF8:
            self.last_control = time.monotonic()
        if p[1] == 0xF8 and p[3] == 0x09:  # WatchdogConfig (write) / WatchdogRead
            if p[2] == 0x05:
                if len(p) != 16 or setChecksum(list(p)) != p:
                    raise AssertionError(f"bad WatchdogConfig packet {p}")
                self.watchdog_writes.append(p)
                self.watchdog = [p[7], *p[8:16]]
                r = [0] * 8
                r[1], r[2], r[3], r[7] = 0xF8, 0x01, 0x09, self.watchdog[0]
                return setChecksum(r)
            r = [0] * 16
            r[1], r[2], r[3] = 0xF8, 0x05, 0x09
            r[7:16] = self.watchdog
            return setChecksum(r)
        if p[1] == 0x78 and p[2] == 0x10:  # CommConfig
            r = [0] * 38
            r[1], r[2], r[3] = 0x78, 0x10, 0x01
            r[8] = 1
            r[10:14] = [1, 0, 0, 127]
            r[28:34] = [0x10, 0x20, 0x30, 0x40, 0x50, 0x60]
            r[34:38] = [0, 2, 47, 1]
            return setChecksum(r)
        if p[1] == 0xF8 and p[3] == 0x08:  # ControlConfig
            if p[6] & 0x04:
                self.control_config_writes.append(p)
                self.powerup_dac = [p[14] | ((p[15] & 0xF) << 8), p[16] | ((p[17] & 0xF) << 8)]
                self.powerup_enabled = [bool(p[15] & 0x80), bool(p[17] & 0x80)]
            r = [0] * 24
            r[1], r[2], r[3] = 0xF8, 0x09, 0x08
            r[9], r[10], r[11], r[12] = 97, 1, 12, 1
            r[13] = 0  # not hi-res
            r[20] = self.powerup_dac[0] & 0xFF
            r[21] = ((self.powerup_dac[0] >> 8) & 0xF) | (0x80 if self.powerup_enabled[0] else 0)
            r[22] = self.powerup_dac[1] & 0xFF
            r[23] = ((self.powerup_dac[1] >> 8) & 0xF) | (0x80 if self.powerup_enabled[1] else 0)
            return setChecksum(r)
        if p[1] == 0xF8 and p[3] == 0x2A:  # ReadMem: calibration blocks
            r = [0] * 136
            r[1], r[2], r[3] = 0xF8, 0x41, 0x2A
            block = p[7]
            data = b""
            if block == 0:
                for _ in range(4):
                    data += _fixed(AIN_SLOPE) + _fixed(AIN_OFFSET)
            elif block == 1:
                data = _fixed(0.00015629) + _fixed(-5.176)
            elif block == 2:
                data = _fixed(DAC_SLOPE) + _fixed(DAC_OFFSET) + _fixed(DAC_SLOPE) + _fixed(DAC_OFFSET) \
                    + _fixed(0.012968)
            r[8:8 + len(data)] = list(data)
            return setChecksum(r)
        if p[1] == 0xF8 and p[2] == 0x0E and p[3] == 0x00:  # Feedback
            self.feedbacks += 1
            for i, (lo, hi) in enumerate(((16, 17), (18, 19))):
                if p[hi] & 0x40:  # update
                    bits = p[lo] | ((p[hi] & 0xF) << 8)
                    self.dac_enabled[i] = bool(p[hi] & 0x80)
                    self.dac_volts[i] = (bits - DAC_OFFSET) / DAC_SLOPE
            self.dac_log.append((self.dac_volts[0], self.dac_volts[1]))
            mask = p[20] | (p[21] << 8)
            r = [0] * 64
            r[1], r[2], r[3] = 0xF8, 0x1D, 0x00
            for i in range(14):
                bits = 0
                if mask & (1 << i):
                    bits = round((self.ain[i] - AIN_OFFSET) / AIN_SLOPE)
                    bits = max(0, min(65535, bits))
                r[12 + 2 * i:14 + 2 * i] = list(struct.pack("<H", bits))
            return setChecksum(r)
        return None


def _fixed(x: float) -> bytes:
    """Encode x in the UE9's signed 32.32 fixed-point calibration format (LabJackPython.toDouble inverse)."""
    whole = int(np.floor(x))
    frac = round((x - whole) * 2**32) & 0xFFFFFFFF
    return struct.pack("<Ii", frac, whole)


class FakeDAQmxLibrary:
    """The NI-DAQmx C API entry points nidaqmx's LibraryInterpreter calls, for one USB-6212."""

    def __init__(self, device: str = "Dev1") -> None:
        self.device = device
        self.ai = [0.0] * 16
        self.ao = [0.0, 0.0]
        self.ao_log: list[list[float]] = []
        self.tasks: dict[int, dict[str, Any]] = {}
        self.next = 1
        self.calls: list[str] = []
        self.fail_read = False
        self.last_error = ""

    def __getattr__(self, name: str) -> Any:
        impl = getattr(type(self), "_" + name, None)
        if impl is None:
            raise AttributeError(name)

        def cfunc(*args: Any) -> int:
            self.calls.append(name)
            return impl(self, *args)
        cfunc.argtypes = None  # type: ignore[attr-defined]
        object.__setattr__(self, name, cfunc)
        return cfunc

    @staticmethod
    def _ref(arg: Any) -> Any:
        return arg._obj if hasattr(arg, "_obj") else arg

    def _err(self, msg: str, code: int) -> int:
        self.last_error = msg
        return code

    def _DAQmxCreateTask(self, name: Any, handle_ref: Any) -> int:
        h = self.next
        self.next += 1
        self.tasks[h] = {"name": name, "ai": [], "ao": []}
        self._ref(handle_ref).value = h
        return 0

    def _task(self, handle: Any) -> dict[str, Any]:
        return self.tasks[int(handle.value if hasattr(handle, "value") else handle)]

    def _chan(self, kind: str, handle: Any, phys: Any) -> int:
        phys = phys.decode() if isinstance(phys, bytes) else str(phys)
        dev, _, ch = phys.partition("/")
        if dev != self.device or not ch.startswith(kind):
            return self._err(f"Device identifier is invalid: {phys}", -200220)
        self._task(handle)[kind].append(int(ch[len(kind):]))
        return 0

    def _DAQmxCreateAIVoltageChan(self, handle: Any, phys: Any, *rest: Any) -> int:
        return self._chan("ai", handle, phys)

    def _DAQmxCreateAOVoltageChan(self, handle: Any, phys: Any, *rest: Any) -> int:
        return self._chan("ao", handle, phys)

    def _DAQmxGetTaskNumChans(self, handle: Any, ref: Any) -> int:
        t = self._task(handle)
        self._ref(ref).value = len(t["ai"]) + len(t["ao"])
        return 0

    def _DAQmxGetReadNumChans(self, handle: Any, ref: Any) -> int:
        self._ref(ref).value = len(self._task(handle)["ai"])
        return 0

    def _DAQmxGetWriteNumChans(self, handle: Any, ref: Any) -> int:
        self._ref(ref).value = len(self._task(handle)["ao"])
        return 0

    def _DAQmxReadAnalogF64(self, handle: Any, nsamp: Any, timeout: Any, fill: Any, array: np.ndarray,
                            size: Any, read_ref: Any, reserved: Any) -> int:
        if self.fail_read:
            return self._err("The device was removed (USB)", -50405)
        chans = self._task(handle)["ai"]
        array[:len(chans)] = [self.ai[c] for c in chans]
        self._ref(read_ref).value = 1
        return 0

    def _DAQmxWriteAnalogF64(self, handle: Any, nsamp: Any, auto_start: Any, timeout: Any, layout: Any,
                             array: np.ndarray, written_ref: Any, reserved: Any) -> int:
        chans = self._task(handle)["ao"]
        for c, v in zip(chans, np.asarray(array).ravel()):
            self.ao[c] = float(v)
        self.ao_log.append(list(self.ao))
        if written_ref is not None:
            self._ref(written_ref).value = 1
        return 0

    def _DAQmxWriteAnalogScalarF64(self, handle: Any, auto_start: Any, timeout: Any, value: Any,
                                   reserved: Any) -> int:
        chans = self._task(handle)["ao"]
        self.ao[chans[0]] = float(value)
        self.ao_log.append(list(self.ao))
        return 0

    def _DAQmxGetSystemInfoAttribute(self, attribute: Any, ref: Any, *rest: Any) -> int:
        versions = {0x1272: 2025, 0x1923: 1, 0x2F22: 0}  # major, minor, update of the "driver"
        self._ref(ref).value = versions.get(int(attribute), 0)
        return 0

    def _string_out(self, text: str, buf: Any, size: Any) -> int:
        data = text.encode()
        if not size:
            return len(data) + 1
        ctypes.memmove(buf, data + b"\0", min(len(data) + 1, int(size)))
        return 0

    def _DAQmxGetTaskAttribute(self, handle: Any, attribute: Any, ref: Any, *size: Any) -> int:
        t = self._task(handle)
        attr = int(attribute)
        names = [f"{self.device}/ai{c}" for c in t["ai"]] + [f"{self.device}/ao{c}" for c in t["ao"]]
        if attr == 0x1276:  # name
            return self._string_out(str(t["name"]), ref, size[0] if size else 0)
        if attr == 0x1273:  # channel names
            return self._string_out(", ".join(names), ref, size[0] if size else 0)
        if attr == 0x230E:  # devices
            return self._string_out(self.device, ref, size[0] if size else 0)
        if attr == 0x2181:  # number of channels
            self._ref(ref).value = len(names)
            return 0
        if attr == 0x29BA:  # number of devices
            self._ref(ref).value = 1
            return 0
        return self._err(f"attribute {attr:#x} not emulated", -200197)

    def _DAQmxGetReadAttribute(self, handle: Any, attribute: Any, ref: Any, *size: Any) -> int:
        t = self._task(handle)
        if int(attribute) == 0x1823:  # channels to read
            text = ", ".join(f"{self.device}/ai{c}" for c in t["ai"])
            return self._string_out(text, ref, size[0] if size else 0)
        return self._err(f"read attribute {int(attribute):#x} not emulated", -200197)

    def _DAQmxGetChanAttribute(self, handle: Any, channel: Any, attribute: Any, ref: Any, *size: Any) -> int:
        name = channel.decode() if isinstance(channel, bytes) else str(channel)
        attr = int(attribute)
        if attr == 0x187F:  # channel type
            self._ref(ref).value = 10100 if "/ai" in name else 10102
            return 0
        if attr == 0x0695:  # AI measurement type: voltage
            self._ref(ref).value = 10322
            return 0
        return self._err(f"channel attribute {attr:#x} not emulated", -200197)

    def _DAQmxStartTask(self, handle: Any) -> int:
        return 0

    def _DAQmxStopTask(self, handle: Any) -> int:
        return 0

    def _DAQmxClearTask(self, handle: Any) -> int:
        self.tasks.pop(int(handle.value if hasattr(handle, "value") else handle), None)
        return 0

    def _DAQmxTaskControl(self, handle: Any, action: Any) -> int:
        return 0

    def _DAQmxGetExtendedErrorInfo(self, buf: Any, size: Any) -> int:
        msg = self.last_error.encode()
        if not size:
            return len(msg) + 1
        ctypes.memmove(buf, msg + b"\0", min(len(msg) + 1, int(size)))
        return 0

    def _DAQmxGetErrorString(self, code: Any, buf: Any, size: Any) -> int:
        return self._DAQmxGetExtendedErrorInfo(buf, size)
