"""The edge node: the robot-side control loop, woken every Δt (design.md §2.3)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
import simpy

from spo_des.cache import EdgeCache
from spo_des.deviation import BodyPositions, DeviationLog
from spo_des.drift import Drift, Push
from spo_des.kernel import call_at, tick_time_us
from spo_des.messages import Chunk, Request
from spo_des.models.protocols import FloatArray
from spo_des.strategies.base import Decision, Strategy
from spo_des.trace import TickTrace


@dataclass
class EdgeLimits:
    rate_hz: float
    max_steps: int
    time_limit_us: int


@dataclass
class EdgeState:
    """What the edge knows about its requests."""

    next_request_id: int = 0
    outstanding: set[int] = field(default_factory=set)
    last_request_us: int = 0
    inbox: list[Chunk] = field(default_factory=list)
    chunks: list[Chunk] = field(default_factory=list)  # every chunk the edge received
    bytes_up: int = 0
    ticks: int = 0
    exec_steps: int = 0
    end_reason: str = ""
    success: bool = False
    subgoals_done: int = 0
    staleness_ms: list[float] = field(default_factory=list)
    # executed arm joint velocities (rad/s): before the first tick, then after each step
    joint_vel: list[FloatArray] = field(default_factory=list)
    held: list[bool] = field(default_factory=list)  # per tick: SafeStop held
    peak_contact_force_n: float = 0.0
    deviation: DeviationLog = field(default_factory=DeviationLog)  # metres, per cached action


class EdgeNode:
    """Drains the inbox, observes, lets the strategy decide, acts, steps physics."""

    def __init__(
        self,
        env: simpy.Environment,
        *,
        world,  # spo_des.robot.World: duck-typed to keep the kernel free of PyBullet
        strategy: Strategy,
        cache: EdgeCache,
        drift: Drift,
        hold_action: Callable[[FloatArray], FloatArray],
        send: Callable[[Request], None],
        limits: EdgeLimits,
        pushes: Sequence[Push],
        outage_active: Callable[[int], bool],
        trace: TickTrace,
        state: EdgeState,
        robot: int = 0,
    ) -> None:
        self.env = env
        self.world = world
        self.strategy = strategy
        self.cache = cache
        self.drift = drift
        self.hold_action = hold_action
        self.send = send
        self.limits = limits
        self.pushes = sorted(pushes, key=lambda push: push.at_us)
        self.outage_active = outage_active
        self.trace = trace
        self.state = state
        self.robot = robot
        self.done = simpy.Event(env)
        self._joint_vel = world.task.components()["joint_vel"]
        self._bodies = BodyPositions.of(world.task.components())

    def start(self) -> None:
        self.state.joint_vel.append(self.world.state()[self._joint_vel])
        call_at(self.env, 0, self._tick)

    def deliver(self, chunk: Chunk) -> None:
        """A reply reached the edge (an urgent event: before a tick at the same µs)."""
        chunk.delivered = True
        chunk.delivered_us = int(self.env.now)
        self.state.inbox.append(chunk)

    def _tick(self) -> None:
        """Control tick ``n`` at ``n·Δt`` (µs); schedules the next one unless the episode ended."""
        now = int(self.env.now)
        delivered = self._drain()
        observation = self.drift.observe(self.world.state())
        decision = self.strategy.decide(observation, now)
        if decision.request is not None:
            self._request(observation, decision, now)
        self._act(decision, observation, now)
        self._record(decision, now, delivered)
        if not self._finished(now):
            self.state.ticks += 1
            call_at(self.env, tick_time_us(self.state.ticks, self.limits.rate_hz), self._tick)
        else:
            self.state.ticks += 1
            self.done.succeed()

    def _drain(self) -> int:
        inbox, self.state.inbox = self.state.inbox, []
        for chunk in inbox:
            self.strategy.on_reply(chunk)
            if self.strategy.concurrent and chunk.request_id in self.state.outstanding:
                self.state.outstanding.discard(chunk.request_id)
                self.state.chunks.append(chunk)
                self.strategy.accept(chunk)
            elif chunk.request_id in self.state.outstanding:
                self.state.outstanding.clear()  # the first reply answers every copy sent
                self.state.chunks.append(chunk)
                self.strategy.accept(chunk)
            else:
                chunk.discarded += chunk.unused()
                self.strategy.view.counters.stale += chunk.horizon
                self.state.chunks.append(chunk)
        return len(inbox)

    def _request(self, observation: FloatArray, decision: Decision, now: int) -> None:
        assert decision.request is not None
        horizon, from_hold, rollout = decision.request
        request = Request(self.state.next_request_id, now, observation, horizon, from_hold, rollout)
        extras = decision.extras
        if extras is not None:
            request.queued_actions = extras.queued_actions
            request.start_tick = extras.start_tick
            request.replaceable = extras.replaceable
            request.label = extras.label
            if extras.supersede:
                self.state.outstanding.clear()  # their replies will be stale
        request.robot = self.robot
        self.state.next_request_id += 1
        self.state.outstanding.add(request.request_id)
        self.state.last_request_us = now
        self.state.bytes_up += request.size_bytes()
        self.send(request)

    def _act(self, decision: Decision, observation: FloatArray, now: int) -> None:
        if decision.entry is not None:
            if not decision.entry.chunk.delivered:
                raise RuntimeError(
                    f"causality: chunk {decision.entry.chunk.request_id} ran "
                    f"at {now} µs before it was delivered"
                )
            action = self.drift.actuate(decision.entry.action)
            self.state.exec_steps += 1
            self.state.deviation.record(self._bodies, observation, decision.entry.check_state)
        else:
            # the robot's own controller stops from what its sensors read
            action = self.hold_action(observation)
        self.state.held.append(decision.entry is None)
        while self.pushes and self.pushes[0].at_us <= now:
            push = self.pushes.pop(0)
            self.world.push(push.target, push.impulse_ns)
        self.world.apply(action)
        self.world.step()
        self.state.success, self.state.subgoals_done = self.world.evaluate()
        self.state.joint_vel.append(self.world.state()[self._joint_vel])
        force_n = self.world.peak_contact_force_n()
        self.state.peak_contact_force_n = max(self.state.peak_contact_force_n, force_n)

    def _record(self, decision: Decision, now: int, delivered: int) -> None:
        entry = decision.entry
        staleness_ms = np.nan
        if entry is not None:
            staleness_ms = (now - entry.chunk.obs_time_us) / 1000.0
            self.state.staleness_ms.append(staleness_ms)
        self.trace.append(
            tick=self.state.ticks,
            t_us=now,
            executed=entry is not None,
            cache_depth=self.strategy.depth(),
            horizon_k=self.strategy.horizon(),
            e_t=decision.error,
            miss=decision.miss,
            miss_component=decision.miss_component,
            request_sent=decision.request is not None,
            replies_delivered=delivered,
            outage=self.outage_active(now),
            staleness_ms=staleness_ms,
            subgoals_done=self.state.subgoals_done,
            robot=self.robot,
        )

    def _finished(self, now_us: int) -> bool:
        """Episode caps (design.md §5.1): success, ``max_steps`` executed, or the time limit."""
        state, limits = self.state, self.limits
        next_tick_us = tick_time_us(state.ticks + 1, limits.rate_hz)
        if state.success:
            state.end_reason = "success"
        elif state.exec_steps >= limits.max_steps:
            state.end_reason = "max_steps"
        elif next_tick_us >= limits.time_limit_us:
            state.end_reason = "time_limit"
        return bool(state.end_reason)
