"""The cloud: GPU slots, an inference-cost model, and real rollouts through the protocols."""

from __future__ import annotations

from collections.abc import Generator
from dataclasses import dataclass
from typing import Any

import numpy as np
import simpy

from spo_des.core.messages import Pull, Request, as_rows, reply_to
from spo_des.core.service_profile import ServiceProfile
from spo_des.core.units import ms_to_us
from spo_des.models.protocols import (
    FloatArray,
    Policy,
    RolloutSpreadModel,
    SpreadModel,
    SpreadQuery,
    SyncedWorldModel,
    WorldModel,
)
from spo_des.models.runtime.prediction_noise import PredictionNoise
from spo_des.network.path import Element, Unwired
from spo_des.sim.policy_server import PolicyServerSession
from spo_des.sim.safe_stop import HoldAction, hold_until_rest
from spo_des.sim.verifier import TubeWeights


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
    noise: PredictionNoise | None = None,
) -> tuple[FloatArray, FloatArray]:
    """States ŝ_1..ŝ_K(+1) and actions â_1..â_K for one request (design.md §3.5).

    A request sent as the robot begins to hold starts by applying SafeStop until the
    arm is at rest (one tick for ``zero_velocity``, several for ``jerk_limited``), so
    that ŝ_1 is the rest state the chunk will actually arrive at; a robot already at rest
    (``from_rest``, design.md §3.11) is its own rest state. A pipelined prefetch first
    rolls the observation through the actions the edge still has queued, so that ŝ_1
    is the predicted state at the hand-over tick.

    ``noise`` (the degraded oracle, design.md §4.8) is added to the states the chunk
    reports, after the rollout: the policy acts on the clean states.
    """
    states, actions, _ = rollout_steps(
        policy, world_model, hold_action, request, predict_last=predict_last, noise=noise
    )
    return states, actions


def rollout_steps(
    policy: Policy,
    world_model: WorldModel,
    hold_action: HoldAction,
    request: Request,
    *,
    predict_last: bool,
    noise: PredictionNoise | None = None,
    weights: FloatArray | TubeWeights | None = None,
) -> tuple[FloatArray, FloatArray, FloatArray | None]:
    """``rollout``'s states and actions, and the spread the request asked for: the
    model's predicted error of the chunk's first ``request.spread_steps`` states
    (design.md §3.12), in the units of the tube ``weights`` (each state weighed as the
    verifier will weigh its check); ``None`` if it asked none or the model does not
    know its error."""
    state = request.observation
    if not request.rollout:
        return as_rows(state), policy.act(as_rows(state)), None
    if request.sync is not None:  # exact sync (design.md §4.10): the edge's own world
        if not isinstance(world_model, SyncedWorldModel):
            raise TypeError("model.sync: exact needs a world model that can sync (the oracle)")
        state = world_model.sync(request.sync)
    origin = state
    applied: list[FloatArray] = []  # every action the world model stepped, in order
    model_steps = 0  # world-model steps behind ``state``

    def predict(s: FloatArray, a: FloatArray) -> FloatArray:
        nonlocal model_steps
        model_steps += 1
        applied.append(a)
        return world_model.step(as_rows(s), as_rows(a))[0]

    for queued in () if request.queued_actions is None else request.queued_actions:
        state = predict(state, queued)
    if request.from_hold and not request.from_rest:
        state = hold_until_rest(predict, hold_action, state)
    states, actions, steps = [state], [], [model_steps]
    for k in range(request.horizon):
        action = policy.act(as_rows(state))[0]
        actions.append(action)
        if k + 1 < request.horizon or predict_last:
            state = predict(state, action)
            states.append(state)
            steps.append(model_steps)
    reported = np.asarray(states) if noise is None else noise.perturb(np.asarray(states), steps)
    if request.spread_steps <= 0:
        return reported, np.asarray(actions), None
    if noise is not None or not isinstance(world_model, RolloutSpreadModel):
        return reported, np.asarray(actions), _spread(world_model, noise, request, steps[0])
    # An ensemble's spread reads its members along the rollout, which runs past the
    # chunk (the spread sizes the next one): the policy extends it to ``spread_steps``.
    while len(steps) < request.spread_steps:
        action = policy.act(as_rows(state))[0]
        state = predict(state, action)
        steps.append(model_steps)
    query = SpreadQuery(
        origin=np.asarray(origin, dtype=np.float64),
        actions=np.asarray(applied, dtype=np.float64).reshape(len(applied), -1),
        model_steps=steps[: request.spread_steps],
        weights=_check_weights(weights, request, reported.shape[1]),
    )
    return reported, np.asarray(actions), np.asarray(world_model.rollout_spread(query))


def _check_weights(
    weights: FloatArray | TubeWeights | None, request: Request, d_s: int
) -> FloatArray:
    """``W`` of each of the chunk's first ``spread_steps`` checks, ``[J, d_s]``: a chunk
    whose rollout began with SafeStop is checked with the tube's ``after_hold`` rows
    (design.md §3.10), any other with its nominal ``W``; no tube: unit weights."""
    count = request.spread_steps
    if weights is None:
        return np.ones((count, d_s))
    tube = weights if isinstance(weights, TubeWeights) else TubeWeights(weights)
    positions = range(count) if request.from_hold else [None] * count
    return np.asarray([tube.at(j) for j in positions], dtype=np.float64)


def _spread(
    world_model: WorldModel, noise: PredictionNoise | None, request: Request, first: int
) -> FloatArray | None:
    """State j of the chunk is ``first + j`` world-model steps from the observation; the
    degraded oracle's error is its noise's, a model that knows its own says it."""
    steps = [first + j for j in range(request.spread_steps)]
    if noise is not None:
        return noise.spread(steps)
    if isinstance(world_model, SpreadModel):
        return np.asarray(world_model.spread(steps), dtype=np.float64)
    return None


@dataclass(frozen=True)
class BatchCost:
    """Batching: requests arriving within ``window_ms`` of a batch's first are served together.

    A batch of n requests takes ``(base_ms + per_request_ms·n + per_step_ms·K_max)·
    LogNormal(0, spread)``, K_max its longest rollout: the batch's requests run in lock
    step on one accelerator, so the per-step cost is paid once for the longest.
    """

    window_ms: float
    base_ms: float
    per_request_ms: float

    def sample_us(
        self,
        size: int,
        longest: int,
        cost: InferenceCost,
        rng: np.random.Generator,
        speed_factor: float,
    ) -> int:
        mean_ms = self.base_ms + self.per_request_ms * size + cost.per_step_ms * longest
        factor = float(rng.lognormal(0.0, cost.spread)) if cost.spread > 0 else 1.0
        return ms_to_us(mean_ms * factor * speed_factor)


#: A request waiting for service and its arrival (µs).
Entry = tuple[Request, int]


class CloudServer:
    """Requests queue for one of ``servers`` slots (a simpy.Resource), FIFO, alone or batched.

    Service times come from ``cost``: the cost model (design.md §2.6), or a profile
    recorded on a real server (design.md §2.8), which also prices batches itself.

    A path element: requests come in through ``put``; every reply leaves through ``out``
    (a fleet's ``Demux`` routes it to the robot's downlink).
    """

    def __init__(
        self,
        env: simpy.Environment,
        *,
        servers: int,
        cost: InferenceCost | ServiceProfile,
        rng: np.random.Generator,
        policy: Policy,
        world_model: WorldModel,
        hold_action: HoldAction,
        predict_last: bool,
        batching: BatchCost | None = None,
        prediction_noise: PredictionNoise | None = None,
        spread_weights: FloatArray | TubeWeights | None = None,
    ) -> None:
        self.env = env
        self.slots = simpy.Resource(env, capacity=servers)
        self.cost = cost
        self.rng = rng
        self.policy = policy
        self.world_model = world_model
        self.hold_action = hold_action
        self.predict_last = predict_last
        self.out: Element = Unwired("cloud")
        self.busy_us = 0
        self.generated = 0
        #: LeRobot's policy server per robot, for requests that await a pull (design.md §3.8)
        self.sessions: dict[int, PolicyServerSession] = {}
        self.queue_delays_us: list[int] = []  # arrival to service start, per request served
        self.batch_sizes: list[int] = []  # requests per service (all 1 without batching)
        self.batching = batching
        self.prediction_noise = prediction_noise
        #: The tube's ``W``, the units an ensemble's spread is given in (design.md §3.12).
        self.spread_weights = spread_weights
        self._open: list[Entry] | None = None  # the batch collecting requests, if any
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

    def put(self, message: Request | Pull) -> None:
        """A request (or a pull) was delivered: queue what it lets be served for a slot.

        An observation that awaits a pull, and the pull itself, go to the robot's policy
        server session (LeRobot's, ``spo_des.sim.policy_server``), which hands on the
        observation to serve once both are there; any other request queues at once.
        """
        if isinstance(message, Pull):
            served = self.session(message.robot).pull()
        elif message.awaits_pull:
            served = self.session(message.robot).observe(message)
        else:
            served = message
        if served is not None:
            self._queue(served)

    def session(self, robot: int) -> PolicyServerSession:
        """The policy server session of ``robot`` (made on its first message)."""
        return self.sessions.setdefault(robot, PolicyServerSession())

    def _queue(self, request: Request) -> None:
        entry = (request, int(self.env.now))
        if self.batching is None:
            self.env.process(self._serve([entry]))
        elif self._open is not None:
            self._open.append(entry)
        else:
            self._open = [entry]
            self.env.process(self._close_batch())

    def _close_batch(self) -> Generator[simpy.Event, Any, None]:
        """Wakes ``window_ms`` after a batch's first request; the batch then queues for a slot."""
        assert self.batching is not None
        yield self.env.timeout(ms_to_us(self.batching.window_ms))
        batch, self._open = self._open or [], None
        self.env.process(self._serve(batch))

    def _service_us(self, requests: list[Request]) -> int:
        steps = [
            r.horizon + (0 if r.queued_actions is None else len(r.queued_actions)) for r in requests
        ]
        speed = self.speed_factor(int(self.env.now))
        if isinstance(self.cost, ServiceProfile):  # recorded on a real server (design.md §2.8)
            return self.cost.sample_us(max(steps), self.rng, speed, batch=len(requests))
        if self.batching is None:
            return self.cost.sample_us(steps[0], self.rng, speed)
        return self.batching.sample_us(len(requests), max(steps), self.cost, self.rng, speed)

    def _serve(self, batch: list[Entry]) -> Generator[simpy.Event, Any, None]:
        """Wakes when a slot frees, then after the simulated service time (µs) of the batch."""
        with self.slots.request() as slot:
            yield slot
            requests = []
            for request, arrived_us in batch:
                self.queue_delays_us.append(int(self.env.now) - arrived_us)
                requests.append(request)
            self.batch_sizes.append(len(requests))
            service_us = self._service_us(requests)
            rollouts = [
                rollout_steps(
                    self.policy,
                    self.world_model,
                    self.hold_action,
                    request,
                    predict_last=self.predict_last,
                    noise=self.prediction_noise,
                    weights=self.spread_weights,
                )
                for request in requests
            ]
            yield self.env.timeout(service_us)
            self.busy_us += service_us
        for request, (states, actions, spread) in zip(requests, rollouts, strict=True):
            chunk = reply_to(request, states, actions, int(self.env.now), spread)
            self.generated += chunk.horizon
            self.out.put(chunk)
