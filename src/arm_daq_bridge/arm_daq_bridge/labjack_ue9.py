"""LabJack UE9 board through LabJackPython's ``ue9`` module (optional extra ``LabJackPython``).

One ``UE9.feedback()`` round trip per sample reads AIN0-3 (the pots) plus the pot-supply
channel and sets both DACs (DESIGN.md section 6: ~2-4 ms). The DAC values sent in that round
trip are the ones given to :meth:`UE9Board.set_ao` in the previous cycle, so a written output
reaches the motors at the next sample's round trip (one sample of transport delay, the price of
one round trip per sample); ``immediate_writes`` trades a second round trip per sample for no
delay (as the USB-6212's on-demand writes); :meth:`UE9Board.neutral` does its own round trip.
DACs are always sent with ``DACnEnabled`` (a disabled DAC floats). On open the power-up
defaults of both DACs (``controlConfig``) are set to the neutral levels if they differ, and the
outputs go neutral before anything else.

Ethernet always passes ``ipAddress`` (LabJackPython's broadcast fallback crashes on Python 3);
USB needs the Exodriver (``liblabjackusb``): without it LabJackPython imports but cannot open.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from .backend import BackendConfigError, BackendIOError, BackendUnavailable

EXODRIVER_HINT = ("install the Exodriver (liblabjackusb, https://labjack.com/pages/support?doc=/"
                  "software-driver/installer-downloads/exodriver/) and connect the UE9 by USB, "
                  "or set labjack_ip to use Ethernet")
DAC_MAX_VOLTS = 4.86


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
                 immediate_writes: bool = False) -> None:
        """``neutral_volts`` stop the motors; ``immediate_writes`` spends a second round trip per write."""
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
        except Exception as exc:
            self.close()
            raise BackendUnavailable(f"LabJack UE9: setup failed: {exc}") from None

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
        """Neutral, then close the handle."""
        if self.dev is None:
            return
        try:
            self.neutral()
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
