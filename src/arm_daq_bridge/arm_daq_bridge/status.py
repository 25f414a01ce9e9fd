"""What the bridge reports on /arm/status (and /diagnostics): level, message and key/values.

:func:`status_report` turns the bridge's state and counters and the sample loop's timing into the
content of one ``diagnostic_msgs/DiagnosticStatus`` (the node builds the message): ``ERROR`` when
the backend is unavailable or after an e-stop, ``WARN`` in watchdog, else ``OK``. The keys are
read back by ``arm_supervisor.runio`` and the compare report (docs/DAQ.md lists them). This module
never imports rclpy.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

from .safety import State


def status_report(bridge: Any, state: State, counters: Any, reason: str, settings: Any,
                  periods_ms: Iterable[float], io_ms: Iterable[float], overruns: int, open_error: str,
                  extra: Mapping[str, str] | None = None) -> tuple[str, str, dict[str, str]]:
    """Return (level ``OK``/``WARN``/``ERROR``, message, values) of the bridge's status.

    ``state``, ``counters`` and ``reason`` are read under the node's lock; ``periods_ms`` and
    ``io_ms`` are the recent sample periods and I/O times (ms); ``extra`` is added to the values
    (the rig's name, seed and digest).
    """
    per = np.asarray(list(periods_ms), dtype=float)
    io = np.asarray(list(io_ms), dtype=float)
    if per.size == 0:
        per = np.zeros(1)
    if io.size == 0:
        io = np.zeros(1)
    if open_error:
        level, message = "ERROR", f"inactive: {open_error}"
    elif state == State.ESTOP:
        level, message = "ERROR", f"estop: {reason}"
    elif state == State.WATCHDOG:
        level, message = "WARN", f"watchdog: {reason}"
    else:
        level, message = "OK", state.value
    b, c = bridge, counters
    values = {
        "state": state.value, "reason": reason, "backend": b.backend.describe(),
        "timing": settings.timing, "rate_hz": f"{settings.rate:g}",
        "torque_constant": b.arm.torque_constant, "supply_voltage": f"{b.arm.supply_voltage:g}",
        "period_p99_ms": f"{np.percentile(per, 99):.3f}", "period_max_ms": f"{per.max():.3f}",
        "io_mean_ms": f"{io.mean():.3f}", "io_max_ms": f"{io.max():.3f}",
        "overruns": str(overruns), "samples": str(c.samples), "commands": str(c.commands),
        "bad_commands": str(c.bad_commands), "ignored_commands": str(c.ignored_commands),
        "stale_commands": str(c.stale_commands),
        "watchdog_misses": str(c.watchdog_misses), "late_samples": str(c.late_samples),
        "waiting_samples": str(c.waiting_samples),
        "control": b.controller.config.control, "feedforward": b.controller.config.feedforward,
        "buffered": ",".join(f"{n}:{len(buf)}" for n, buf in b.controller.streams.items()
                             if b.controller.uses(n)),
        "limit_clamps": str(c.limit_clamps),
        "io_errors": str(c.io_errors), "limits": ",".join(c.last_limits), "error": open_error,
    }
    values.update(extra or {})
    return level, message, values
