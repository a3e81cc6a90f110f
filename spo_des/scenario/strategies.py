"""The strategies a scenario compares: the one list of kinds and their parameters.

A new strategy kind is one entry in :data:`STRATEGY_PARAMS`: a function that reads
that kind's parameters (with their defaults) from a :class:`Fields` and returns them
as a plain dict. A label names one configured strategy in results and reports; it is
also the kind unless the entry says ``strategy: <kind>`` (``spo_k20: {strategy: spo,
k_max: 20}``), so one kind can be compared with itself under different parameters.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from spo_des.schema.fields import FieldError, Fields, check_integer, check_string

#: Labels end up in file names, table columns and figure legends.
_LABEL = re.compile(r"^[A-Za-z][A-Za-z0-9_\-]*$")
#: Most steps a strategy may predict, send or wait for (the paper uses up to 50).
MAX_K = 10_000


@dataclass(frozen=True)
class StrategySpec:
    """One strategy to run: its label, its kind and that kind's parameters (defaults filled)."""

    label: str
    kind: str
    params: dict[str, Any] = field(default_factory=dict)


def _no_params(fields: Fields) -> dict[str, Any]:
    return {}


def _fixed_k(fields: Fields) -> dict[str, Any]:
    return {"k": fields.integer("k", 10, min=1, max=MAX_K)}


def _spo(fields: Fields) -> dict[str, Any]:
    """SPO's Adaptive Horizon Scaling bounds: K starts at k_min and grows by beta per hit."""
    k_min = fields.integer("k_min", 2, min=1, max=MAX_K)
    k_max = fields.integer("k_max", 10, min=1, max=MAX_K)
    if k_max < k_min:
        # Blame the bound that the file wrote; if both were written, the upper one.
        name = "k_min" if fields.has("k_min") and not fields.has("k_max") else "k_max"
        raise FieldError(fields.child(name), f"k_min ({k_min}) must not exceed k_max ({k_max})")
    return {"k_min": k_min, "k_max": k_max, "beta": fields.integer("beta", 1, min=1, max=MAX_K)}


def _spo_pipelined(fields: Fields) -> dict[str, Any]:
    """AHS bounds (``k_max`` a number or ``auto``) and the prefetch margin over SRTT."""
    k_min = fields.integer("k_min", 2, min=1, max=MAX_K)
    raw_k_max = fields.value("k_max", 10)
    k_max: int | str
    if raw_k_max == "auto":
        k_max = "auto"
    else:
        try:
            k_max = check_integer(raw_k_max, fields.child("k_max"), min=1, max=MAX_K)
        except FieldError as error:
            raise FieldError(error.path, "expected an integer ≥ 1 or 'auto'") from None
        if k_max < k_min:
            raise FieldError(
                fields.child("k_max"), f"k_min ({k_min}) must not exceed k_max ({k_max})"
            )
    return {
        "k_min": k_min,
        "k_max": k_max,
        "beta": fields.integer("beta", 1, min=1, max=MAX_K),
        "rttvar_gain": fields.number("rttvar_gain", 4.0, min=0),
        "margin_ms": fields.number("margin_ms", 0.0, min=0),
        "k_max_cap": fields.integer("k_max_cap", 50, min=k_min, max=MAX_K),
    }


AGGREGATES = ("weighted_average", "latest_only", "average", "conservative")


def _async_threshold(fields: Fields) -> dict[str, Any]:
    """LeRobot async inference: chunk size, queue threshold, how overlaps are merged."""
    return {
        "actions_per_chunk": fields.integer("actions_per_chunk", 10, min=1, max=MAX_K),
        "chunk_size_threshold": fields.number("chunk_size_threshold", 0.5, min=0, max=1),
        "aggregate": fields.string("aggregate", "weighted_average", choices=AGGREGATES),
    }


def _temporal_ensemble(fields: Fields) -> dict[str, Any]:
    """ACT temporal ensembling: chunk size and the weight decay m of exp(−m·i)."""
    return {"k": fields.integer("k", 10, min=1, max=MAX_K), "m": fields.number("m", 0.01, min=0)}


def _frozen_prefix_blend(fields: Fields) -> dict[str, Any]:
    """RTC's schedule: chunk size k, execution horizon s ≤ k, delay d in ticks or ``auto``."""
    k = fields.integer("k", 10, min=1, max=MAX_K)
    s = fields.integer("s", min(5, k), min=1, max=k)
    raw_d = fields.value("d", "auto")
    d: int | str = (
        "auto" if raw_d == "auto" else check_integer(raw_d, fields.child("d"), min=0, max=MAX_K)
    )
    return {"k": k, "s": s, "d": d}


#: Strategy kind → reader of its parameters. DESIGN §3 describes each kind.
STRATEGY_PARAMS: dict[str, Callable[[Fields], dict[str, Any]]] = {
    "blocking": _no_params,
    "t1sc": _no_params,
    "nftc": _fixed_k,
    "spo": _spo,
    "open_loop_chunk": _fixed_k,
    "spo_pipelined": _spo_pipelined,
    "async_threshold": _async_threshold,
    "temporal_ensemble": _temporal_ensemble,
    "frozen_prefix_blend": _frozen_prefix_blend,
}

#: What a scenario without a ``strategies:`` section compares: the paper's kinds, defaults.
DEFAULT_STRATEGIES: tuple[str, ...] = ("blocking", "t1sc", "nftc", "spo", "open_loop_chunk")


def parse_strategy(label: str, fields: Fields) -> StrategySpec:
    """One ``label: {strategy: kind, ...params}`` entry."""
    if not _LABEL.match(label):
        raise FieldError(
            fields.path, "a strategy label is a letter then letters, digits, '_' or '-'"
        )
    known = ", ".join(STRATEGY_PARAMS)
    written = fields.optional_string("strategy")
    if written is not None:
        kind = check_string(written, fields.child("strategy"), choices=tuple(STRATEGY_PARAMS))
    elif label in STRATEGY_PARAMS:
        kind = label
    else:
        raise FieldError(
            fields.path,
            f"{label!r} is not a strategy kind ({known}); name the kind with `strategy:`",
        )
    params = STRATEGY_PARAMS[kind](fields)
    fields.finish()
    return StrategySpec(label, kind, params)


def parse_strategies(fields: Fields) -> tuple[StrategySpec, ...]:
    """The ``strategies:`` section; absent means every kind with its defaults."""
    if not fields.has("strategies") or fields.raw["strategies"] is None:
        fields.value("strategies", None)
        return tuple(
            StrategySpec(kind, kind, STRATEGY_PARAMS[kind](Fields({}, "")))
            for kind in DEFAULT_STRATEGIES
        )
    section = fields.mapping("strategies")
    if not section.raw:
        raise FieldError(section.path, "expected at least one strategy")
    specs = tuple(parse_strategy(label, section.mapping(label)) for label in section.raw)
    section.finish()
    return specs


def strategy_document(spec: StrategySpec) -> dict[str, Any]:
    """The entry that reads back as ``spec`` (the kind always written out)."""
    return {"strategy": spec.kind, **spec.params}
