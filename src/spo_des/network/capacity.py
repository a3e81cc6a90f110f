"""Link capacity: how long a packet waits for and occupies the bottleneck.

Both servers are queues computed at send time. A retransmission books the server at
a future instant, so the queue is kept as a calendar rather than one "busy until"
time: a packet sent later but arriving earlier fills the gap before that booking
(as it would in a real FIFO), instead of queueing behind a packet not yet there.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

import numpy as np

from spo_des.core.units import US_PER_MS
from spo_des.network.calendar import Calendar

MAHIMAHI_OPPORTUNITY_BYTES = 1500
# A trace server's bookings are pruned once there are more than this many.
_PRUNE_AT = 1024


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
        # Shared with ``after`` so that both book one calendar.
        self._calendar: Calendar = Calendar() if after is None else after._calendar

    def serve(self, arrival_us: int, size_bytes: int) -> int:
        """The time (µs) the last bit leaves, for a packet reaching the queue at arrival."""
        duration = size_bytes * 8.0 / self.bandwidth_mbps  # bit / (Mbit/s) = µs
        start = self._calendar.book(float(arrival_us), duration)
        return round(start + duration)

    def forget_before(self, t_us: int) -> None:
        """Drop bookings that end before t: no later packet can arrive before t."""
        self._calendar.forget_before(t_us)


class TraceServer:
    """Mahimahi-style capacity: 1500-byte delivery opportunities at the trace's ms.

    Accounting is per byte: an opportunity carries the next bytes waiting, possibly
    the tails and heads of several packets; a packet leaves at the opportunity that
    carries its last byte; bytes of an opportunity with nothing waiting are wasted.
    The trace repeats with period = its last timestamp.
    """

    def __init__(self, stamps_ms: Sequence[int] | np.ndarray) -> None:
        # int64 µs (a trace of 10 M opportunities is 80 MB, not a list of 10 M ints);
        # every value read back is a Python int, so the arithmetic is as exact as before.
        self._stamps_us = np.asarray(stamps_ms, dtype=np.int64) * US_PER_MS
        self._period_us = int(self._stamps_us[-1])
        self._used: dict[int, int] = {}  # opportunity index → bytes already booked
        self._full: dict[int, int] = {}  # full opportunity → a later one to try next
        self._prune_above = _PRUNE_AT

    def opportunity_us(self, index: int) -> int:
        cycle, slot = divmod(index, len(self._stamps_us))
        return cycle * self._period_us + int(self._stamps_us[slot])

    def first_at_or_after(self, t_us: int) -> int:
        """Index of the first opportunity at time ≥ t."""
        cycle, offset = divmod(t_us, self._period_us)
        if offset == 0 and cycle > 0:
            # The previous cycle's last opportunity falls exactly on t.
            cycle, offset = cycle - 1, self._period_us
        slot = int(np.searchsorted(self._stamps_us, offset, side="left"))  # bisect_left
        return cycle * len(self._stamps_us) + slot

    def serve(self, arrival_us: int, size_bytes: int) -> int:
        index = self.first_at_or_after(arrival_us)
        remaining = max(size_bytes, 1)
        used, full = self._used, self._full
        while True:
            if index in full:
                index = self._next_open(index)
            booked = used.get(index, 0)
            take = min(MAHIMAHI_OPPORTUNITY_BYTES - booked, remaining)
            remaining -= take
            if booked + take == MAHIMAHI_OPPORTUNITY_BYTES:
                full[index] = index + 1
            used[index] = booked + take
            if remaining == 0:
                return self.opportunity_us(index)
            index += 1

    def _next_open(self, index: int) -> int:
        """The first opportunity at or after index with bytes left (skipping full runs);
        the runs walked are shortened to point there (path compression)."""
        full = self._full
        path = []
        while index in full:
            path.append(index)
            index = full[index]
        for skipped in path:
            full[skipped] = index
        return index

    def forget_before(self, t_us: int) -> None:
        """Drop opportunities before t (no later packet arrives before t, and the links
        of ``_full`` only point forward, so none is read again).

        Only memory is at stake, so the dicts are rebuilt when they have doubled since
        the last time: a backlog of opportunities booked ahead, none of which can be
        dropped, must not be copied on every packet.
        """
        if len(self._used) <= self._prune_above:
            return
        floor = self.first_at_or_after(t_us)
        self._used = {i: used for i, used in self._used.items() if i >= floor}
        self._full = {i: nxt for i, nxt in self._full.items() if i >= floor}
        self._prune_above = max(_PRUNE_AT, 2 * len(self._used))
