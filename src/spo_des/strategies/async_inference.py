"""LeRobot's asynchronous inference: a queue threshold, must-go observations, aggregation.

Source: LeRobot's async inference (``RobotClient``/``PolicyServer``, "SmolVLA:
efficient asynchronous inference", Shukor et al. 2025). The client sends an
observation on every tick while ``queue / actions_per_chunk ≤ chunk_size_threshold``;
one sent on an empty queue is marked must-go. Timesteps count executed actions, so an
observation carries the timestep of the next action and the returned chunk is indexed
from it. Actions at or before the last executed timestep are dropped; where the new
chunk overlaps the queue the two are merged with ``aggregate``. Nothing is verified.

The server keeps only the latest observation that waits for a slot (a must-go one is
never replaced): ``CloudServer`` replaces a robot's waiting replaceable request. Its
joint-space similarity filter for non-must-go observations is not modelled.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from spo_des.core.messages import Chunk
from spo_des.models.protocols import FloatArray
from spo_des.strategies.base import Decision, EdgeView, RequestSpec, Strategy
from spo_des.strategies.params import MAX_K, param
from spo_des.strategies.timeline import Prediction, drop, entry_of

Aggregate = Callable[[FloatArray, FloatArray], FloatArray]

#: LeRobot's aggregate functions, (old, new) → merged.
AGGREGATES: dict[str, Aggregate] = {
    "weighted_average": lambda old, new: 0.3 * old + 0.7 * new,
    "latest_only": lambda old, new: new,
    "average": lambda old, new: 0.5 * old + 0.5 * new,
    "conservative": lambda old, new: 0.7 * old + 0.3 * new,
}


@dataclass(frozen=True)
class AsyncParams:
    """LeRobot async inference: chunk size, queue threshold, how overlaps are merged."""

    actions_per_chunk: int = param(10, "chunk size: actions per request", min=1, max=MAX_K)
    chunk_size_threshold: float = param(
        0.5, "send while queue / actions_per_chunk ≤ this", min=0, max=1
    )
    aggregate: str = param(
        "weighted_average", "how overlapping predictions are merged", choices=tuple(AGGREGATES)
    )


class AsyncThreshold(Strategy):
    """``async_threshold``: keep the action queue topped up, merge overlapping chunks."""

    kind = "async_threshold"
    Params = AsyncParams
    params: AsyncParams
    verifies = False

    def __init__(self, params: AsyncParams, view: EdgeView) -> None:
        super().__init__(params, view)
        self.k = params.actions_per_chunk
        self.threshold = params.chunk_size_threshold
        self.aggregate = AGGREGATES[params.aggregate]
        self.queue: dict[int, Prediction] = {}  # timestep → the action that will run
        self.next_timestep = 0  # = executed actions so far
        self._must_go_armed = True  # one must-go per received chunk, as LeRobot's client

    def horizon(self) -> int:
        return self.k

    @classmethod
    def max_horizon(cls, params: Any) -> int:
        return int(params.actions_per_chunk)

    @classmethod
    def max_queued(cls, params: Any) -> int:
        return 0

    def depth(self) -> int:
        return len(self.queue)

    def accept(self, chunk: Chunk) -> None:
        """Index from the observation's timestep; drop the past, merge the overlap."""
        cache = self.view.cache
        self._must_go_armed = True
        for index in range(chunk.horizon):
            timestep = chunk.label + index
            new = Prediction(chunk, index, chunk.actions[index])
            if timestep < self.next_timestep:
                drop(new, cache, merged=False)
                continue
            old = self.queue.get(timestep)
            if old is not None:
                drop(old, cache, merged=True)
                new = Prediction(chunk, index, self.aggregate(old.action, new.action))
            self.queue[timestep] = new

    def decide(self, observation: FloatArray, now_us: int) -> Decision:
        label = self.next_timestep  # the observation is of the state action `label` meets
        decision = Decision()
        prediction = self.queue.pop(label, None)
        if prediction is not None:
            entry = entry_of(prediction, self.view.cache.alignment)
            error, outside, culprit = self.check(observation, entry)
            decision = Decision(entry, error, outside, culprit)
            self.next_timestep += 1
        if len(self.queue) / self.k <= self.threshold:
            self._send(decision, label)
        return decision

    def _send(self, decision: Decision, label: int) -> None:
        empty = not self.queue
        must_go = empty and self._must_go_armed
        if must_go:
            self._must_go_armed = False
        decision.request = RequestSpec(
            self.k, from_hold=empty and decision.entry is None, replaceable=not must_go, label=label
        )
        decision.empty = empty
