"""Predicted steps placed on a timeline of labels, for strategies that blend chunks.

Async inference and temporal ensembling keep several chunks' predictions for the
same step. Each prediction leaves the timeline once: the one whose entry runs is
executed, the others blended into it are ``merged``, and a prediction for a step that
is already past is ``superseded`` (both count as discarded, design.md §5.3).
"""

from __future__ import annotations

from dataclasses import dataclass

from spo_des.core.messages import Chunk
from spo_des.models.protocols import FloatArray
from spo_des.sim.cache import EdgeCache, Entry


@dataclass(frozen=True)
class Prediction:
    """Step ``index`` of ``chunk``, with the action it stands for after any blending."""

    chunk: Chunk
    index: int
    action: FloatArray


def entry_of(prediction: Prediction, alignment: str) -> Entry:
    """The entry that runs ``prediction``: counted executed on its own chunk."""
    chunk, index = prediction.chunk, prediction.index
    offset = 0 if alignment == "pre" else 1
    chunk.executed += 1
    return Entry(chunk, index, chunk.states[index + offset], prediction.action)


def drop(prediction: Prediction, cache: EdgeCache, *, merged: bool) -> None:
    """A prediction that will not run: blended into another, or for a step already past
    (counted by the edge's ``cache``)."""
    cache.discard(prediction.chunk, merged=merged)
