"""NI USB-6212 board through ``nidaqmx`` (optional extra): on-demand AI read and AO write.

Hardware-timed single point is not available on USB devices (docs/DESIGN.md section 6), so each
sample does one software-timed read of the pot channels and one write of the two AO channels
(+-10 V). Without the NI-DAQmx runtime ``nidaqmx`` imports but ``nidaqmx.Task()`` raises
``DaqNotFoundError``; a missing device raises ``DaqError`` at channel creation.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Sequence
from typing import Any

from .backend import BackendConfigError, BackendIOError, BackendUnavailable

DAQMX_HINT = ("install the NI-DAQmx runtime (Linux: `python -m nidaqmx installdriver` or "
              "https://www.ni.com/en/support/downloads/drivers/download.ni-daq-mx.html)")
AO_RANGE = (-10.0, 10.0)


def import_nidaqmx() -> Any:
    """Import nidaqmx or raise BackendUnavailable naming the package."""
    try:
        import nidaqmx
    except ImportError as exc:
        raise BackendUnavailable(f"nidaqmx is not installed ({exc}): pip install nidaqmx==1.7.0") from None
    return nidaqmx


class NIDAQmxBoard:
    """AI reads and AO writes of one NI USB-6212 (device name e.g. ``Dev1``)."""

    name = "nidaqmx"

    def __init__(self, device: str = "Dev1", ai_channels: Sequence[int] = (0, 1, 2, 3),
                 ao_channels: Sequence[int] = (0, 1), neutral_volts: Sequence[float] = (0.0, 0.0)) -> None:
        """Channels are numbers (``Dev1/ai0``...); ``neutral_volts`` per AO channel."""
        if len(neutral_volts) != len(ao_channels):
            raise BackendConfigError(
                f"nidaqmx: need one neutral level per AO channel, got {list(neutral_volts)}")
        if any(not (AO_RANGE[0] <= v <= AO_RANGE[1]) for v in neutral_volts):
            raise BackendConfigError(
                f"nidaqmx: neutral volts must lie in {AO_RANGE}, got {list(neutral_volts)}")
        if any(not 0 <= c <= 15 for c in ai_channels) or any(c not in (0, 1) for c in ao_channels):
            raise BackendConfigError(
                f"nidaqmx: AI 0..15 and AO 0..1, got {list(ai_channels)} / {list(ao_channels)}")
        self.device = device
        self.ai_channels = sorted(set(int(c) for c in ai_channels))
        self.ao_channels = sorted(set(int(c) for c in ao_channels))
        self.neutral_volts = {c: float(v) for c, v in zip(ao_channels, neutral_volts)}
        self.values = dict(self.neutral_volts)
        self.ai_task: Any = None
        self.ao_task: Any = None

    def open(self) -> None:
        """Create the AI and AO tasks and write neutral."""
        nidaqmx = import_nidaqmx()
        from nidaqmx.constants import TerminalConfiguration
        from nidaqmx.errors import DaqError, DaqNotFoundError, DaqNotSupportedError

        try:
            self.ai_task = nidaqmx.Task("armlab_ai")
            self.ao_task = nidaqmx.Task("armlab_ao")
            for c in self.ai_channels:
                self.ai_task.ai_channels.add_ai_voltage_chan(
                    f"{self.device}/ai{c}", terminal_config=TerminalConfiguration.RSE,
                    min_val=0.0, max_val=5.0)
            for c in self.ao_channels:
                self.ao_task.ao_channels.add_ao_voltage_chan(
                    f"{self.device}/ao{c}", min_val=AO_RANGE[0], max_val=AO_RANGE[1])
            self._write(self.neutral_volts)
        except (DaqNotFoundError, DaqNotSupportedError) as exc:
            self._clear()
            raise BackendUnavailable(f"NI-DAQmx: the runtime is missing ({exc}); {DAQMX_HINT}") from None
        except DaqError as exc:
            self._clear()
            raise BackendUnavailable(
                f"NI-DAQmx: cannot use device {self.device!r} (error {exc.error_code}: {exc}); "
                "connect the USB-6212 and check its name in NI MAX / nilsdev") from None

    def _clear(self) -> None:
        for task in (self.ai_task, self.ao_task):
            if task is not None:
                with contextlib.suppress(Exception):
                    task.close()
        self.ai_task = self.ao_task = None

    def _write(self, volts: dict[int, float]) -> None:
        self.values.update(volts)
        data = [self.values[c] for c in self.ao_channels]
        self.ao_task.write(data if len(data) > 1 else data[0], auto_start=True)

    def read_ai(self) -> dict[int, float]:
        """One on-demand read of every AI channel."""
        if self.ai_task is None:
            raise BackendIOError("NI-DAQmx board is not open")
        try:
            data = self.ai_task.read()
        except Exception as exc:
            raise BackendIOError(f"NI-DAQmx read failed: {exc}") from None
        vals = list(data) if isinstance(data, (list, tuple)) else [data]
        if len(vals) != len(self.ai_channels) or not all(math.isfinite(float(v)) for v in vals):
            raise BackendIOError(f"NI-DAQmx read returned {vals!r}")
        return {c: float(v) for c, v in zip(self.ai_channels, vals)}

    def set_ao(self, volts: dict[int, float]) -> None:
        """On-demand write of the AO channels."""
        if self.ao_task is None:
            raise BackendIOError("NI-DAQmx board is not open")
        clipped = {c: min(max(float(v), AO_RANGE[0]), AO_RANGE[1]) for c, v in volts.items()}
        try:
            self._write(clipped)
        except Exception as exc:
            raise BackendIOError(f"NI-DAQmx write failed: {exc}") from None

    def neutral(self) -> None:
        """AO to neutral now."""
        if self.ao_task is not None:
            self.set_ao(self.neutral_volts)

    def close(self) -> None:
        """Neutral, then release the tasks."""
        try:
            self.neutral()
        finally:
            self._clear()
