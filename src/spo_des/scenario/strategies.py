"""The strategies a scenario compares: labels, kinds and each kind's parameters.

A kind's parameters are read from its parameter dataclass (``Strategy.Params``, see
``spo_des.strategies.params``): every field's type, default and bounds are declared
there once. A kind is a built-in name (``spo``), a name registered under the
``spo_des.strategies`` entry points, or an import path ``my_pkg.my_module:MyStrategy``
(``spo_des.strategies.registry``). A label names one configured strategy in results
and reports; it is also the kind unless the entry says ``strategy: <kind>``
(``spo_k20: {strategy: spo, k_max: 20}``), so one kind can be compared with itself
under different parameters.
"""

from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from spo_des.schema.fields import FieldError, Fields, check_integer, check_string
from spo_des.strategies.params import MAX_K, ParamError, ParamSpec, param_specs
from spo_des.strategies.registry import STRATEGIES, NotAStrategy, resolve_strategy, strategy_params

if TYPE_CHECKING:
    from spo_des.strategies.base import EdgeView, Strategy

#: Labels end up in file names, table columns and figure legends.
_LABEL = re.compile(r"^[A-Za-z][A-Za-z0-9_\-]*$")

__all__ = ["MAX_K", "STRATEGY_PARAMS", "StrategySpec", "parse_strategies", "parse_strategy"]

#: The built-in kinds, each with its parameters (name → ParamSpec), in the registry's order.
STRATEGY_PARAMS: dict[str, tuple[ParamSpec, ...]] = {
    kind: strategy_params(kind) for kind in STRATEGIES
}


@dataclass(frozen=True)
class StrategySpec:
    """One strategy to run: its label, its kind, and that kind's ``Params`` instance
    (checked, defaults filled). The kind is resolved to its class once, when the
    scenario is read; ``make`` builds the strategy of an episode from both."""

    label: str
    kind: str
    params: Any  # the kind's Params dataclass
    strategy: type[Strategy] = field(compare=False, repr=False)

    def values(self) -> dict[str, Any]:
        """The parameters by name, as a scenario file writes them."""
        values: dict[str, Any] = dataclasses.asdict(self.params)
        return values

    def make(self, view: EdgeView) -> Strategy:
        """The episode's strategy, seeing the edge through ``view``."""
        return self.strategy(self.params, view)


def _bound(bound: Any, read: dict[str, Any]) -> Any:
    """A bound as written in ``param``: a number, or the name of an earlier parameter."""
    return read[bound] if isinstance(bound, str) else bound


def _read_param(fields: Fields, spec: ParamSpec, read: dict[str, Any]) -> Any:
    low, high = _bound(spec.min, read), _bound(spec.max, read)
    if spec.kind == "int":
        return fields.integer(spec.name, spec.default, min=low, max=high)
    if spec.kind == "float":
        return fields.number(spec.name, spec.default, min=low, max=high)
    if spec.kind == "str":
        return fields.string(spec.name, spec.default, choices=spec.choices)
    raw = fields.value(spec.name, spec.default)  # int_or_auto
    if raw == "auto":
        return "auto"
    try:
        return check_integer(raw, fields.child(spec.name), min=low, max=high)
    except FieldError as error:
        floor = "" if low is None else f" ≥ {low}"
        raise FieldError(error.path, f"expected an integer{floor} or 'auto'") from None


def read_params(cls: type[Strategy], fields: Fields) -> Any:
    """The parameters of the strategy ``cls`` from ``fields``, as its ``Params`` instance."""
    read: dict[str, Any] = {}
    for spec in param_specs(cls.Params):
        if spec.default is None and not fields.has(spec.name):
            fields.value(spec.name, None)  # computed by the class from the others
            continue
        read[spec.name] = _read_param(fields, spec, read)
    try:
        params = cls.Params(**read)
    except ParamError as error:
        blamed = next((n for n in error.names if fields.has(n)), error.names[0])
        raise FieldError(fields.child(blamed), error.message) from None
    return params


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
        kind = check_string(written, fields.child("strategy"))
    elif label in STRATEGY_PARAMS:
        kind = label
    else:
        raise FieldError(
            fields.path,
            f"{label!r} is not a strategy kind ({known}); name the kind with `strategy:`",
        )
    try:
        cls = resolve_strategy(kind)  # the one resolution of this entry
    except NotAStrategy as error:
        raise FieldError(fields.child("strategy"), str(error)) from None
    params = read_params(cls, fields)
    fields.finish()
    return StrategySpec(label, kind, params, cls)


def parse_strategies(fields: Fields) -> tuple[StrategySpec, ...]:
    """The ``strategies:`` section; absent means every kind with its defaults."""
    if not fields.has("strategies") or fields.raw["strategies"] is None:
        fields.value("strategies", None)
        return tuple(_default_spec(kind) for kind in DEFAULT_STRATEGIES)
    section = fields.mapping("strategies")
    if not section.raw:
        raise FieldError(section.path, "expected at least one strategy")
    specs = tuple(parse_strategy(label, section.mapping(label)) for label in section.raw)
    section.finish()
    return specs


def _default_spec(kind: str) -> StrategySpec:
    cls = resolve_strategy(kind)
    return StrategySpec(kind, kind, read_params(cls, Fields({}, "")), cls)


def strategy_document(spec: StrategySpec) -> dict[str, Any]:
    """The entry that reads back as ``spec`` (the kind always written out)."""
    return {"strategy": spec.kind, **spec.values()}
