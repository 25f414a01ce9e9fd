"""Time-indexed buffers of stamped stream samples, taken by the bridge at their sample (no ROS).

The runtime protocol (docs/DESIGN.md section 7): every stream sample (a reference, a model's
feedforward, a direct command) is stamped with the time t_k of the bridge sample at which it
applies and arrives *ahead* of it. The bridge keeps one :class:`StreamBuffer` per stream and, at
sample k, takes the sample whose stamp lies in the window

    t_k - max_age  <=  stamp  <  t_k + T/2

without waiting for anybody. Rules (each refusal is counted, none raises):

* ``stale``: stamped before the floor (the sample at which the bridge last changed state:
  activation, deactivation, e-stop, reset, watchdog trip), or at or before the last sample taken:
  a sample replayed from an old bag or held back in a queue never drives the arm;
* ``late``: arrived when its window had already passed (it can never be applied);
* ``full``: the buffer already holds :data:`CAPACITY` samples (a flood cannot grow memory);
* a second sample with the same stamp replaces the first (the newest word wins).

Samples older than the window are discarded when a sample is taken (``late`` too: they arrived in
time but their sample came first, e.g. in lockstep after a timeout).
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass

#: the most samples one stream may hold ahead of the bridge (40 s at 25 Hz, 4 s at 1 kHz)
CAPACITY = 4096


@dataclass
class StreamCounts:
    """What happened to a stream's samples (reported in /arm/status)."""

    received: int = 0
    taken: int = 0
    stale: int = 0
    late: int = 0
    full: int = 0


class StreamBuffer:
    """The buffered samples of one stream, ordered by stamp (ns)."""

    def __init__(self, name: str, capacity: int = CAPACITY) -> None:
        """Start empty."""
        self.name = name
        self.capacity = int(capacity)
        self._stamps: list[int] = []
        self._values: dict[int, tuple[float, ...]] = {}
        self.last_taken_ns = -1
        self.counts = StreamCounts()

    def __len__(self) -> int:
        """Return the number of buffered samples."""
        return len(self._stamps)

    def put(self, stamp_ns: int, values: tuple[float, ...], earliest_ns: int, floor_ns: int) -> str:
        """Buffer one sample; return '' if kept, else the refusal (``stale``, ``late``, ``full``).

        ``earliest_ns``: the start of the current sample's window (older samples can never apply);
        ``floor_ns``: the bridge's floor (samples stamped before it are stale).
        """
        self.counts.received += 1
        stamp = int(stamp_ns)
        if stamp < floor_ns or stamp <= self.last_taken_ns:
            self.counts.stale += 1
            return "stale"
        if stamp < earliest_ns:
            self.counts.late += 1
            return "late"
        if stamp not in self._values:
            if len(self._stamps) >= self.capacity:
                self.counts.full += 1
                return "full"
            bisect.insort(self._stamps, stamp)
        self._values[stamp] = values
        return ""

    def has(self, lo_ns: int, hi_ns: int) -> bool:
        """Tell whether a sample stamped in [lo_ns, hi_ns) is buffered."""
        i = bisect.bisect_left(self._stamps, lo_ns)
        return i < len(self._stamps) and self._stamps[i] < hi_ns

    def earliest(self) -> int | None:
        """Return the earliest buffered stamp, if any."""
        return self._stamps[0] if self._stamps else None

    def take(self, lo_ns: int, hi_ns: int) -> tuple[int, tuple[float, ...]] | None:
        """Remove every sample stamped before ``hi_ns``; return the newest in [lo_ns, hi_ns), if any."""
        n = bisect.bisect_left(self._stamps, hi_ns)
        if n == 0:
            return None
        gone = self._stamps[:n]
        del self._stamps[:n]
        values = [self._values.pop(s) for s in gone]
        if gone[-1] >= lo_ns:
            self.counts.late += n - 1
            self.counts.taken += 1
            self.last_taken_ns = gone[-1]
            return gone[-1], values[-1]
        self.counts.late += n
        return None

    def clear(self) -> int:
        """Forget every buffered sample (a state change); return how many were dropped."""
        n = len(self._stamps)
        self._stamps.clear()
        self._values.clear()
        return n
