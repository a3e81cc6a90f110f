"""LeRobot's asynchronous inference: a queue threshold, must-go observations, aggregation.

Source: LeRobot's async inference (lerobot @7427f318, ``src/lerobot/async_inference/``
``robot_client.py`` and ``policy_server.py``; "SmolVLA: efficient asynchronous
inference", Shukor et al. 2025); the fidelity table is in docs/strategies.md. The
client sends an observation on every tick while ``queue / actions_per_chunk ≤
chunk_size_threshold``, after the tick's action; one sent on an empty queue is marked
must-go, once per received chunk. Timesteps count executed actions: an observation is
labelled with the last executed one, ``max(latest_action, 0)``, and the returned chunk
is indexed from it. An incoming chunk rebuilds the queue: its actions at or before the
last executed timestep are dropped, the others are merged with ``aggregate`` where the
queue holds the same timestep, and queued actions the chunk does not cover go. Nothing
is verified.

The server (``spo_des.sim.policy_server``) keeps at most one waiting observation and
serves it only when the client's ``GetActions`` call (a :class:`~spo_des.core.messages.Pull`,
sent by the edge at the start and whenever a reply reaches it) asks, so each robot
has one inference in flight.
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
    pulls = True

    def __init__(self, params: AsyncParams, view: EdgeView) -> None:
        super().__init__(params, view)
        self.k = params.actions_per_chunk
        self.threshold = params.chunk_size_threshold
        self.aggregate = AGGREGATES[params.aggregate]
        self.queue: dict[int, Prediction] = {}  # timestep → the action that will run
        self.latest_action = -1  # the last executed timestep (LeRobot's ``latest_action``)
        self._must_go = True  # one must-go per received chunk, as LeRobot's client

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
        """Rebuild the queue from the chunk: drop the past, merge the overlap (LeRobot's)."""
        cache = self.view.cache
        self._must_go = True
        rebuilt: dict[int, Prediction] = {}
        for index in range(chunk.horizon):
            timestep = chunk.label + index
            new = Prediction(chunk, index, chunk.actions[index])
            if timestep <= self.latest_action:
                drop(new, cache, merged=False)
                continue
            old = self.queue.pop(timestep, None)
            if old is not None:
                drop(old, cache, merged=True)
                new = Prediction(chunk, index, self.aggregate(old.action, new.action))
            rebuilt[timestep] = new
        for left in self.queue.values():  # queued steps the chunk does not cover
            drop(left, cache, merged=False)
        self.queue = rebuilt

    def decide(self, observation: FloatArray, now_us: int) -> Decision:
        decision = Decision()
        if self.queue:
            timestep = min(self.queue)  # LeRobot's queue runs in timestep order
            entry = entry_of(self.queue.pop(timestep), self.view.cache.alignment)
            error, outside, culprit = self.check(observation, entry)
            decision = Decision(entry, error, outside, culprit)
            self.latest_action = timestep
        if len(self.queue) / self.k <= self.threshold:
            self._send(decision)
        return decision

    def _send(self, decision: Decision) -> None:
        """The observation of this tick, sent after its action, labelled as LeRobot does."""
        empty = not self.queue
        must_go = empty and self._must_go
        if must_go:
            self._must_go = False
        decision.request = RequestSpec(
            self.k,
            from_hold=empty and decision.entry is None,
            awaits_pull=True,
            must_go=must_go,
            label=max(self.latest_action, 0),
        )
        decision.empty = empty
