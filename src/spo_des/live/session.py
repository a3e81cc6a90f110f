"""What a live session may ask of the server: the bounds of the scenario it serves.

``spo-des serve`` checks every message against the scenario before any of it reaches a
slot (docs/live.md, "Security"): a hello must name the scenario, one of its sweep points
and one of that point's strategies, with a tube of the task's ``d_s`` weights; a request
must carry the task's ``d_s`` and ``d_a``, a horizon from 1 to its strategy's largest
(``Strategy.max_horizon``), at most ``Strategy.max_queued`` queued actions, known flag
bits only (the pull bits only from a strategy that pulls, ``Strategy.pulls``) and finite
numbers; a pull must be its 32-byte header alone, from a session whose strategy pulls;
under a jerk-limited SafeStop a request from a hold must
also move no joint faster than ``MAX_JOINT_SPEED_RAD_S`` (its hold's length depends on
it). A message that breaks a rule is refused with the first field it breaks, named in
one line. The slot then holds each rollout to the world-model steps it may take.
"""

from __future__ import annotations

import logging
import math
from collections import OrderedDict
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from spo_des.core.constants import N_ARM_JOINTS
from spo_des.core.messages import Request
from spo_des.live import protocol
from spo_des.models.protocols import FloatArray
from spo_des.sim.safe_stop import MAX_SETTLE_TICKS

if TYPE_CHECKING:
    from spo_des.scenario.scenario import Scenario
    from spo_des.scenario.strategies import StrategySpec

log = logging.getLogger(__name__)

#: The hello's fields and their JSON types (docs/live.md, "Control messages").
HELLO_FIELDS = ("scenario", "point", "replicate", "strategy", "predict_last", "weights")
#: A replicate is an index below this (it seeds the episode's streams).
MAX_REPLICATE = 2**31 - 1
#: Edges whose refusals are remembered (so each is logged once), oldest forgotten first.
REMEMBERED_EDGES = 4096
#: The fastest joint a hold is planned from (the gym wrapper's observation bound): far
#: above a Panda's 2.6 rad/s, and 351 hold ticks of the default jerk-limited stop.
MAX_JOINT_SPEED_RAD_S = 50.0


class Refused(ValueError):
    """A message the server refuses; the text names the first field out of bounds."""


@dataclass(frozen=True)
class StrategyBounds:
    horizon: int  # the largest horizon its requests ask for
    queued: int  # the most queued actions they carry
    pulls: bool = False  # it sends pulls and observations that await one (design.md §3.8)


@dataclass(frozen=True)
class PointBounds:
    """One sweep point: its task's sizes and each strategy label's bounds."""

    task: str
    d_s: int
    d_a: int
    strategies: dict[str, StrategyBounds]
    hold_ticks: int  # the most ticks a hold takes to reach rest (1 for zero_velocity)
    joint_vel: slice | None  # checked against MAX_JOINT_SPEED_RAD_S (a jerk-limited hold)

    def most_steps(self, request: Request) -> int:
        """The world-model steps a rollout of ``request`` may take at most: its queued
        actions, the hold to rest and the settling after it (``hold_until_rest``, at most
        ``MAX_SETTLE_TICKS``; none for a request not from a hold, or from rest), K."""
        queued = 0 if request.queued_actions is None else len(request.queued_actions)
        hold = self.hold_ticks + MAX_SETTLE_TICKS if request.from_hold else 0
        return queued + (0 if request.from_rest else hold) + request.horizon

    def largest_request(self) -> int:
        """The largest legal request frame at this point (bytes)."""
        return max(
            protocol.request_bytes(self.d_s, self.d_a, b.queued) for b in self.strategies.values()
        )


def strategy_bounds(spec: StrategySpec) -> StrategyBounds:
    """What a strategy's requests ask for at most (``Strategy.max_horizon``, ``max_queued``),
    from the entry's class and ``Params``, resolved once when the scenario was read."""
    cls, params = spec.strategy, spec.params
    return StrategyBounds(
        int(cls.max_horizon(params)), int(cls.max_queued(params)), bool(cls.pulls)
    )


def scenario_bounds(scenario: Scenario) -> dict[int, PointBounds]:
    """Every sweep point's bounds, from its task and its strategies' parameters."""
    from spo_des.robot import make_task
    from spo_des.sim.safe_stop import make_safe_stop

    bounds = {}
    for point in scenario.points():
        at = point.scenario
        task = make_task(at.task)
        strategies = {spec.label: strategy_bounds(spec) for spec in at.strategies}
        hold = make_safe_stop(task, at.edge, 1.0 / at.control.rate_hz, at.control.quiescence)
        fastest = np.full(N_ARM_JOINTS, MAX_JOINT_SPEED_RAD_S)
        jerk_limited = hold.mode != "zero_velocity"
        bounds[point.index] = PointBounds(
            at.task, task.d_s, task.d_a, strategies, hold.ticks_to_rest(fastest),
            hold.joint_vel if jerk_limited else None,
        )  # fmt: skip
    return bounds


def largest_frame(bounds: dict[int, PointBounds]) -> int:
    """The socket's ``MAXMSGSIZE``: the largest frame an edge may legally send."""
    control = protocol.CONTROL_HEADER_BYTES + protocol.MAX_CONTROL_BYTES
    return max([control, *(b.largest_request() for b in bounds.values())])


@dataclass(frozen=True)
class Hello:
    """A checked hello: what the server needs to serve the episode."""

    point: int
    replicate: int
    strategy: str
    predict_last: bool
    weights: FloatArray


def check_hello(document: dict[str, Any], name: str, bounds: dict[int, PointBounds]) -> Hello:
    """The hello ``document`` for scenario ``name``, or Refused at its first bad field."""
    unknown = sorted(set(document) - set(HELLO_FIELDS))
    if unknown:
        fields = ", ".join(HELLO_FIELDS)
        raise Refused(f"hello: unknown field {unknown[0]!r} (a hello has {fields})")
    for field in HELLO_FIELDS:
        if field not in document:
            raise Refused(f"hello: no {field!r}")
    if document["scenario"] != name:
        raise Refused(f"hello: scenario {document['scenario']!r}; this server serves {name!r}")
    point = _index(document, "point", MAX_REPLICATE)
    if point not in bounds:
        raise Refused(f"hello: point {point}; {name} has points {_ranges(sorted(bounds))}")
    at = bounds[point]
    replicate = _index(document, "replicate", MAX_REPLICATE)
    strategy = document["strategy"]
    if not isinstance(strategy, str) or strategy not in at.strategies:
        raise Refused(
            f"hello: strategy {strategy!r}; point {point} runs {', '.join(at.strategies)}"
        )
    if not isinstance(document["predict_last"], bool):
        raise Refused(f"hello: predict_last {document['predict_last']!r} is not true or false")
    weights = document["weights"]
    if not isinstance(weights, list) or len(weights) != at.d_s:
        count = f"{len(weights)} values" if isinstance(weights, list) else repr(weights)
        raise Refused(f"hello: weights has {count}; task {at.task} has d_s = {at.d_s}")
    if not all(_positive(w) for w in weights):
        raise Refused("hello: weights holds a value that is not a finite number above 0")
    return Hello(point, replicate, strategy, document["predict_last"], np.asarray(weights, float))


def _index(document: dict[str, Any], field: str, most: int) -> int:
    value = document[field]
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= most:
        raise Refused(f"hello: {field} {value!r} is not an integer from 0 to {most}")
    return value


def _positive(value: Any) -> bool:
    return (
        isinstance(value, int | float)
        and not isinstance(value, bool)
        and math.isfinite(value)
        and value > 0
    )


def _ranges(values: list[int]) -> str:
    if values == list(range(values[0], values[-1] + 1)) and len(values) > 2:
        return f"{values[0]}-{values[-1]}"
    return ", ".join(str(v) for v in values)


def check_request(frame: bytes, point: PointBounds, strategy: str) -> Request:
    """The request in ``frame`` from a session of ``strategy`` at ``point``, or Refused.

    The header is checked field by field before its body is read.
    """
    head = protocol.request_header(frame)
    bound = point.strategies[strategy]
    if head.flags & ~protocol.REQUEST_FLAGS:
        raise Refused(f"request: flags 0x{head.flags:02x} set a bit this protocol does not define")
    if head.flags & protocol.PULL_FLAGS and not bound.pulls:
        raise Refused(
            f"request: flags 0x{head.flags:02x} mark a pulled observation; {strategy} does not pull"
        )
    if not 1 <= head.horizon <= bound.horizon:
        raise Refused(
            f"request: horizon {head.horizon}; {strategy} asks for 1 to {bound.horizon} here"
        )
    if head.queued > bound.queued:
        most = bound.queued
        raise Refused(f"request: {head.queued} queued actions; {strategy} sends at most {most}")
    if head.d_s != point.d_s:
        raise Refused(f"request: d_s {head.d_s}; task {point.task} has d_s = {point.d_s}")
    if head.d_a != point.d_a:
        raise Refused(f"request: d_a {head.d_a}; task {point.task} has d_a = {point.d_a}")
    if len(frame) != head.frame_bytes():
        raise Refused(f"request: a {len(frame)}-byte frame, its header says {head.frame_bytes()}")
    request = protocol.decode_request(frame)
    if not np.isfinite(request.observation).all():
        raise Refused("request: the observation holds a value that is not finite")
    if request.queued_actions is not None and not np.isfinite(request.queued_actions).all():
        raise Refused("request: the queued actions hold a value that is not finite")
    if point.joint_vel is not None and request.from_hold and not request.from_rest:
        speed = float(np.abs(request.observation[point.joint_vel]).max())
        if speed > MAX_JOINT_SPEED_RAD_S:
            raise Refused(
                f"request: a joint at {speed:g} rad/s; a hold is planned from at most "
                f"{MAX_JOINT_SPEED_RAD_S:g}"
            )
    return request


def check_pull(frame: bytes, point: PointBounds, strategy: str) -> None:
    """A pull from a session of ``strategy`` at ``point``, or Refused: only a strategy that
    pulls sends one, and it is its header alone (``protocol.decode_pull``)."""
    if not point.strategies[strategy].pulls:
        raise Refused(f"pull: {strategy} does not pull")
    try:
        protocol.decode_pull(frame)
    except protocol.ProtocolError as error:
        raise Refused(f"pull: {error}") from None


class Refusals:
    """Counts refused messages; logs the first refusal of each edge, then counts the rest."""

    def __init__(self) -> None:
        self.messages = 0
        self.edges = 0
        self._seen: OrderedDict[bytes, int] = OrderedDict()

    def refuse(self, identity: bytes, reason: str) -> None:
        self.messages += 1
        if identity in self._seen:
            self._seen[identity] += 1
            return
        self.edges += 1
        self._seen[identity] = 1
        if len(self._seen) > REMEMBERED_EDGES:
            self._seen.popitem(last=False)
        log.warning("refused edge %s: %s (its later refusals are counted, not logged)",
                    identity.hex(), reason)  # fmt: skip
