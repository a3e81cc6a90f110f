"""What travels over the links: requests (edge → cloud) and chunks (cloud → edge).

Wire format (design.md §2.7): a predicted step is ``d_s + d_a`` float32 values and an
observation ``d_s`` float32 values, each message plus a fixed header.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from spo_des.models.protocols import FloatArray, SimSnapshot

#: Application header: request id, horizon, timestamps, flags.
MESSAGE_HEADER_BYTES = 32
FLOAT32_BYTES = 4


@dataclass
class Request:
    """An observation sent to the cloud with the horizon the strategy asks for."""

    request_id: int
    obs_time_us: int
    observation: FloatArray
    horizon: int
    from_hold: bool  # the robot holds from this tick on: the cloud starts with SafeStop
    rollout: bool = True  # False: blocking inference, one action for the observation itself
    #: Actions the edge will still run before the new chunk takes over (pipelined
    #: prefetch): the cloud rolls the observation forward through them first.
    queued_actions: FloatArray | None = None
    #: Absolute tick index at which the chunk's first action is meant to run; -1: on arrival.
    start_tick: int = -1
    #: Async inference, LeRobot's server (design.md §3.8): the observation waits in the
    #: robot's one-place queue until a :class:`Pull` asks for a chunk.
    awaits_pull: bool = False
    #: LeRobot's must-go flag: the server's timestep filter lets the observation through.
    must_go: bool = False
    #: Which robot sent it (fleet): the cloud replaces only that robot's waiting request.
    robot: int = 0
    label: int = 0  # a timestep label returned with the chunk (async inference)
    #: The robot rests in a hold whose predicted rest just missed (design.md §3.11): the
    #: chunk starts at the observation itself, with no SafeStop rolled out before it.
    from_rest: bool = False
    #: ``model.sync: exact``: the edge world's complete simulator state at the tick of
    #: the observation, which the replica starts from (design.md §4.10). The simulator's
    #: privileged channel: not on the wire, so not in ``size_bytes``.
    sync: SimSnapshot | None = None
    #: How many predicted spreads the reply is to carry (``spo_uncertain``, design.md
    #: §3.12): the model's predicted error of the chunk's first ``spread_steps`` states.
    spread_steps: int = 0

    def size_bytes(self) -> int:
        queued = 0 if self.queued_actions is None else int(self.queued_actions.size)
        return MESSAGE_HEADER_BYTES + FLOAT32_BYTES * (int(self.observation.shape[0]) + queued)


@dataclass
class Chunk:
    """Predicted (state, action) pairs for consecutive ticks.

    ``states`` has one more row than ``actions`` when the rollout also predicted the
    state after the last action (needed by ``verify_alignment: post``).
    """

    request_id: int
    obs_time_us: int
    states: FloatArray
    actions: FloatArray
    executed: int = 0
    discarded: int = 0
    delivered: bool = False
    done_us: int = 0
    start_tick: int = -1  # the request's start_tick: where the chunk is spliced in
    after_hold: bool = False  # the rollout began with SafeStop: ŝ_1 is a rest state
    delivered_us: int = -1  # when the reply reached the edge (the RTT sample's end)
    label: int = 0  # the request's timestep label (async inference), or 0
    robot: int = 0  # the robot whose request it answers (routes a shared cloud's reply)
    #: The model's predicted RMS error of state j (in the tube's units, design.md §3.12),
    #: for the ``spread_steps`` the request asked; ``None``: not asked, or the model
    #: does not know its error. One float32 each on the wire.
    spread: FloatArray | None = None

    @property
    def horizon(self) -> int:
        return int(self.actions.shape[0])

    def size_bytes(self) -> int:
        d_s, d_a = self.states.shape[1], self.actions.shape[1]
        spread = 0 if self.spread is None else int(self.spread.shape[0])
        return MESSAGE_HEADER_BYTES + FLOAT32_BYTES * (self.horizon * (d_s + d_a) + spread)

    def unused(self) -> int:
        return self.horizon - self.executed - self.discarded


@dataclass(frozen=True)
class Pull:
    """LeRobot's ``GetActions`` call (edge → cloud): serve this robot's waiting observation.

    It carries nothing but its header; the reply is the chunk for that observation.
    """

    robot: int
    sent_us: int

    def size_bytes(self) -> int:
        return MESSAGE_HEADER_BYTES


def reply_to(
    request: Request,
    states: FloatArray,
    actions: FloatArray,
    done_us: int,
    spread: FloatArray | None = None,
) -> Chunk:
    """The chunk answering ``request``, done at ``done_us``."""
    chunk = Chunk(request.request_id, request.obs_time_us, states, actions)
    chunk.done_us = done_us
    chunk.spread = spread
    return carry_back(request, chunk)


def carry_back(request: Request, chunk: Chunk) -> Chunk:
    """What a reply carries back from its request: splice tick, hold flag, label, robot."""
    chunk.start_tick, chunk.after_hold = request.start_tick, request.from_hold
    chunk.label = request.label
    chunk.robot = request.robot
    return chunk


def as_rows(vector: FloatArray) -> FloatArray:
    """One state as a batch of one, for the batched model protocols."""
    return np.asarray(vector, dtype=np.float64)[None, :]
