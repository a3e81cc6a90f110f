"""An episode's tallies, counted by the edge's desk and cache (design.md §5.2, §5.3).

No strategy writes them: the request desk (``sim/requests.py``) counts each tick's
decision (its check, its request) and each stale reply, and the cache (``sim/cache.py``)
each predicted step it throws away. The episode row is computed from them
(``sim/metrics.py``).
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class Counters:
    """Per-episode tallies the metrics are computed from."""

    hits: int = 0
    misses: int = 0
    empty_requests: int = 0
    requests: int = 0
    resends: int = 0
    horizons: list[int] = field(default_factory=list)
    flushed: int = 0
    stale: int = 0
    errors: list[float] = field(default_factory=list)
    superseded: int = 0  # replaced by a spliced chunk, or planned for a tick already past
    merged: int = 0  # blended into an executed action that another chunk's step carried
