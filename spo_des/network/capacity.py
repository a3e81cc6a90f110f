"""Link capacity: how long a packet waits for and occupies the bottleneck.

Both servers are queues computed at send time. A retransmission books the server at
a future instant, so the queue is kept as a calendar rather than one "busy until"
time: a packet sent later but arriving earlier fills the gap before that booking
(as it would in a real FIFO), instead of queueing behind a packet not yet there.
"""

from __future__ import annotations

from bisect import bisect_left, insort
from typing import Protocol

from spo_des.units import US_PER_MS

MAHIMAHI_OPPORTUNITY_BYTES = 1500


class Server(Protocol):
    def serve(self, arrival_us: int, size_bytes: int) -> int: ...
    def forget_before(self, t_us: int) -> None: ...


class InfiniteServer:
    """No bottleneck: a packet leaves the moment it arrives."""

    def serve(self, arrival_us: int, size_bytes: int) -> int:
        return arrival_us

    def forget_before(self, t_us: int) -> None:
        return None


class RateServer:
    """Serialization at a fixed rate: ``bytes·8 / bandwidth``, one packet at a time."""

    def __init__(self, bandwidth_mbps: float, after: RateServer | None = None) -> None:
        """``after``: a server whose queue this one continues (a bandwidth change)."""
        self.bandwidth_mbps = bandwidth_mbps
        # (start_us, end_us), sorted; shared with ``after`` so both book one calendar.
        self._booked: list[tuple[float, float]] = [] if after is None else after._booked

    def serve(self, arrival_us: int, size_bytes: int) -> int:
        """The time (µs) the last bit leaves, for a packet reaching the queue at arrival."""
        duration = size_bytes * 8.0 / self.bandwidth_mbps  # bit / (Mbit/s) = µs
        start = float(arrival_us)
        for booked_start, booked_end in self._booked:
            if booked_end <= start:
                continue
            if booked_start >= start + duration:
                break
            start = booked_end
        insort(self._booked, (start, start + duration))
        return round(start + duration)

    def forget_before(self, t_us: int) -> None:
        """Drop bookings that end before t: no later packet can arrive before t."""
        keep = 0
        while keep < len(self._booked) and self._booked[keep][1] <= t_us:
            keep += 1
        del self._booked[:keep]


class TraceServer:
    """Mahimahi-style capacity: 1500-byte delivery opportunities at the trace's ms.

    Accounting is per byte: an opportunity carries the next bytes waiting, possibly
    the tails and heads of several packets; a packet leaves at the opportunity that
    carries its last byte; bytes of an opportunity with nothing waiting are wasted.
    The trace repeats with period = its last timestamp.
    """

    def __init__(self, stamps_ms: list[int]) -> None:
        self._stamps_us = [stamp * US_PER_MS for stamp in stamps_ms]
        self._period_us = self._stamps_us[-1]
        self._used: dict[int, int] = {}  # opportunity index → bytes already booked
        self._full: dict[int, int] = {}  # full opportunity → a later one to try next

    def opportunity_us(self, index: int) -> int:
        cycle, slot = divmod(index, len(self._stamps_us))
        return cycle * self._period_us + self._stamps_us[slot]

    def first_at_or_after(self, t_us: int) -> int:
        """Index of the first opportunity at time ≥ t."""
        cycle, offset = divmod(t_us, self._period_us)
        if offset == 0 and cycle > 0:
            # The previous cycle's last opportunity falls exactly on t.
            cycle, offset = cycle - 1, self._period_us
        slot = bisect_left(self._stamps_us, offset)
        return cycle * len(self._stamps_us) + slot

    def serve(self, arrival_us: int, size_bytes: int) -> int:
        index = self.first_at_or_after(arrival_us)
        remaining = max(size_bytes, 1)
        while True:
            index = self._next_open(index)
            take = min(MAHIMAHI_OPPORTUNITY_BYTES - self._used.get(index, 0), remaining)
            self._used[index] = self._used.get(index, 0) + take
            remaining -= take
            if self._used[index] == MAHIMAHI_OPPORTUNITY_BYTES:
                self._full[index] = index + 1
            if remaining == 0:
                return self.opportunity_us(index)
            index += 1

    def _next_open(self, index: int) -> int:
        """The first opportunity at or after index with bytes left (skipping full runs)."""
        path = []
        while index in self._full:
            path.append(index)
            index = self._full[index]
        for full in path:
            self._full[full] = index
        return index

    def forget_before(self, t_us: int) -> None:
        floor = self.first_at_or_after(t_us)
        if len(self._used) > 1024:
            self._used = {i: used for i, used in self._used.items() if i >= floor}
            self._full = {i: nxt for i, nxt in self._full.items() if i >= floor}
