"""What a scenario's ``outages:`` section says: a gate mode and the sources of outages.

Each source is one of ``list``, ``periodic``, ``poisson``, ``markov``, ``trace``; the
schedule is the union of what they generate (see :mod:`spo_des.network.outages`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from spo_des.network.files import read_outage_trace
from spo_des.schema.fields import FieldError, Fields, check_number, describe, join
from spo_des.schema.files import resolve_file
from spo_des.schema.settings import read_field, setting

OUTAGE_MODES = ("buffer", "drop")
OUTAGE_KINDS = ("list", "periodic", "poisson", "markov", "trace")
DURATION_DISTRIBUTIONS = ("constant", "uniform", "lognormal", "exponential")


@dataclass(frozen=True)
class DurationConfig:
    """How long one outage lasts (ms): ``constant`` (value_ms), ``uniform`` (low_ms,
    high_ms), ``lognormal`` (median_ms, sigma of the log), ``exponential`` (mean_ms)."""

    distribution: str = "constant"
    value_ms: float = 0.0
    low_ms: float = 0.0
    high_ms: float = 0.0
    median_ms: float = 0.0
    sigma: float = 0.0
    mean_ms: float = 0.0


@dataclass(frozen=True)
class OutageSourceConfig:
    """One generator of outage intervals; only the fields of its ``kind`` are used."""

    kind: str
    intervals: tuple[tuple[float, float], ...] = ()  # list: (start_s, duration_ms)
    period_s: float = 0.0  # periodic
    offset_s: float = setting(0.0, "periodic: when the first outage starts", min=0)
    duration_ms: float = 0.0  # periodic
    rate_hz: float = 0.0  # poisson
    duration: DurationConfig = DurationConfig()  # poisson
    mean_good_s: float = 0.0  # markov
    mean_bad_ms: float = 0.0  # markov
    trace_file: str | None = None  # trace: lines "start_s duration_ms"


@dataclass(frozen=True)
class OutagesConfig:
    mode: str = setting(
        "buffer",
        "`buffer`: packets wait and go when it ends; `drop`: packets are lost",
        choices=OUTAGE_MODES,
    )
    sources: tuple[OutageSourceConfig, ...] = ()


def _parse_duration(fields: Fields) -> DurationConfig:
    distribution = fields.string("distribution", choices=DURATION_DISTRIBUTIONS)
    if distribution == "constant":
        config = DurationConfig(distribution, value_ms=fields.number("value_ms", min=0))
    elif distribution == "uniform":
        low = fields.number("low_ms", min=0)
        high = fields.number("high_ms", min=low)
        config = DurationConfig(distribution, low_ms=low, high_ms=high)
    elif distribution == "lognormal":
        median = fields.number("median_ms", min=0, min_exclusive=True)
        config = DurationConfig(distribution, median_ms=median, sigma=fields.number("sigma", min=0))
    else:
        mean = fields.number("mean_ms", min=0, min_exclusive=True)
        config = DurationConfig(distribution, mean_ms=mean)
    fields.finish()
    return config


def _parse_interval(raw: object, path: str) -> tuple[float, float]:
    if isinstance(raw, Mapping):
        item = Fields(raw, path)
        interval = (item.number("start_s", min=0), item.number("duration_ms", min=0))
        item.finish()
        return interval
    if isinstance(raw, Sequence) and not isinstance(raw, str) and len(raw) == 2:
        start = check_number(raw[0], join(path, 0), min=0)
        return start, check_number(raw[1], join(path, 1), min=0)
    raise FieldError(path, f"expected {{start_s, duration_ms}} or a pair, got {describe(raw)}")


def _parse_source(fields: Fields, base_dir: Path) -> OutageSourceConfig:
    kind = fields.string("kind", choices=OUTAGE_KINDS)
    config: OutageSourceConfig
    if kind == "list":
        raw = fields.sequence("intervals")
        path = fields.child("intervals")
        intervals = tuple(_parse_interval(item, join(path, i)) for i, item in enumerate(raw))
        config = OutageSourceConfig(kind, intervals=intervals)
    elif kind == "periodic":
        config = OutageSourceConfig(
            kind,
            period_s=fields.number("period_s", min=1e-3),
            duration_ms=fields.number("duration_ms", min=0),
            offset_s=read_field(OutageSourceConfig, fields, "offset_s"),
        )
    elif kind == "poisson":
        rate = fields.number("rate_hz", min=0, max=1_000)
        if fields.has("duration_ms"):
            duration = DurationConfig("constant", value_ms=fields.number("duration_ms", min=0))
        else:
            duration = _parse_duration(fields.mapping("duration"))
        config = OutageSourceConfig(kind, rate_hz=rate, duration=duration)
    elif kind == "markov":
        config = OutageSourceConfig(
            kind,
            mean_good_s=fields.number("mean_good_s", min=1e-3),
            mean_bad_ms=fields.number("mean_bad_ms", min=0, min_exclusive=True),
        )
    else:
        config = OutageSourceConfig(
            kind, trace_file=resolve_file(fields, "file", base_dir, read_outage_trace)
        )
    fields.finish()
    return config


def parse_outages(fields: Fields, *, base_dir: Path) -> OutagesConfig:
    """Read the ``outages:`` section; an absent or empty one means no outages."""
    mode = read_field(OutagesConfig, fields, "mode")
    raw_sources: list[Any] = fields.sequence("sources")
    path = fields.child("sources")
    sources = tuple(
        _parse_source(Fields(raw, join(path, i)), base_dir) for i, raw in enumerate(raw_sources)
    )
    fields.finish()
    return OutagesConfig(mode=mode, sources=sources)
