"""Calibration chunks that start from a hold (design.md §3.10).

At run time a chunk requested on an empty or flushed cache is requested as the robot
begins to hold (§3.5): the cloud starts its rollout with SafeStop and predicts the rest
state one hold tick on, while the edge holds, and creeps, for the whole round trip before
the chunk's first entry is checked. ``residual.py`` beside this module calibrates a share
of its chunks this way; this module holds what differs for them.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from spo_des.core.messages import Request
from spo_des.models.protocols import FloatArray, Policy, WorldModel
from spo_des.robot import Task, World
from spo_des.sim.cloud import rollout
from spo_des.sim.drift import Drift
from spo_des.sim.safe_stop import HoldAction


@dataclass(frozen=True)
class HoldStarts:
    """Which calibration chunks start from a hold (design.md §3.10).

    Each chunk starts from a hold with chance ``share``; the edge then holds for a number
    of ticks drawn uniformly from ``ticks`` (inclusive) before the chunk's first entry is
    checked, holding with the scenario's SafeStop (``safe_stop(task)``) on what it
    observes, and the cloud starts the rollout with the same SafeStop
    (``hold_until_rest``).
    """

    share: float
    ticks: tuple[int, int]
    safe_stop: Callable[[Task], HoldAction]


def held_ticks(starts: np.random.Generator, holds: HoldStarts | None) -> int:
    """How long the edge holds before the next chunk: 0 for a chunk that does not start
    from a hold. Nothing is drawn without ``holds``."""
    if holds is None or holds.share <= 0.0:
        return 0
    lo, hi = holds.ticks
    from_hold = starts.random() < holds.share
    ticks = int(starts.integers(lo, hi + 1))
    return ticks if from_hold else 0


def one_hold_chunk(
    world: World,
    model: WorldModel,
    policy: Policy,
    edge: Drift,
    horizon: int,
    hold: HoldAction,
    held: int,
) -> FloatArray:
    """A chunk requested as the edge begins to hold: the edge holds ``held`` ticks (the
    request's own tick first) on what it observes, as ``EdgeNode`` does, then executes the
    chunk; the residuals of all ``horizon`` checks (k = 0 … horizon−1)."""
    observation = edge.observe(world.state())
    request = Request(0, 0, observation, horizon, True, True)
    states, actions = rollout(policy, model, hold, request, predict_last=False)
    for tick in range(held):
        if tick > 0:
            observation = edge.observe(world.state())
        world.apply(hold(observation))
        world.step()
    residuals = []
    for k in range(horizon):
        residuals.append(edge.observe(world.state()) - states[k])
        world.apply(edge.actuate(actions[k]))
        world.step()
    return np.asarray(residuals)


def hold_start_weights(
    held: FloatArray, floor: FloatArray | float
) -> tuple[FloatArray, FloatArray]:
    """Per position k of the chunks that started from a hold ``[m, horizon, d_s]``: the
    variance of each component and ``W = 1/max(var, floor)``, both ``[horizon, d_s]``."""
    variance = held.var(axis=0)
    return variance, 1.0 / np.maximum(variance, floor)
