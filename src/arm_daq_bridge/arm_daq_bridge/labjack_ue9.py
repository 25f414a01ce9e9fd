"""LabJack UE9 board through LabJackPython's ``ue9`` module (optional extra ``LabJackPython``).

One ``UE9.feedback()`` round trip per sample reads AIN0-3 (the pots) plus the pot-supply
channel and sets both DACs (docs/DESIGN.md section 6: ~2-4 ms). The DAC values sent in that round
trip are the ones given to :meth:`UE9Board.set_ao` in the previous cycle, so a written output
reaches the motors at the next sample's round trip (one sample of transport delay, the price of
one round trip per sample); ``immediate_writes`` trades a second round trip per sample for no
delay (as the USB-6212's on-demand writes); :meth:`UE9Board.neutral` does its own round trip.
DACs are always sent with ``DACnEnabled`` (a disabled DAC floats). On open the power-up
defaults of both DACs (``controlConfig``) are set to the neutral levels if they differ, and the
outputs go neutral before anything else.

Device-side watchdog (UE9 user's guide section 5.3.13, ``UE9.watchdogConfig``): a SIGKILLed or
hung bridge cannot neutralise anything, so :meth:`UE9Board.open` arms the UE9's own watchdog to
set both DACs to their neutral levels when no Control command has arrived for
``watchdog_timeout`` seconds. Its timer is reset by *any* incoming Control command and the
per-sample ``feedback()`` is one, so no extra traffic is needed (non-strict mode; strict mode
would need a ``WatchdogClear`` per period). The timer ticks at about 1 Hz, so the timeout is a
whole number of seconds, 1..65535 (``0`` disables it, with a warning): a last line of defence
after the bridge's own 2-sample command watchdog, not a replacement for it. The settings live in
the UE9's flash (rated >= 20000 writes), so open() writes them only if they differ from what
``watchdogRead`` reports, and verifies them by reading back; close() disarms it after the
outputs went neutral (two flash writes per session).

Ethernet always passes ``ipAddress`` (LabJackPython's broadcast fallback crashes on Python 3);
USB needs the Exodriver (``liblabjackusb``): without it LabJackPython imports but cannot open.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from typing import Any

from .backend import BackendConfigError, BackendIOError, BackendUnavailable

EXODRIVER_HINT = ("install the Exodriver (liblabjackusb, https://labjack.com/pages/support?doc=/"
                  "software-driver/installer-downloads/exodriver/) and connect the UE9 by USB, "
                  "or set labjack_ip to use Ethernet")
DAC_MAX_VOLTS = 4.86
WATCHDOG_KEY = "labjack_watchdog_timeout"
WATCHDOG_MIN_S = 1       # the UE9 watchdog counts at ~1 Hz: TimeoutPeriod 1..65535
WATCHDOG_MAX_S = 65535
WATCHDOG_DEFAULT_S = 1
_DAC_OPTIONS = 0x03      # WatchdogOptions bits 0, 1: update DAC0, DAC1 on timeout

log = logging.getLogger(__name__)


def check_watchdog_timeout(value: Any, key: str = WATCHDOG_KEY) -> int:
    """Validate a UE9 watchdog timeout in seconds: 0 (off) or a whole number 1..65535."""
    ok = not isinstance(value, bool) and isinstance(value, (int, float)) and math.isfinite(value)
    if ok and float(value).is_integer() and (value == 0 or WATCHDOG_MIN_S <= value <= WATCHDOG_MAX_S):
        return int(value)
    raise BackendConfigError(
        f"{key}: must be 0 (disabled) or a whole number of seconds {WATCHDOG_MIN_S}..{WATCHDOG_MAX_S} "
        f"(the UE9 watchdog ticks at about 1 Hz), got {value!r}")


def import_ue9() -> Any:
    """Import LabJackPython's ue9 module or raise BackendUnavailable naming the package."""
    try:
        import ue9
    except ImportError as exc:
        raise BackendUnavailable(
            f"LabJackPython is not installed ({exc}): pip install LabJackPython==2.3.0") from None
    return ue9


class UE9Board:
    """AIN reads and DAC writes of one UE9."""

    name = "labjack_ue9"

    def __init__(self, ip_address: str = "", neutral_volts: Sequence[float] = (0.0, 0.0),
                 ai_channels: Sequence[int] = (0, 1, 2, 3), resolution: int = 12,
                 immediate_writes: bool = False, watchdog_timeout: Any = WATCHDOG_DEFAULT_S) -> None:
        """``neutral_volts`` stop the motors; ``immediate_writes`` spends a second round trip per write.

        ``watchdog_timeout`` (s, 0 = off): the UE9 sets the DACs to ``neutral_volts`` after that long
        without a command from the bridge.
        """
        if len(neutral_volts) != 2 or any(not (0.0 <= v <= DAC_MAX_VOLTS) for v in neutral_volts):
            raise BackendConfigError(f"labjack_ue9: neutral DAC volts must be two values in "
                                     f"[0, {DAC_MAX_VOLTS}], got {list(neutral_volts)}")
        if any(not (0 <= c <= 13) for c in ai_channels):
            raise BackendConfigError(f"labjack_ue9: AI channels must be 0..13, got {list(ai_channels)}")
        self.ip = ip_address
        self.neutral_volts = [float(v) for v in neutral_volts]
        self.ai_channels = sorted(set(int(c) for c in ai_channels))
        self.resolution = int(resolution)
        self.immediate_writes = bool(immediate_writes)
        self.watchdog_timeout = check_watchdog_timeout(watchdog_timeout)
        self.watchdog_armed = False
        self.pending = list(self.neutral_volts)
        self.dev: Any = None
        self.last_feedback: dict[str, Any] = {}

    def open(self) -> None:
        """Open by Ethernet (ip given) or USB; set DAC power-up defaults and outputs neutral."""
        ue9 = import_ue9()
        try:
            if self.ip:
                dev = ue9.UE9(ethernet=True, ipAddress=self.ip)
            else:
                dev = ue9.UE9()
        except AttributeError as exc:  # staticLib is None: no Exodriver
            raise BackendUnavailable(
                f"LabJack UE9: the Exodriver is missing ({exc}); {EXODRIVER_HINT}") from None
        except Exception as exc:
            where = f"at {self.ip}" if self.ip else "on USB"
            raise BackendUnavailable(
                f"LabJack UE9: no device {where} ({type(exc).__name__}: {exc}); connect the UE9 "
                "and check its address" + ("" if self.ip else f", or {EXODRIVER_HINT}")) from None
        self.dev = dev
        try:
            self.pending = list(self.neutral_volts)
            self._feedback()
            bits = [dev.voltageToDACBits(v, dacNumber=i) for i, v in enumerate(self.neutral_volts)]
            cfg = dev.controlConfig()
            # LabJackPython 2.3.0 reports the power-up DAC as (msb & 0xf) + lsb (it does not shift
            # the high nibble), so compare with that same expression of our bits.
            seen = [(b >> 8 & 0xF) + (b & 0xFF) for b in bits]
            if not (cfg.get("DAC0 Enabled") and cfg.get("DAC1 Enabled")
                    and cfg.get("DAC0") == seen[0] and cfg.get("DAC1") == seen[1]):
                dev.controlConfig(DAC0Enable=True, DAC0=bits[0], DAC1Enable=True, DAC1=bits[1])
            self._setup_watchdog(bits)
        except Exception as exc:
            self.close()
            raise BackendUnavailable(f"LabJack UE9: setup failed: {exc}") from None

    def _setup_watchdog(self, bits: Sequence[int]) -> None:
        """Arm the UE9 watchdog with the neutral DAC bits (or disarm it when the timeout is 0)."""
        dev = self.dev
        cur = dev.watchdogRead()
        armed = any(cur.get(k) for k in ("UpdateDAC0onTimeout", "UpdateDAC1onTimeout",
                                         "UpdateDigitalIOAonTimeout", "UpdateDigitalIOBonTimeout",
                                         "ResetControlOnTimeout", "ResetCommOnTimeout"))
        if self.watchdog_timeout == 0:
            log.warning("LabJack UE9: %s is 0, the device watchdog is off: a killed or hung bridge "
                        "leaves the DACs at their last value", WATCHDOG_KEY)
            if armed:
                dev.watchdogConfig()  # no options: disabled
            return
        want = {"UpdateDAC0onTimeout": True, "UpdateDAC1onTimeout": True,
                "UpdateDigitalIOAonTimeout": False, "UpdateDigitalIOBonTimeout": False,
                "ResetControlOnTimeout": False, "ResetCommOnTimeout": False,
                "TimeoutPeriod": self.watchdog_timeout,
                "DAC0": int(bits[0]) | 0x8000, "DAC1": int(bits[1]) | 0x8000}  # bit 15: enabled
        if any(cur.get(k) != v for k, v in want.items()):
            dev.watchdogConfig(UpdateDAC0onTimeout=True, UpdateDAC1onTimeout=True,
                               TimeoutPeriod=self.watchdog_timeout, DAC0Enabled=True, DAC0=int(bits[0]),
                               DAC1Enabled=True, DAC1=int(bits[1]))
            cur = dev.watchdogRead()
            bad = {k: cur.get(k) for k, v in want.items() if cur.get(k) != v}
            if bad:
                raise BackendIOError(f"watchdog settings did not take: read back {bad}")
        self.watchdog_armed = True

    def _feedback(self) -> dict[str, Any]:
        dev = self.dev
        if dev is None:
            raise BackendIOError("LabJack UE9 is not open")
        mask = 0
        for c in self.ai_channels:
            mask |= 1 << c
        b0 = dev.voltageToDACBits(self.pending[0], dacNumber=0)
        b1 = dev.voltageToDACBits(self.pending[1], dacNumber=1)
        try:
            res = dev.feedback(DAC0Update=True, DAC0Enabled=True, DAC0=b0, DAC1Update=True,
                               DAC1Enabled=True, DAC1=b1, AINMask=mask, Resolution=self.resolution)
        except Exception as exc:
            raise BackendIOError(f"LabJack UE9 feedback failed: {exc}") from None
        self.last_feedback = res
        return dict(res)

    def read_ai(self) -> dict[int, float]:
        """One round trip: send the pending DACs, return the AIN volts."""
        res = self._feedback()
        out = {}
        for c in self.ai_channels:
            v = float(res[f"AIN{c}"])
            if not math.isfinite(v):
                raise BackendIOError(f"LabJack UE9 AIN{c} returned {v}")
            out[c] = v
        return out

    def set_ao(self, volts: dict[int, float]) -> None:
        """DAC levels for the next round trip."""
        for ch, v in volts.items():
            if ch not in (0, 1):
                raise BackendConfigError(f"labjack_ue9: AO channel must be 0 or 1, got {ch}")
            self.pending[ch] = min(max(float(v), 0.0), DAC_MAX_VOLTS)
        if self.immediate_writes:
            self._feedback()

    def neutral(self) -> None:
        """Both DACs to neutral now (own round trip)."""
        self.pending = list(self.neutral_volts)
        if self.dev is not None:
            self._feedback()

    def close(self) -> None:
        """Neutral, then disarm the device watchdog, then close the handle.

        If the neutral write fails the watchdog stays armed: it will set the DACs neutral itself.
        """
        if self.dev is None:
            return
        try:
            self.neutral()
            if self.watchdog_armed:
                try:
                    self.dev.watchdogConfig()  # no options: disabled
                    self.watchdog_armed = False
                except Exception as exc:  # outputs are neutral already; the armed watchdog is harmless
                    log.warning("LabJack UE9: could not disarm the device watchdog: %s", exc)
        finally:
            dev = self.dev
            self.dev = None
            try:
                dev.close()
            finally:
                # LabJackPython registers close() at exit; a second close of a TCP device after its
                # handle is gone would call the (missing) Exodriver, so unregister it.
                import atexit

                atexit.unregister(dev.close)
