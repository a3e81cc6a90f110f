"""What every orchestration strategy shares: the edge's view and the tick decision."""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar

from spo_des.cache import EdgeCache, Entry
from spo_des.messages import Chunk
from spo_des.models.protocols import FloatArray
from spo_des.verifier import Verifier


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


@dataclass(frozen=True)
class RequestExtras:
    """What a request carries beyond (horizon, from_hold, rollout), for newer strategies."""

    queued_actions: FloatArray | None = None  # still to run before the hand-over tick
    start_tick: int = -1  # hand-over tick: where the reply is spliced in; -1 on arrival
    supersede: bool = False  # earlier requests are abandoned: their replies are stale
    replaceable: bool = False  # the cloud may replace it by this robot's newer request
    label: int = 0  # a timestep label the reply carries back (async inference)


@dataclass
class Decision:
    """What the strategy does at one tick: run ``entry`` (or hold) and maybe send."""

    entry: Entry | None = None
    error: float = math.nan
    miss: bool = False
    miss_component: str = ""
    request: tuple[int, bool, bool] | None = None  # (horizon, from_hold, rollout)
    extras: RequestExtras | None = None


def _tick_zero() -> int:
    return 0


@dataclass
class EdgeView:
    """The parts of the edge a strategy may use."""

    verifier: Verifier
    cache: EdgeCache
    counters: Counters
    request_timeout_us: int
    is_outstanding: Callable[[], bool]
    last_request_us: Callable[[], int]
    tick_us: int = 20_000  # Δt
    current_tick: Callable[[], int] = _tick_zero  # index of the tick being decided


class Strategy(ABC):
    """Edge logic plus the horizon it asks the cloud for (design.md §3.1)."""

    kind: ClassVar[str]
    verifies: ClassVar[bool] = True
    #: Several requests may be in flight and every reply is used (none is stale).
    concurrent: ClassVar[bool] = False

    def __init__(self, params: Mapping[str, Any], view: EdgeView) -> None:
        self.params = dict(params)
        self.view = view

    @abstractmethod
    def horizon(self) -> int:
        """The horizon K this strategy asks for now (recorded per tick)."""

    @abstractmethod
    def decide(self, observation: FloatArray, now_us: int) -> Decision:
        """Choose this tick's action from the cache, or hold; maybe request."""

    def accept(self, chunk: Chunk) -> None:
        """A reply to an outstanding request arrived: load it into the cache."""
        self.view.cache.load(chunk)

    def depth(self) -> int:
        """Actions queued for the coming ticks (the trace's ``cache_depth``)."""
        return len(self.view.cache)

    def on_reply(self, chunk: Chunk) -> None:  # noqa: B027 (a hook: most strategies ignore it)
        """Any reply reached the edge, answered or stale (a round-trip sample)."""

    def check(self, observation: FloatArray, entry: Entry) -> tuple[float, bool, str]:
        """Tracking error of the next entry, whether it leaves the tube, and the culprit."""
        verifier = self.view.verifier
        error = verifier.error(observation, entry.check_state)
        self.view.counters.errors.append(error)
        if verifier.within(error):
            return error, False, ""
        return error, True, verifier.worst_component(observation, entry.check_state)

    def resend_due(self, now_us: int) -> bool:
        """An outstanding request has had no reply for longer than the timeout."""
        view = self.view
        return view.is_outstanding() and now_us - view.last_request_us() >= view.request_timeout_us
