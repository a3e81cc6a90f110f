"""What every orchestration strategy shares: the edge's view and the tick decision."""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, ClassVar

from spo_des.core.constants import CONTROL_RATE_HZ
from spo_des.core.messages import Chunk
from spo_des.models.protocols import FloatArray
from spo_des.sim.cache import EdgeCache, Entry
from spo_des.sim.verifier import Verifier
from spo_des.strategies.params import NoParams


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


@dataclass(frozen=True, eq=False)
class RequestSpec:
    """Everything a strategy asks the cloud for, returned whole; the edge builds the Request.

    ``horizon`` actions are rolled out from the observation of the tick that sends it.
    """

    horizon: int
    from_hold: bool = False  # the robot holds from this tick on: the cloud starts with SafeStop
    rollout: bool = True  # False: blocking inference, one action for the observation itself
    queued_actions: FloatArray | None = None  # still to run before the hand-over tick
    start_tick: int = -1  # hand-over tick: where the reply is spliced in; -1 on arrival
    awaits_pull: bool = False  # the cloud serves it when a pull asks (LeRobot's server)
    must_go: bool = False  # LeRobot's must-go: past the server's timestep filter
    label: int = 0  # a timestep label the reply carries back (async inference)


@dataclass
class Decision:
    """What the strategy does at one tick: run ``entry`` (or hold), maybe send ``request``.

    ``supersede`` and ``resend`` are orders to the edge about ``request``, not its
    content: supersede abandons every request still outstanding (their replies become
    stale); resend sends ``request`` as another copy of the outstanding one (the first
    reply to any copy answers it), counted as a resend rather than a new request.
    """

    entry: Entry | None = None
    error: float = math.nan
    miss: bool = False
    miss_component: str = ""
    request: RequestSpec | None = None
    supersede: bool = False
    resend: bool = False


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
    tick_us: int = round(1_000_000 / CONTROL_RATE_HZ)  # Δt (µs)
    current_tick: Callable[[], int] = _tick_zero  # index of the tick being decided


class Strategy(ABC):
    """Edge logic plus the horizon it asks the cloud for (design.md §3.1).

    A subclass names its ``kind`` (the scenario's name for it) and its ``Params``, a
    frozen dataclass of :func:`~spo_des.strategies.params.param` fields; it gets an
    instance of that class, checked and with defaults filled, as ``self.params``.
    """

    kind: ClassVar[str]
    Params: ClassVar[type] = NoParams
    verifies: ClassVar[bool] = True
    #: Which state an entry is checked against: ``None`` uses ``edge.verify_alignment``.
    cache_alignment: ClassVar[str | None] = None
    #: The edge sends a :class:`~spo_des.core.messages.Pull` at the start and whenever a
    #: reply reaches it (LeRobot's blocking ``GetActions`` loop, design.md §3.8).
    pulls: ClassVar[bool] = False

    def __init__(self, params: Any, view: EdgeView) -> None:
        if not isinstance(params, self.Params):
            raise TypeError(
                f"{type(self).__name__} takes a {self.Params.__qualname__}, "
                f"got {type(params).__name__}"
            )
        self.params = params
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
        position = entry.index if entry.chunk.after_hold else None  # design.md §3.10
        error = verifier.error(observation, entry.check_state, position)
        self.view.counters.errors.append(error)
        if verifier.within(error):
            return error, False, ""
        return error, True, verifier.worst_component(observation, entry.check_state, position)

    def resend_due(self, now_us: int) -> bool:
        """An outstanding request has had no reply for longer than the timeout."""
        view = self.view
        return view.is_outstanding() and now_us - view.last_request_us() >= view.request_timeout_us
