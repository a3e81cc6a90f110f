"""Orchestration strategies: the contract (``base``), their parameters and the registry."""

from __future__ import annotations

from spo_des.strategies.base import Decision, EdgeView, RequestSpec, Strategy
from spo_des.strategies.params import NoParams, ParamError, param
from spo_des.strategies.registry import (
    STRATEGIES,
    NotAStrategy,
    make_strategy,
    resolve_strategy,
)

__all__ = [
    "STRATEGIES",
    "Decision",
    "EdgeView",
    "NoParams",
    "NotAStrategy",
    "ParamError",
    "RequestSpec",
    "Strategy",
    "make_strategy",
    "param",
    "resolve_strategy",
]
