"""What every orchestration strategy shares: the edge's view and the tick decision."""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar

from spo_des.core.constants import CONTROL_RATE_HZ
from spo_des.core.messages import Chunk
from spo_des.models.protocols import FloatArray
from spo_des.sim.cache import EdgeCache, Entry
from spo_des.sim.verifier import Verifier
from spo_des.strategies.params import MAX_K, NoParams, param_specs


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
    #: How many predicted spreads the reply carries (``spo_uncertain``); 0: none.
    spread_steps: int = 0


@dataclass
class Decision:
    """What the strategy does at one tick: run ``entry`` (or hold), maybe send ``request``.

    ``error``, ``miss`` and ``miss_component`` are the tick's check (NaN: nothing was
    checked); the edge counts it as a hit or a miss (design.md §5.2). ``supersede``,
    ``resend`` and ``empty`` are about ``request``, not its content: supersede abandons
    every request still outstanding (their replies become stale); resend sends
    ``request`` as another copy of the outstanding one (the first reply to any copy
    answers it), counted as a resend rather than a new request; empty says it is sent
    with nothing queued to run, counted as an empty request.
    """

    entry: Entry | None = None
    error: float = math.nan
    miss: bool = False
    miss_component: str = ""
    request: RequestSpec | None = None
    supersede: bool = False
    resend: bool = False
    empty: bool = False


def _tick_zero() -> int:
    return 0


@dataclass
class EdgeView:
    """The parts of the edge a strategy may use (it counts nothing itself: the edge does)."""

    verifier: Verifier
    cache: EdgeCache
    request_timeout_us: int
    is_outstanding: Callable[[], bool]
    last_request_us: Callable[[], int]
    tick_us: int = round(1_000_000 / CONTROL_RATE_HZ)  # Δt (µs)
    current_tick: Callable[[], int] = _tick_zero  # index of the tick being decided


class Strategy(ABC):
    """Edge logic plus the horizon it asks the cloud for (design.md §3.1).

    A subclass names its ``kind`` (the scenario's name for it) and its ``Params``, a
    frozen dataclass of :func:`~spo_des.strategies.params.param` fields; it gets an
    instance of that class, checked and with defaults filled, as ``self.params``. Both
    are checked when the class is defined (``__init_subclass__``). An instance lives
    for one episode: ``__init__(params, view)`` is where each episode starts it.
    """

    kind: ClassVar[str]
    Params: ClassVar[type] = NoParams
    verifies: ClassVar[bool] = True
    #: Whether a check counts as a hit or a miss (design.md §5.2). ``blocking`` runs the
    #: action computed for the observation itself, nothing speculated: its error is still
    #: measured (§3.9), but no check of it is a hit or a miss, so its hit rate is 0.
    counts_checks: ClassVar[bool] = True
    #: Which state an entry is checked against: ``None`` uses ``edge.verify_alignment``.
    cache_alignment: ClassVar[str | None] = None
    #: The edge sends a :class:`~spo_des.core.messages.Pull` at the start and whenever a
    #: reply reaches it (LeRobot's blocking ``GetActions`` loop, design.md §3.8).
    pulls: ClassVar[bool] = False
    #: Its replies carry the model's predicted spread (``spo_uncertain``, design.md
    #: §3.12): the simulator's chunks do; the live wire (§7) does not yet.
    wants_spread: ClassVar[bool] = False

    def __init_subclass__(cls, base: bool = False, **kwargs: Any) -> None:
        """Refuse, where it is defined, a strategy class without a ``kind`` or whose
        ``Params`` is no parameter class. An abstract class, or one declared
        ``base=True`` (meant only to be subclassed, as ``FixedChunk``), needs no kind."""
        super().__init_subclass__(**kwargs)
        if base or _abstract(cls):
            return
        kind = getattr(cls, "kind", None)
        if not (isinstance(kind, str) and kind):
            raise TypeError(f"strategy class {cls.__qualname__} names no kind (kind = '...')")
        try:
            param_specs(cls.Params)
        except TypeError as error:
            raise TypeError(f"strategy class {cls.__qualname__}: its Params: {error}") from None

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

    @classmethod
    def max_horizon(cls, params: Any) -> int:
        """The largest horizon a request of this strategy asks for, with ``params``.

        ``spo-des serve`` refuses a request above it (docs/live.md, "Security"); a
        strategy that does not say is bounded by ``MAX_K``.
        """
        return MAX_K

    @classmethod
    def max_queued(cls, params: Any) -> int:
        """The most queued actions (a prefetch's, ``RequestSpec.queued_actions``) a
        request of this strategy carries; the live server refuses more. By default
        as many as its largest horizon."""
        return cls.max_horizon(params)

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
        if verifier.within(error):
            return error, False, ""
        return error, True, verifier.worst_component(observation, entry.check_state, position)

    def resend_due(self, now_us: int) -> bool:
        """An outstanding request has had no reply for longer than the timeout."""
        view = self.view
        return view.is_outstanding() and now_us - view.last_request_us() >= view.request_timeout_us


def _abstract(cls: type) -> bool:
    """Some method of ``cls`` is still abstract (computed as ``ABCMeta`` will, after this)."""
    return any(
        getattr(getattr(cls, name, None), "__isabstractmethod__", False) for name in dir(cls)
    )
