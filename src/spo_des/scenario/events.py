"""Scripted events: things that happen at a fixed simulated time of every episode.

Times are seconds from the episode start as written (``at_s``); ``at_us`` gives the
kernel's integer microseconds. Each kind is a frozen dataclass whose fields are the
keys of its entry, so the resolved document is the dataclass's fields. The list keeps
the order written; whoever schedules the events orders them by time.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal

from spo_des.core.units import s_to_us
from spo_des.schema.fields import FieldError, Fields, check_number, join

LINKS = ("uplink", "downlink", "both")


@dataclass(frozen=True)
class _Timed:
    at_s: float

    @property
    def at_us(self) -> int:
        return s_to_us(self.at_s)


@dataclass(frozen=True)
class OutageEvent(_Timed):
    """Both links go down for ``duration_ms`` (held or dropped per ``outages.mode``)."""

    duration_ms: float
    kind: Literal["outage"] = field(default="outage", init=False)


@dataclass(frozen=True)
class LinkDelayEvent(_Timed):
    """From ``at_s`` on, the link's one-way delay is ``delay_ms`` (± ``jitter_ms`` if given)."""

    link: str
    delay_ms: float
    jitter_ms: float | None = None
    kind: Literal["link_delay"] = field(default="link_delay", init=False)


@dataclass(frozen=True)
class LinkBandwidthEvent(_Timed):
    """From ``at_s`` on, the link serialises at ``bandwidth_mbps``."""

    link: str
    bandwidth_mbps: float
    kind: Literal["link_bandwidth"] = field(default="link_bandwidth", init=False)


@dataclass(frozen=True)
class CloudSpeedEvent(_Timed):
    """From ``at_s`` on, every cloud service time is multiplied by ``factor``."""

    factor: float
    kind: Literal["cloud_speed"] = field(default="cloud_speed", init=False)


@dataclass(frozen=True)
class PushEvent(_Timed):
    """An impulse (N·s, world frame) applied once to the arm or a task object."""

    target: str
    impulse_ns: tuple[float, float, float]
    kind: Literal["push"] = field(default="push", init=False)


Event = OutageEvent | LinkDelayEvent | LinkBandwidthEvent | CloudSpeedEvent | PushEvent


def _outage(fields: Fields, at_s: float, targets: tuple[str, ...]) -> Event:
    return OutageEvent(at_s, fields.number("duration_ms", min=0, min_exclusive=True))


def _link_delay(fields: Fields, at_s: float, targets: tuple[str, ...]) -> Event:
    return LinkDelayEvent(
        at_s,
        link=fields.string("link", choices=LINKS),
        delay_ms=fields.number("delay_ms", min=0),
        jitter_ms=fields.optional_number("jitter_ms", min=0),
    )


def _link_bandwidth(fields: Fields, at_s: float, targets: tuple[str, ...]) -> Event:
    return LinkBandwidthEvent(
        at_s,
        link=fields.string("link", choices=LINKS),
        bandwidth_mbps=fields.number("bandwidth_mbps", min=0, min_exclusive=True),
    )


def _cloud_speed(fields: Fields, at_s: float, targets: tuple[str, ...]) -> Event:
    return CloudSpeedEvent(at_s, fields.number("factor", min=0, min_exclusive=True))


def _push(fields: Fields, at_s: float, targets: tuple[str, ...]) -> Event:
    target = fields.string("target", choices=targets)
    return PushEvent(at_s, target, impulse_vector(fields, "impulse_ns"))


def impulse_vector(fields: Fields, name: str) -> tuple[float, float, float]:
    """A 3-vector of finite numbers, ``[x, y, z]``."""
    raw = fields.sequence(name)
    path = fields.child(name)
    if len(raw) != 3:
        raise FieldError(path, f"expected a list [x, y, z] of 3 numbers, got {len(raw)} items")
    x, y, z = (check_number(value, join(path, i)) for i, value in enumerate(raw))
    return x, y, z


_EVENT_KINDS: dict[str, Callable[[Fields, float, tuple[str, ...]], Event]] = {
    "outage": _outage,
    "link_delay": _link_delay,
    "link_bandwidth": _link_bandwidth,
    "cloud_speed": _cloud_speed,
    "push": _push,
}


def parse_events(fields: Fields, push_targets: tuple[str, ...]) -> tuple[Event, ...]:
    """The ``events:`` list in the order written (so ``events[i]`` means the same in every form)."""
    raw = fields.sequence("events")
    path = fields.child("events")
    events = []
    for index, item in enumerate(raw):
        entry = Fields(item, join(path, index))
        at_s = entry.number("at_s", min=0)
        kind = entry.string("kind", choices=tuple(_EVENT_KINDS))
        events.append(_EVENT_KINDS[kind](entry, at_s, push_targets))
        entry.finish()
    return tuple(events)
