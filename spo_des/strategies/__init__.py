"""Orchestration strategies, by kind name."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from spo_des.strategies.async_inference import AsyncThreshold
from spo_des.strategies.base import Counters, Decision, EdgeView, Strategy
from spo_des.strategies.blocking import Blocking
from spo_des.strategies.cached import (
    FixedTenStepCache,
    OpenLoopChunk,
    SpeculativePolicyOrchestration,
    TopOneSpeculativeCache,
)
from spo_des.strategies.ensemble import TemporalEnsemble
from spo_des.strategies.frozen_prefix import FrozenPrefixBlend
from spo_des.strategies.pipelined import PipelinedSPO

STRATEGIES: dict[str, type[Strategy]] = {
    cls.kind: cls
    for cls in (
        Blocking,
        TopOneSpeculativeCache,
        FixedTenStepCache,
        SpeculativePolicyOrchestration,
        OpenLoopChunk,
        PipelinedSPO,
        AsyncThreshold,
        TemporalEnsemble,
        FrozenPrefixBlend,
    )
}


def make_strategy(kind: str, params: Mapping[str, Any], view: EdgeView) -> Strategy:
    """The strategy of ``kind`` with its scenario parameters."""
    return STRATEGIES[kind](params, view)


__all__ = ["STRATEGIES", "Counters", "Decision", "EdgeView", "Strategy", "make_strategy"]
