"""The one registry of strategies: built-in kinds, entry points, and ``module:Class`` paths.

A scenario names a strategy by its kind (``spo``), by the name a third-party package
registered under the ``spo_des.strategies`` entry-point group, or by an import path
``my_pkg.my_module:MyStrategy``. Each resolves to a :class:`Strategy` subclass whose
``Params`` dataclass gives the scenario reader its fields and defaults, the docs table
and ``spo-des list``.
"""

from __future__ import annotations

from typing import Any

from spo_des.core.plugins import PluginError, describe_object, find
from spo_des.strategies.async_inference import AsyncThreshold
from spo_des.strategies.base import Strategy
from spo_des.strategies.blocking import Blocking
from spo_des.strategies.cached import (
    FixedTenStepCache,
    OpenLoopChunk,
    SpeculativePolicyOrchestration,
    TopOneSpeculativeCache,
)
from spo_des.strategies.ensemble import TemporalEnsemble
from spo_des.strategies.frozen_prefix import FrozenPrefixBlend
from spo_des.strategies.params import ParamSpec, param_specs
from spo_des.strategies.pipelined import PipelinedSPO
from spo_des.strategies.uncertain import UncertainSPO

STRATEGY_GROUP = "spo_des.strategies"

#: The built-in kinds, in the order ``spo-des list`` and the docs show them.
STRATEGIES: dict[str, type[Strategy]] = {
    cls.kind: cls
    for cls in (
        Blocking,
        TopOneSpeculativeCache,
        FixedTenStepCache,
        SpeculativePolicyOrchestration,
        UncertainSPO,
        OpenLoopChunk,
        PipelinedSPO,
        AsyncThreshold,
        TemporalEnsemble,
        FrozenPrefixBlend,
    )
}


class NotAStrategy(PluginError):
    """A strategy name that resolves to nothing usable; the message says why."""


def resolve_strategy(name: str) -> type[Strategy]:
    """The strategy class a scenario's ``strategy:`` names; NotAStrategy says what is wrong."""
    if name in STRATEGIES:
        return STRATEGIES[name]
    expected = (
        f"one of {', '.join(STRATEGIES)}, a name registered under the "
        f"{STRATEGY_GROUP!r} entry points, or 'package.module:StrategyClass'"
    )
    found = find(name, STRATEGY_GROUP, "StrategyClass", expected, NotAStrategy)
    if not (isinstance(found, type) and issubclass(found, Strategy)):
        raise NotAStrategy(
            f"{name!r} is {describe_object(found)}, not a subclass of spo_des.Strategy"
        )
    if getattr(found, "__abstractmethods__", None):
        missing = ", ".join(sorted(found.__abstractmethods__))
        raise NotAStrategy(f"{name!r} does not implement {missing}")
    try:
        param_specs(found.Params)
    except TypeError as error:
        raise NotAStrategy(f"{name!r}: its Params: {error}") from None
    return found


def strategy_params(name: str) -> tuple[ParamSpec, ...]:
    """The parameters the strategy ``name`` takes, in declaration order."""
    return param_specs(resolve_strategy(name).Params)


def make_strategy(name: str, values: dict[str, Any], view: Any) -> Strategy:
    """The strategy ``name`` with its scenario parameters."""
    cls = resolve_strategy(name)
    return cls(cls.Params(**values), view)


def parameter_table() -> str:
    """The docs' table of every built-in kind's parameters (docs/strategies.md)."""
    lines = [
        "| kind | parameter | type | default | allowed | meaning |",
        "|---|---|---|---|---|---|",
    ]
    for kind, cls in STRATEGIES.items():
        specs = param_specs(cls.Params)
        if not specs:
            lines.append(f"| `{kind}` | – | | | | no parameters |")
        for spec in specs:
            lines.append(
                f"| `{kind}` | `{spec.name}` | {spec.type_text()} | {spec.default_text()} "
                f"| {spec.range_text()} | {spec.doc} |"
            )
    return "\n".join(lines)


def listing() -> str:
    """``spo-des list``'s strategies: each kind with its parameters and defaults."""
    lines = []
    for kind, cls in STRATEGIES.items():
        specs = param_specs(cls.Params)
        text = ", ".join(f"{s.name}={s.default_doc or s.default}" for s in specs) or "–"
        lines.append(f"  {kind:<20}{text}")
    return "\n".join(lines)
