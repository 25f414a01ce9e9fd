"""``ros2 topic hz``'s rate statistics over a window of arrival times."""

from __future__ import annotations

import math


class HzStats:
    """``ros2 topic hz``'s statistics: intervals between arrivals over a window of messages."""

    def __init__(self, window: int = 10000) -> None:
        """Keep at most ``window`` intervals (the oldest are dropped)."""
        self.window = window
        self.last: int | None = None
        self.times: list[int] = []

    def add(self, t_ns: int) -> None:
        """Record an arrival at ``t_ns`` (ns); a time going backwards restarts the statistics."""
        if self.last is None or t_ns < self.last:
            self.times = []
        else:
            self.times.append(t_ns - self.last)
            if len(self.times) > self.window:
                self.times.pop(0)
        self.last = t_ns

    def stats(self) -> tuple[float, float, float, float, int] | None:
        """(rate Hz, min s, max s, std dev s, window) or None before two arrivals."""
        n = len(self.times)
        if n == 0:
            return None
        mean = sum(self.times) / n
        rate = 1e9 / mean if mean > 0 else 0.0
        std = math.sqrt(sum((x - mean) ** 2 for x in self.times) / n)
        return rate, min(self.times) * 1e-9, max(self.times) * 1e-9, std * 1e-9, n

    def text(self) -> str | None:
        """Return the two lines ros2cli prints (``average rate: ...`` and the tab-indented details)."""
        s = self.stats()
        if s is None:
            return None
        rate, lo, hi, std, n = s
        return f"average rate: {rate:.3f}\n\tmin: {lo:.3f}s max: {hi:.3f}s std dev: {std:.5f}s window: {n}"
