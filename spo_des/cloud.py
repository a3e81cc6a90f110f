"""The cloud: GPU slots, an inference-cost model, and real rollouts through the protocols."""

from __future__ import annotations

from collections.abc import Callable, Generator
from dataclasses import dataclass
from typing import Any

import numpy as np
import simpy

from spo_des.messages import Chunk, Request, as_rows
from spo_des.models.protocols import FloatArray, Policy, WorldModel
from spo_des.units import ms_to_us

HoldAction = Callable[[FloatArray], FloatArray]


@dataclass(frozen=True)
class InferenceCost:
    """Service time ``(base + per_step·K)·LogNormal(0, spread)``, simulated, never measured."""

    base_ms: float
    per_step_ms: float
    spread: float = 0.0

    def sample_us(self, horizon: int, rng: np.random.Generator, speed_factor: float) -> int:
        mean_ms = self.base_ms + self.per_step_ms * horizon
        factor = float(rng.lognormal(0.0, self.spread)) if self.spread > 0 else 1.0
        return ms_to_us(mean_ms * factor * speed_factor)


def rollout(
    policy: Policy,
    world_model: WorldModel,
    hold_action: HoldAction,
    request: Request,
    *,
    predict_last: bool,
) -> tuple[FloatArray, FloatArray]:
    """States ŝ_1..ŝ_K(+1) and actions â_1..â_K for one request (DESIGN §3).

    A request sent as the robot begins to hold starts with one SafeStop step, so that
    ŝ_1 is the rest state the chunk will actually arrive at.
    """
    state = request.observation
    if not request.rollout:
        return as_rows(state), policy.act(as_rows(state))
    if request.from_hold:
        state = world_model.step(as_rows(state), as_rows(hold_action(state)))[0]
    states, actions = [state], []
    for k in range(request.horizon):
        action = policy.act(as_rows(state))[0]
        actions.append(action)
        if k + 1 < request.horizon or predict_last:
            state = world_model.step(as_rows(state), as_rows(action))[0]
            states.append(state)
    return np.asarray(states), np.asarray(actions)


class CloudServer:
    """Requests queue for one of ``servers`` slots (a simpy.Resource), FIFO."""

    def __init__(
        self,
        env: simpy.Environment,
        *,
        servers: int,
        cost: InferenceCost,
        rng: np.random.Generator,
        policy: Policy,
        world_model: WorldModel,
        hold_action: HoldAction,
        predict_last: bool,
        reply: Callable[[Chunk], None],
    ) -> None:
        self.env = env
        self.slots = simpy.Resource(env, capacity=servers)
        self.cost = cost
        self.rng = rng
        self.policy = policy
        self.world_model = world_model
        self.hold_action = hold_action
        self.predict_last = predict_last
        self.reply = reply
        self.busy_us = 0
        self.generated = 0
        self._speed_changes: list[tuple[int, float]] = []

    def set_speed(self, at_us: int, factor: float) -> None:
        """Scripted change: services starting at or after ``at_us`` take ``factor``× as long."""
        self._speed_changes.append((at_us, factor))
        self._speed_changes.sort()

    def speed_factor(self, t_us: int) -> float:
        factor = 1.0
        for at_us, value in self._speed_changes:
            if at_us <= t_us:
                factor = value
        return factor

    def receive(self, request: Request) -> None:
        """A request was delivered: queue it for a slot."""
        self.env.process(self._serve(request))

    def _serve(self, request: Request) -> Generator[simpy.Event, Any, None]:
        """Wakes when a slot frees, then after the simulated service time (µs)."""
        with self.slots.request() as slot:
            yield slot
            service_us = self.cost.sample_us(
                request.horizon, self.rng, self.speed_factor(int(self.env.now))
            )
            states, actions = rollout(
                self.policy,
                self.world_model,
                self.hold_action,
                request,
                predict_last=self.predict_last,
            )
            yield self.env.timeout(service_us)
            self.busy_us += service_us
        chunk = Chunk(request.request_id, request.obs_time_us, states, actions)
        chunk.done_us = int(self.env.now)
        self.generated += chunk.horizon
        self.reply(chunk)
