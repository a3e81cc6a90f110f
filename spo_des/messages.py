"""What travels over the links: requests (edge → cloud) and chunks (cloud → edge).

Wire format (DESIGN §2): a predicted step is ``d_s + d_a`` float32 values and an
observation ``d_s`` float32 values, each message plus a fixed header.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from spo_des.models.protocols import FloatArray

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

    def size_bytes(self) -> int:
        return MESSAGE_HEADER_BYTES + FLOAT32_BYTES * int(self.observation.shape[0])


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
    extra: dict[str, float] = field(default_factory=dict)

    @property
    def horizon(self) -> int:
        return int(self.actions.shape[0])

    def size_bytes(self) -> int:
        d_s, d_a = self.states.shape[1], self.actions.shape[1]
        return MESSAGE_HEADER_BYTES + FLOAT32_BYTES * self.horizon * (d_s + d_a)

    def unused(self) -> int:
        return self.horizon - self.executed - self.discarded


def as_rows(vector: FloatArray) -> FloatArray:
    """One state as a batch of one, for the batched model protocols."""
    return np.asarray(vector, dtype=np.float64)[None, :]
