"""The edge's speculative cache of (ŝ_k, â_k) entries, in execution order.

The cache counts every step it throws away, by its cause (design.md §5.3): ``flush``
into ``flushed``, a splice's replaced or late steps (``load_at``, ``truncate``) and a
strategy's own timeline's past steps into ``superseded``, blended ones into ``merged``.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

from spo_des.core.messages import Chunk
from spo_des.models.protocols import FloatArray
from spo_des.sim.counters import Counters


@dataclass(frozen=True)
class Entry:
    """One cached action with the state it is checked against before it runs."""

    chunk: Chunk
    index: int  # position of the action in its chunk
    check_state: FloatArray
    action: FloatArray
    tick: int = -1  # absolute tick it is planned for (pipelined splice); -1: next tick


class EdgeCache:
    """FIFO of entries; every entry leaves by ``pop`` (executed) or is discarded, counted.

    ``counters``: the episode's tallies the discards are counted into (a fresh
    ``Counters`` if none is given).
    """

    def __init__(self, alignment: str = "pre", counters: Counters | None = None) -> None:
        if alignment not in ("pre", "post"):
            raise ValueError(f"alignment must be 'pre' or 'post', got {alignment!r}")
        self.alignment = alignment
        self.counters = counters if counters is not None else Counters()
        self._entries: deque[Entry] = deque()

    def __len__(self) -> int:
        return len(self._entries)

    def load(self, chunk: Chunk) -> None:
        """Append a chunk's actions; `pre` checks ŝ_k before â_k, `post` checks ŝ_{k+1}."""
        offset = 0 if self.alignment == "pre" else 1
        if chunk.states.shape[0] < chunk.horizon + offset:
            raise ValueError("chunk lacks the states its alignment needs")
        for k in range(chunk.horizon):
            self._entries.append(Entry(chunk, k, chunk.states[k + offset], chunk.actions[k]))

    def load_at(self, chunk: Chunk, first_tick: int, now_tick: int) -> int:
        """Splice ``chunk`` in by absolute tick: its action k is for tick ``first_tick + k``.

        Cached entries planned for ``first_tick`` or later are replaced, and the chunk's
        own actions for ticks before ``now_tick`` (already past) are dropped; both are
        discarded as superseded, and their count is returned.
        """
        offset = 0 if self.alignment == "pre" else 1
        replaced = self.truncate(first_tick)
        late = 0
        for k in range(chunk.horizon):
            tick = first_tick + k
            if tick < now_tick:
                late += 1
                continue
            entry = Entry(chunk, k, chunk.states[k + offset], chunk.actions[k], tick)
            self._entries.append(entry)
        chunk.discarded += late
        self.counters.superseded += late
        return replaced + late

    def truncate(self, tick: int) -> int:
        """Discard the entries planned for ``tick`` or later (superseded); returns how many."""
        count = 0
        while self._entries and self._entries[-1].tick >= tick:
            self._entries.pop().chunk.discarded += 1
            count += 1
        self.counters.superseded += count
        return count

    def discard(self, chunk: Chunk, *, merged: bool) -> None:
        """One step of ``chunk`` that a strategy keeps on its own timeline will not run.

        ``merged``: it was blended into an executed action another chunk's step carried;
        otherwise it was planned for a tick already past (superseded).
        """
        chunk.discarded += 1
        if merged:
            self.counters.merged += 1
        else:
            self.counters.superseded += 1

    def entries(self) -> list[Entry]:
        """The cached entries in execution order (a copy)."""
        return list(self._entries)

    def peek(self) -> Entry:
        return self._entries[0]

    def pop(self) -> Entry:
        entry = self._entries.popleft()
        entry.chunk.executed += 1
        return entry

    def flush(self) -> int:
        """Throw every entry away (flushed, as on a miss); returns how many."""
        count = self._discard_all()
        self.counters.flushed += count
        return count

    def left_at_end(self) -> int:
        """The episode ended: every entry still cached is discarded, left at the end (not
        counted here: ``Accounting`` keeps it); returns how many."""
        return self._discard_all()

    def _discard_all(self) -> int:
        count = len(self._entries)
        for entry in self._entries:
            entry.chunk.discarded += 1
        self._entries.clear()
        return count
