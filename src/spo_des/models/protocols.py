"""The only coupling between the simulator kernel and the models it drives.

Both calls are batched: row ``i`` of the output belongs to row ``i`` of the input.
Arrays are float64, ``d_s`` the task's state size, ``d_a`` its action size.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


@runtime_checkable
class Policy(Protocol):
    """Maps states to the actions to apply at them."""

    def act(self, states: FloatArray) -> FloatArray:
        """``states[N, d_s]`` → ``actions[N, d_a]``."""
        ...


@runtime_checkable
class WorldModel(Protocol):
    """Predicts the state one control tick after applying an action."""

    def step(self, states: FloatArray, actions: FloatArray) -> FloatArray:
        """``states[N, d_s]``, ``actions[N, d_a]`` → ``next_states[N, d_s]``."""
        ...


class SimSnapshot(Protocol):
    """A world's complete simulator state at one tick (``World.snapshot``): the simulator's
    privileged channel for ``model.sync: exact`` (design.md §4.10), never on the wire."""

    @property
    def state(self) -> FloatArray:
        """The true state vector at that tick."""
        ...


@runtime_checkable
class SyncedWorldModel(WorldModel, Protocol):
    """A world model that can start a rollout from the edge's own simulator state."""

    def sync(self, snapshot: SimSnapshot) -> FloatArray:
        """Become the world of ``snapshot``; its true state vector is returned."""
        ...
