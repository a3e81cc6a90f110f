"""The edge node: the robot-side control loop, woken every Δt (design.md §2.3).

The tick loop is all it does. Its collaborators come through the constructor: the
request desk (``sim/requests.py``), the pushes and their replay (``sim/pushes.py``),
and, optional, the hold watch and the rest anchor (``sim/holds.py``) and the live
mode's wall clock.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import simpy

from spo_des.core.constants import N_ARM_JOINTS
from spo_des.core.kernel import call_at, tick_time_us
from spo_des.core.messages import Chunk, Pull
from spo_des.core.trace import TickTrace
from spo_des.models.protocols import FloatArray, RestThresholds, SimSnapshot, World
from spo_des.network.path import Element, Unwired
from spo_des.sim.detection import DetectionLog
from spo_des.sim.deviation import BodyPositions, DeviationLog
from spo_des.sim.drift import Drift
from spo_des.sim.holds import HoldWatch, RestAnchor, Seen
from spo_des.sim.pushes import PushSchedule
from spo_des.sim.requests import RequestDesk
from spo_des.strategies.base import Decision, Strategy


@dataclass
class EdgeLimits:
    rate_hz: float
    max_steps: int
    time_limit_us: int


@dataclass
class EdgeState:
    """What the edge has seen and done this episode (its requests: ``RequestDesk``)."""

    inbox: list[Chunk] = field(default_factory=list)
    chunks: list[Chunk] = field(default_factory=list)  # every chunk the edge received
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
    detection: DetectionLog = field(default_factory=DetectionLog)  # pushes and their misses
    # live mode only (EdgeNode's clock): each tick's start − n·Δt, and its wall time (µs)
    tick_late_us: list[int] = field(default_factory=list)
    tick_busy_us: list[int] = field(default_factory=list)


class EdgeNode:
    """Drains the inbox, observes, lets the strategy decide, acts, steps physics.

    A path element: requests leave through ``out`` (the uplink, wired with the rest of
    the message path by the episode's assembly, design.md §1.3); replies come back
    through ``put`` (the downlink's ``out`` is the edge).

    ``rest``: speeds of a world at rest (``World.hold_at_rest``, design.md §4.9); None:
    every tick is stepped. ``watch`` and ``anchor``: the hold watch (§5.7) and the rest
    anchor (§3.11), None when off. ``clock``: live mode's wall µs since the episode
    began, for each tick's lateness and busy time (None in the DES, which has no wall).
    """

    def __init__(
        self,
        env: simpy.Environment,
        *,
        world: World,
        strategy: Strategy,
        desk: RequestDesk,
        drift: Drift,
        hold_action: Callable[[FloatArray], FloatArray],
        limits: EdgeLimits,
        pushes: PushSchedule,
        outage_active: Callable[[int], bool],
        trace: TickTrace,
        state: EdgeState,
        robot: int = 0,
        rest: RestThresholds | None = None,
        watch: HoldWatch | None = None,
        anchor: RestAnchor | None = None,
        clock: Callable[[], int] | None = None,
        snapshot: Callable[[], SimSnapshot] | None = None,
    ) -> None:
        self.env = env
        self.world = world
        self.strategy = strategy
        self.desk = desk
        self.drift = drift
        self.hold_action = hold_action
        self.out: Element = Unwired("edge")
        self.limits = limits
        self.pushes = pushes
        self.outage_active = outage_active
        self.trace = trace
        self.state = state
        self.robot = robot
        self.rest = rest
        self.watch = watch
        self.anchor = anchor
        self.clock = clock
        #: ``model.sync: exact``: the world's complete simulator state, sent with every
        #: request that asks for a rollout (design.md §4.10); None: observation sync.
        self.snapshot = snapshot
        self._rest_holds = 0  # consecutive held ticks that commanded the arm to rest
        self.done = simpy.Event(env)
        self._pulled_us = 0  # when the last pull left (strategies that pull, §3.8)
        self._joint_vel = world.task.components()["joint_vel"]
        self._bodies = BodyPositions.of(world.task.components())

    def start(self) -> None:
        self.state.joint_vel.append(self.world.state()[self._joint_vel])
        if self.strategy.pulls:
            self._pull()
        call_at(self.env, 0, self._tick)

    def put(self, chunk: Chunk) -> None:
        """A reply reached the edge (an urgent event: before a tick at the same µs)."""
        chunk.delivered = True
        chunk.delivered_us = int(self.env.now)
        self.state.inbox.append(chunk)
        if self.strategy.pulls:
            self._pull()  # LeRobot's receive loop calls GetActions again at once

    def _pull(self) -> None:
        """Send a pull (LeRobot's ``GetActions``, design.md §3.8) up the uplink."""
        pull = Pull(self.robot, int(self.env.now))
        self._pulled_us = pull.sent_us
        self.desk.bytes_up += pull.size_bytes()
        self.out.put(pull)

    def _tick(self) -> None:
        """Control tick ``n`` at ``n·Δt`` (µs); schedules the next one unless the episode ended."""
        now = int(self.env.now)
        started_us = self.clock() if self.clock is not None else 0
        delivered = self._drain()
        if self.strategy.pulls and now - self._pulled_us >= self.strategy.view.request_timeout_us:
            self._pull()  # no reply within the timeout: the call is made again (§3.8)
        observation = self.drift.observe(self.world.state())
        if self.watch is not None:
            self._watch(self.watch, observation)
        anchor = self.anchor
        checks_rest = anchor is not None and anchor.checks_rest(self._rest_holds)
        decision = self.strategy.decide(observation, now)
        self.desk.count(decision, self.strategy)
        self.state.detection.checked(
            self.state.ticks, verified=not np.isnan(decision.error), miss=decision.miss
        )
        anchored = anchor is not None and anchor.anchored(checks_rest, decision)
        request = self.desk.request(decision, observation, now, at_rest=anchored)
        if request is not None:
            if self.snapshot is not None and request.rollout:
                request.sync = self.snapshot()
            self.out.put(request)
        self._act(decision, observation, now)
        self._record(decision, now, delivered)
        if self.clock is not None:
            self.state.tick_late_us.append(started_us - now)
            self.state.tick_busy_us.append(self.clock() - started_us)
        if not self._finished(now):
            self.state.ticks += 1
            call_at(self.env, tick_time_us(self.state.ticks, self.limits.rate_hz), self._tick)
        else:
            self.state.ticks += 1
            self.done.succeed()

    def _watch(self, watch: HoldWatch, observation: FloatArray) -> None:
        """The hold watch's verdict (design.md §5.7): an alarm abandons every reply awaited."""
        seen = watch.observe(observation, self._rest_holds)
        if seen is Seen.ALARM:
            self.desk.outstanding.supersede()
            self.state.detection.alarm(self.state.ticks)
        elif seen is Seen.MOVING:
            self.state.detection.checked(self.state.ticks, verified=True, miss=True)

    def _drain(self) -> int:
        inbox, self.state.inbox = self.state.inbox, []
        for chunk in inbox:
            self.state.chunks.append(chunk)
            self.desk.receive(chunk, self.strategy)
        return len(inbox)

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
        held = decision.entry is None
        self.state.held.append(held)
        at_rest = held and not np.any(action[:N_ARM_JOINTS])
        self._rest_holds = self._rest_holds + 1 if at_rest else 0
        pushed = self.pushes.apply_due(self.world, now, self.state.ticks, action)
        # A quiescent hold (design.md §4.9) carries the world over unstepped.
        rest = self.rest
        carried = held and not pushed and rest is not None and self.world.hold_at_rest(action, rest)
        if not carried:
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
