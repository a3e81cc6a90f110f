"""ACT's temporal ensembling: a chunk every tick, every prediction for a tick averaged.

Source: Zhao et al., "Learning Fine-Grained Bimanual Manipulation with Low-Cost
Hardware" (ACT, RSS 2023), §IV temporal ensemble. A chunk of ``k`` actions is
requested at every tick, indexed from the tick of its observation; the action run at
a tick is the normalised weighted average of every prediction available for it, with
weights ``exp(−m·i)``, ``i = 0`` the oldest prediction. Nothing is verified; a tick
with no prediction holds. Here queries cross the network, so a prediction that arrives
after its tick is dropped.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from spo_des.core.messages import Chunk
from spo_des.models.protocols import FloatArray
from spo_des.strategies.base import Decision, EdgeView, RequestSpec, Strategy
from spo_des.strategies.params import MAX_K, param
from spo_des.strategies.timeline import Prediction, drop, entry_of


def ensemble_weights(count: int, m: float) -> FloatArray:
    """Normalised ``exp(−m·i)`` for ``i = 0`` (oldest) … ``count − 1``."""
    weights = np.exp(-m * np.arange(count))
    return weights / weights.sum()


@dataclass(frozen=True)
class EnsembleParams:
    """ACT temporal ensembling: chunk size and the weight decay m of exp(−m·i)."""

    k: int = param(10, "chunk size: actions per request", min=1, max=MAX_K)
    m: float = param(0.01, "weight decay: prediction i weighs exp(−m·i), oldest first", min=0)


class TemporalEnsemble(Strategy):
    """``temporal_ensemble``: query every tick, run the weighted mean of the predictions."""

    kind = "temporal_ensemble"
    Params = EnsembleParams
    params: EnsembleParams
    verifies = False

    def __init__(self, params: EnsembleParams, view: EdgeView) -> None:
        super().__init__(params, view)
        self.k = params.k
        self.m = params.m
        self.timeline: dict[int, list[Prediction]] = {}  # tick → predictions, oldest first

    def horizon(self) -> int:
        return self.k

    @classmethod
    def max_horizon(cls, params: Any) -> int:
        return int(params.k)

    @classmethod
    def max_queued(cls, params: Any) -> int:
        return 0

    def depth(self) -> int:
        return len(self.timeline)

    def accept(self, chunk: Chunk) -> None:
        now_tick = self.view.current_tick()
        for index in range(chunk.horizon):
            tick = chunk.label + index
            prediction = Prediction(chunk, index, chunk.actions[index])
            if tick < now_tick:
                drop(prediction, self.view.cache, merged=False)
                continue
            bucket = self.timeline.setdefault(tick, [])
            bucket.append(prediction)
            bucket.sort(key=lambda p: (p.chunk.label, p.chunk.request_id))

    def decide(self, observation: FloatArray, now_us: int) -> Decision:
        tick = self.view.current_tick()
        decision = Decision()
        bucket = self.timeline.pop(tick, [])
        if bucket:
            weights = ensemble_weights(len(bucket), self.m)
            action = np.tensordot(weights, np.asarray([p.action for p in bucket]), axes=1)
            for older in bucket[:-1]:
                drop(older, self.view.cache, merged=True)
            newest = bucket[-1]
            entry = entry_of(Prediction(newest.chunk, newest.index, action), self.alignment)
            error, outside, culprit = self.check(observation, entry)
            decision = Decision(entry, error, outside, culprit)
        decision.request = RequestSpec(self.k, label=tick)
        decision.empty = not bucket
        return decision

    @property
    def alignment(self) -> str:
        return self.view.cache.alignment
