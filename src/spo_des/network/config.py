"""What a scenario's ``network:`` section says about the two links.

A link's settings are built in layers, later ones overriding only what they name:
the ``network:`` shorthand netem string, the shorthand ``rtt_ms``/``jitter_ms``/
``distribution``, the link's own netem string, then the link's explicit fields. This
lets a sweep move ``network.rtt_ms`` while a link keeps, say, its own loss.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from spo_des.network.files import read_mahimahi, read_samples_ms
from spo_des.network.netem import parse_netem
from spo_des.network.outage_config import (
    DurationConfig,
    OutagesConfig,
    OutageSourceConfig,
    parse_outages,
)
from spo_des.schema.fields import FieldError, Fields, check_string
from spo_des.schema.files import resolve_file

__all__ = [
    "DELAY_DISTRIBUTIONS",
    "DelayConfig",
    "DurationConfig",
    "LinkConfig",
    "LossConfig",
    "NetworkConfig",
    "OutageSourceConfig",
    "OutagesConfig",
    "parse_network",
    "parse_outages",
]

DELAY_DISTRIBUTIONS = (
    "constant",
    "uniform",
    "normal",
    "lognormal",
    "pareto",
    "paretonormal",
    "empirical",
)
LOSS_MODELS = ("none", "random", "gemodel")
TRANSPORTS = ("reliable", "unreliable")
ORDERINGS = ("fifo", "none")


@dataclass(frozen=True)
class DelayConfig:
    """One-way delay per packet: ``mean_ms`` and ``jitter_ms`` with netem's meaning.

    For ``uniform`` the jitter is the half-width; for the others the standard deviation;
    ``empirical`` draws the samples of ``samples_file`` (ms) and ignores mean/jitter.
    """

    distribution: str = "constant"
    mean_ms: float = 0.0
    jitter_ms: float = 0.0
    correlation: float = 0.0
    samples_file: str | None = None


@dataclass(frozen=True)
class LossConfig:
    """Packet loss: ``random`` loses with probability ``p``; ``gemodel`` is netem's
    Gilbert–Elliott (p: Good→Bad, r: Bad→Good, 1-h: loss in Bad, 1-k: loss in Good)."""

    model: str = "none"
    p: float = 0.0
    r: float = 0.0
    one_minus_h: float = 0.0
    one_minus_k: float = 0.0


@dataclass(frozen=True)
class LinkConfig:
    delay: DelayConfig = DelayConfig()
    loss: LossConfig = LossConfig()
    transport: str = "reliable"
    rto_ms: float = 200.0
    ordering: str = "fifo"
    bandwidth_mbps: float | None = None
    trace_file: str | None = None
    header_bytes: int = 40


@dataclass(frozen=True)
class NetworkConfig:
    uplink: LinkConfig = LinkConfig()
    downlink: LinkConfig = LinkConfig()


_DELAY_KEYS = ("distribution", "mean_ms", "jitter_ms", "correlation", "samples_file")
_LOSS_KEYS = ("p", "r", "one_minus_h", "one_minus_k")


def _read_delay(fields: Fields, base_dir: Path, out: dict[str, Any]) -> None:
    if fields.has("distribution"):
        out["distribution"] = fields.string("distribution", choices=DELAY_DISTRIBUTIONS)
    for name in ("mean_ms", "jitter_ms"):
        if fields.has(name):
            out[name] = fields.number(name, min=0)
    if fields.has("correlation"):
        out["correlation"] = fields.number("correlation", min=0, max=1)
    if fields.has("samples_file"):
        out["samples_file"] = resolve_file(fields, "samples_file", base_dir, read_samples_ms)
        out.setdefault("distribution", "empirical")
    fields.finish()


def _read_loss(fields: Fields, out: dict[str, Any]) -> None:
    if fields.has("model"):
        out["loss_model"] = fields.string("model", choices=LOSS_MODELS)
    for name in _LOSS_KEYS:
        if fields.has(name):
            out[name] = fields.number(name, min=0, max=1)
    if "loss_model" not in out and "p" in out:
        out["loss_model"] = "random"
    fields.finish()


def _read_link_fields(fields: Fields, base_dir: Path) -> dict[str, Any]:
    """The explicit fields of a link mapping, over its own ``netem:`` string."""
    out: dict[str, Any] = {}
    if fields.has("netem"):
        out.update(parse_netem(fields.string("netem"), fields.child("netem")))
    delay: dict[str, Any] = {}
    _read_delay(fields.mapping("delay"), base_dir, delay)
    out.update(delay)
    _read_loss(fields.mapping("loss"), out)
    if fields.has("transport"):
        out["transport"] = fields.string("transport", choices=TRANSPORTS)
    if fields.has("rto_ms"):
        out["rto_ms"] = fields.number("rto_ms", min=0, min_exclusive=True)
    if fields.has("ordering"):
        out["ordering"] = fields.string("ordering", choices=ORDERINGS)
    if fields.has("bandwidth_mbps"):
        out["bandwidth_mbps"] = fields.optional_number("bandwidth_mbps", min=1e-9)
    if fields.has("trace_file"):
        out["trace_file"] = resolve_file(fields, "trace_file", base_dir, read_mahimahi)
    if fields.has("header_bytes"):
        out["header_bytes"] = fields.integer("header_bytes", min=0, max=65_535)
    fields.finish()
    return out


def _read_link(fields: Fields, name: str, base_dir: Path) -> dict[str, Any]:
    raw = fields.value(name, None)
    if raw is None:
        return {}
    if isinstance(raw, str):
        return parse_netem(raw, fields.child(name))
    return _read_link_fields(Fields(raw, fields.child(name)), base_dir)


def _written(settings: dict[str, Any], names: tuple[str, ...], kind: type) -> dict[str, Any]:
    """The settings among ``names`` that some layer wrote; the rest keep their defaults."""
    return {name: kind(settings[name]) for name in names if name in settings}


def _build_link(settings: dict[str, Any], path: str) -> LinkConfig:
    """Resolve the layered settings into a LinkConfig: what no layer wrote keeps the
    dataclass's default, but for netem's own rule that jitter without a distribution
    is uniform."""
    jitter = float(settings.get("jitter_ms", DelayConfig.jitter_ms))
    distribution = settings.get("distribution") or (
        "uniform" if jitter > 0 else DelayConfig.distribution
    )
    mean = settings.get("mean_ms", DelayConfig.mean_ms)
    if distribution == "constant" and jitter > 0:
        raise FieldError(join_path(path, "delay"), "a constant delay cannot have jitter_ms > 0")
    if distribution == "empirical" and settings.get("samples_file") is None:
        raise FieldError(join_path(path, "delay.samples_file"), "empirical delay needs a file")
    if distribution == "lognormal" and jitter > 0 and mean <= 0:
        raise FieldError(join_path(path, "delay.mean_ms"), "lognormal delay needs mean_ms > 0")
    delay = DelayConfig(
        distribution=check_string(distribution, join_path(path, "delay.distribution")),
        jitter_ms=jitter,
        samples_file=settings.get("samples_file"),
        **_written(settings, ("mean_ms", "correlation"), float),
    )
    loss = LossConfig(
        **({"model": settings["loss_model"]} if "loss_model" in settings else {}),
        **_written(settings, _LOSS_KEYS, float),
    )
    return LinkConfig(
        delay=delay,
        loss=loss,
        bandwidth_mbps=settings.get("bandwidth_mbps"),
        trace_file=settings.get("trace_file"),
        **_written(settings, ("transport", "ordering"), str),
        **_written(settings, ("rto_ms",), float),
        **_written(settings, ("header_bytes",), int),
    )


def join_path(path: str, name: str) -> str:
    return f"{path}.{name}" if path else name


def _read_shorthand(fields: Fields) -> dict[str, Any]:
    """``network.netem`` then ``rtt_ms``/``jitter_ms``/``distribution``, for both links."""
    out: dict[str, Any] = {}
    if fields.has("netem"):
        out.update(parse_netem(fields.string("netem"), fields.child("netem")))
    if fields.has("rtt_ms"):
        out["mean_ms"] = fields.number("rtt_ms", min=0) / 2.0
        out.setdefault("jitter_ms", 0.0)
    if fields.has("jitter_ms"):
        out["jitter_ms"] = fields.number("jitter_ms", min=0)
    if fields.has("distribution"):
        out["distribution"] = fields.string("distribution", choices=DELAY_DISTRIBUTIONS[:-1])
    return out


def parse_network(fields: Fields, *, base_dir: Path) -> NetworkConfig:
    """Read the ``network:`` section (see the module docstring for the layering)."""
    shorthand = _read_shorthand(fields)
    links = {}
    for name in ("uplink", "downlink"):
        settings = dict(shorthand)
        settings.update(_read_link(fields, name, base_dir))
        links[name] = _build_link(settings, fields.child(name))
    fields.finish()
    return NetworkConfig(uplink=links["uplink"], downlink=links["downlink"])
