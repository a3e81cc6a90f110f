"""The only coupling between the simulator kernel and the models and worlds it drives.

``Policy`` and ``WorldModel`` are what the cloud runs. Both calls are batched: row ``i``
of the output belongs to row ``i`` of the input. Arrays are float64, ``d_s`` the task's
state size, ``d_a`` its action size. A model's lifecycle is declared here too:
``Episodic`` (state of its own that each episode starts afresh, the oracle's replica),
``Closable`` (resources to release) and ``Replicated`` (a physics world of its own);
callers go through ``begin_episode``, ``close_model`` and ``replica_steps``. ``World``
is what the edge drives (``spo_des.robot.World`` is one), so the kernel itself never
imports PyBullet (design.md §1.2).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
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


@runtime_checkable
class Episodic(Protocol):
    """A model with state of its own across calls: each episode starts it afresh."""

    def begin_episode(self) -> None:
        """Make it as freshly built, so that no episode depends on the ones before
        (design.md §4.7)."""
        ...


@runtime_checkable
class Closable(Protocol):
    """A model (or task) holding resources to release: a PyBullet client, a process."""

    def close(self) -> None: ...


@runtime_checkable
class Replicated(Protocol):
    """A model that steps a physics world of its own (the oracle's replica)."""

    @property
    def world(self) -> PhysicsCounted: ...


@runtime_checkable
class PhysicsCounted(Protocol):
    """A physics world that counts its ``stepSimulation`` calls."""

    @property
    def physics_steps(self) -> int: ...


def begin_episode(model: object) -> None:
    """Start an episode on ``model``: its ``begin_episode`` if it is ``Episodic``."""
    if isinstance(model, Episodic):
        model.begin_episode()


def close_model(model: object) -> None:
    """Release what ``model`` holds, if it is ``Closable``."""
    if isinstance(model, Closable):
        model.close()


def replica_steps(model: object) -> int:
    """The physics steps ``model``'s own world took (0: a model without one)."""
    return model.world.physics_steps if isinstance(model, Replicated) else 0


class RestThresholds(Protocol):
    """Speeds below which every part of the cell counts as at rest (all strict ``<``).

    ``spo_des.scenario.QuiescenceConfig`` is one, with the measured defaults of
    ``spo_des.core.constants``; ``spo_des.robot.rest`` judges a state against it.
    """

    @property
    def joint_vel_rad_s(self) -> float: ...
    @property
    def finger_vel_m_s(self) -> float: ...
    @property
    def linear_m_s(self) -> float: ...
    @property
    def angular_rad_s(self) -> float: ...


class StateLayout(Protocol):
    """A task as the edge sees it: the named parts of its state vector."""

    def components(self) -> dict[str, slice]: ...


@runtime_checkable
class World(Protocol):
    """The edge's world: one robot cell, stepped one control tick at a time (design.md §2.3)."""

    @property
    def task(self) -> StateLayout: ...

    def state(self) -> FloatArray:
        """The true state ``[d_s]``."""
        ...

    def apply(self, action: FloatArray) -> None:
        """Command ``action`` (``[d_a]``) for the coming step."""

    def step(self) -> None:
        """Advance one control tick."""

    def hold_at_rest(self, action: FloatArray, rest: RestThresholds) -> bool:
        """Carry a quiescent hold's tick over unstepped (design.md §4.9); True if it did."""
        ...

    def push(self, target: str, impulse_ns: Sequence[float]) -> None:
        """An instantaneous impulse (N·s) on ``target`` (design.md §4.4)."""

    def evaluate(self) -> tuple[bool, int]:
        """(success, sub-goals done) on the true state."""
        ...

    def peak_contact_force_n(self) -> float:
        """The largest contact force (N) of the last step."""
        ...


class SimSnapshot(Protocol):
    """A world's complete simulator state at one tick (``World.snapshot``): the simulator's
    privileged channel for ``model.sync: exact`` (design.md §4.10), never on the wire."""

    @property
    def state(self) -> FloatArray:
        """The true state vector at that tick."""
        ...


@runtime_checkable
class Snapshotting(Protocol):
    """A world that can give its complete simulator state (``robot.World`` can)."""

    def snapshot(self) -> SimSnapshot: ...


@runtime_checkable
class SpreadModel(Protocol):
    """A world model that knows the size of its own error (design.md §3.12)."""

    def spread(self, model_steps: Sequence[int]) -> FloatArray:
        """The predicted RMS error, in the tube's units, of a state ``model_steps[j]``
        world-model steps from the observation it was predicted from."""
        ...


@dataclass(frozen=True)
class SpreadQuery:
    """One rollout, as a model that reads its error off the rollout itself is asked it.

    The rollout began at ``origin`` (the observation, or the state exact sync gave) and
    the world model then stepped ``actions[i]`` in order; state j of the chunk is
    ``model_steps[j]`` of those steps from ``origin``. ``weights[j]`` is the tube's ``W``
    for the check of state j.
    """

    origin: FloatArray
    actions: FloatArray
    model_steps: Sequence[int]
    weights: FloatArray


@runtime_checkable
class RolloutSpreadModel(Protocol):
    """A world model whose error depends on where the rollout went: an ensemble, whose
    members' disagreement along the same actions is its spread (design.md §3.12)."""

    def rollout_spread(self, query: SpreadQuery) -> FloatArray:
        """The predicted RMS of the tube's weighted distance ``e`` between the chunk's
        state j and the truth, one value per ``query.model_steps[j]``."""
        ...


@runtime_checkable
class SyncedWorldModel(WorldModel, Protocol):
    """A world model that can start a rollout from the edge's own simulator state."""

    def sync(self, snapshot: SimSnapshot) -> FloatArray:
        """Become the world of ``snapshot``; its true state vector is returned."""
        ...
