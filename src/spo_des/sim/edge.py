"""The edge node: the robot-side control loop, woken every Δt (design.md §2.3)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import simpy

from spo_des.core.constants import N_ARM_JOINTS
from spo_des.core.kernel import call_at, tick_time_us
from spo_des.core.messages import Chunk, Pull, Request
from spo_des.core.trace import TickTrace
from spo_des.models.protocols import FloatArray
from spo_des.network.path import Element, Unwired
from spo_des.sim.cache import EdgeCache
from spo_des.sim.detection import DetectionLog
from spo_des.sim.deviation import BodyPositions, DeviationLog
from spo_des.sim.drift import Drift, Push
from spo_des.sim.verifier import Verifier
from spo_des.strategies.base import Counters, Decision, RequestSpec, Strategy

#: Held ticks commanding the arm to rest after which the edge counts its world at rest
#: for the rest anchor (design.md §3.11).
REST_HOLDS = 2
#: Held ticks commanding the arm to rest after which the hold watch takes its reference
#: (§5.7): the velocity servo stops the arm within the first.
WATCH_HOLDS = 1


class Outstanding:
    """The requests the edge waits for: each fresh request, with the copies resent for it.

    The first reply to any copy answers the request and all its copies, so a reply to a
    copy that is no longer outstanding is stale. Several fresh requests may be in flight
    at once (strategies that request every tick); each is answered by its own reply.
    """

    def __init__(self) -> None:
        self._request_of: dict[int, int] = {}  # request id → the fresh request it copies
        self._latest: int | None = None  # the newest fresh request

    def __bool__(self) -> bool:
        return bool(self._request_of)

    def __contains__(self, request_id: int) -> bool:
        return request_id in self._request_of

    def ids(self) -> set[int]:
        return set(self._request_of)

    def sent(self, request_id: int, *, resend: bool) -> None:
        """Track a request; a resend copies the newest fresh request if it is still awaited."""
        if resend and self._latest is not None and self._latest in self._request_of:
            self._request_of[request_id] = self._latest
        else:
            self._request_of[request_id] = request_id
            self._latest = request_id

    def supersede(self) -> None:
        """Every request in flight is abandoned: their replies will be stale."""
        self._request_of.clear()

    def answer(self, request_id: int) -> bool:
        """A reply for ``request_id`` arrived: True if it answers an awaited request."""
        fresh = self._request_of.get(request_id)
        if fresh is None:
            return False
        for copy in [r for r, f in self._request_of.items() if f == fresh]:
            del self._request_of[copy]
        return True


class RequestDesk:
    """The edge's side of the request contract, also what strategy tests drive.

    It turns a decision's :class:`RequestSpec` into the one :class:`Request` that is
    sent, counts it (a new request and its horizon, or a resend), tracks what is
    outstanding, and sorts each reply: accepted by the strategy, or stale and discarded.
    """

    def __init__(self, counters: Counters, robot: int = 0) -> None:
        self.counters = counters
        self.robot = robot
        self.outstanding = Outstanding()
        self.next_request_id = 0
        self.last_request_us = 0
        self.bytes_up = 0

    def is_outstanding(self) -> bool:
        """Some request still waits for its reply (``EdgeView.is_outstanding``)."""
        return bool(self.outstanding)

    def last_sent_us(self) -> int:
        """When the newest request was sent (``EdgeView.last_request_us``)."""
        return self.last_request_us

    def request(
        self, decision: Decision, observation: FloatArray, now_us: int, *, at_rest: bool = False
    ) -> Request | None:
        """The request ``decision`` orders (None if it sends nothing), counted and tracked.

        ``at_rest``: this tick's check refuted the cloud's prediction of the rest the robot
        is in, so a request from the hold starts its chunk at the observation itself, with
        no SafeStop before it (the rest anchor, design.md §3.11).
        """
        spec = decision.request
        if spec is None:
            return None
        if decision.supersede:
            self.outstanding.supersede()
        if decision.resend:
            self.counters.resends += 1
        else:
            self.counters.requests += 1
            self.counters.horizons.append(spec.horizon)
        request = make_request(
            self.next_request_id, now_us, observation, spec, self.robot, at_rest=at_rest
        )
        self.next_request_id += 1
        self.outstanding.sent(request.request_id, resend=decision.resend)
        self.last_request_us = now_us
        self.bytes_up += request.size_bytes()
        return request

    def receive(self, chunk: Chunk, strategy: Strategy) -> bool:
        """A reply reached the edge: ``strategy`` accepts it, or it is stale. True: accepted."""
        strategy.on_reply(chunk)
        if self.outstanding.answer(chunk.request_id):
            strategy.accept(chunk)
            return True
        chunk.discarded += chunk.unused()
        self.counters.stale += chunk.horizon
        return False


def make_request(
    request_id: int,
    now_us: int,
    observation: FloatArray,
    spec: RequestSpec,
    robot: int,
    *,
    at_rest: bool = False,
) -> Request:
    """The message a request spec becomes, sent at ``now_us`` with this tick's observation.

    ``at_rest`` (the rest anchor, design.md §3.11) makes a request from the hold with no
    queued actions ``from_rest``.
    """
    return Request(
        request_id,
        now_us,
        observation,
        spec.horizon,
        spec.from_hold,
        spec.rollout,
        queued_actions=spec.queued_actions,
        start_tick=spec.start_tick,
        awaits_pull=spec.awaits_pull,
        must_go=spec.must_go,
        robot=robot,
        label=spec.label,
        from_rest=at_rest and spec.from_hold and spec.queued_actions is None,
    )


@dataclass
class PendingReplay:
    """A push whose window is still running: the true state before it, the actions since."""

    tick: int
    state: FloatArray
    push: Push
    actions: list[FloatArray] = field(default_factory=list)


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
    # live mode only (EdgeNode.clock): each tick's start − n·Δt, and its wall time (µs)
    tick_late_us: list[int] = field(default_factory=list)
    tick_busy_us: list[int] = field(default_factory=list)


class EdgeNode:
    """Drains the inbox, observes, lets the strategy decide, acts, steps physics.

    A path element: requests leave through ``out`` (the uplink); replies come back
    through ``put`` (the downlink's ``out`` is the edge).
    """

    def __init__(
        self,
        env: simpy.Environment,
        *,
        world,  # spo_des.robot.World: duck-typed to keep the kernel free of PyBullet
        strategy: Strategy,
        desk: RequestDesk,
        cache: EdgeCache,
        drift: Drift,
        hold_action: Callable[[FloatArray], FloatArray],
        limits: EdgeLimits,
        pushes: Sequence[Push],
        outage_active: Callable[[int], bool],
        trace: TickTrace,
        state: EdgeState,
        robot: int = 0,
        rest: object | None = None,
        hold_watch: Verifier | None = None,
        rest_anchor_after: int = 0,
    ) -> None:
        self.env = env
        self.world = world
        self.strategy = strategy
        self.desk = desk
        self.cache = cache
        self.drift = drift
        self.hold_action = hold_action
        self.out: Element = Unwired("edge")  # the uplink, wired by the episode's assembly
        self.limits = limits
        self.pushes = sorted(pushes, key=lambda push: push.at_us)
        self.outage_active = outage_active
        self.trace = trace
        self.state = state
        self.robot = robot
        #: Speeds of a world at rest (``World.hold_at_rest``); None: every tick is stepped.
        self.rest = rest
        #: The tube a world held at rest is checked in against "nothing moves" (§5.7).
        self.hold_watch = hold_watch
        #: After this many refuted rests in a row the next chunk starts where the robot
        #: rests (the rest anchor, §3.11); 0: never.
        self.rest_anchor_after = rest_anchor_after
        self._refuted = 0  # refuted rests since the last executed action
        #: Replays each push's window with and without it (``robot.counterfactual``
        #: ``PushReplay``, set by the assembly), for what the push moved (design.md §5.6);
        #: None: not measured.
        self.push_replay: Any = None
        self._replays: list[PendingReplay] = []  # pushes whose window is still running
        self._rest_holds = 0  # consecutive held ticks that commanded the arm to rest
        self._reference: FloatArray | None = None  # the world as the rest hold found it
        self._settling = False  # after an alarm: until the world is at rest again
        #: Live mode: wall µs since the episode began (None in the DES, which has no wall).
        self.clock: Callable[[], int] | None = None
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
        if self.hold_watch is not None:
            self._watch(observation)
        checks_rest = self._checks_rest()
        decision = self.strategy.decide(observation, now)
        self.state.detection.checked(
            self.state.ticks, verified=not np.isnan(decision.error), miss=decision.miss
        )
        anchored = self._anchored(checks_rest, decision)
        request = self.desk.request(decision, observation, now, at_rest=anchored)
        if request is not None:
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

    def _checks_rest(self) -> bool:
        """This tick checks a chunk's first entry while the robot rests (design.md §3.11).

        A miss there refutes the cloud's prediction of the rest the robot is in.
        """
        return (
            self.rest_anchor_after > 0
            and self._rest_holds >= REST_HOLDS
            and len(self.cache) > 0
            and self.cache.peek().index == 0
        )

    def _anchored(self, checks_rest: bool, decision: Decision) -> bool:
        """Count the refuted rests; True: the request sent on this miss is anchored."""
        if checks_rest and decision.miss:
            self._refuted += 1
            return self._refuted >= self.rest_anchor_after
        if decision.entry is not None:
            self._refuted = 0
        return False

    def _watch(self, observation: FloatArray) -> None:
        """The hold watch (design.md §5.7): a world held at rest should not move.

        After two held ticks that commanded the arm to rest, the first observation is
        the hold's reference, and every later one is checked against it in the watch's
        tube (the movable objects' components only). Leaving it is an alarm: the
        replies still awaited were planned from a world that is gone, so they are
        abandoned and the strategy asks again from this observation. A pushed object
        slides on for several ticks, and asking again on each would only abandon the
        replies that describe where it comes to rest; so after an alarm the reference
        follows the world, tick by tick, until one tick stays inside the tube around
        the last, and the watch is armed again from there. Each of those ticks that leaves
        it is still a check that missed, for push detection (§5.6), but no new alarm.
        """
        watch = self.hold_watch
        if watch is None or self._rest_holds < WATCH_HOLDS:
            self._reference, self._settling = None, False
            return
        reference, self._reference = self._reference, observation
        if reference is None:
            return
        moved = not watch.within(watch.error(observation, reference))
        if self._settling:
            self._settling = moved
            if moved:  # still moving: a check that missed, but no new alarm
                self.state.detection.checked(self.state.ticks, verified=True, miss=True)
        elif moved:
            self.desk.outstanding.supersede()
            self.state.detection.alarm(self.state.ticks)
            self._settling = True
        else:
            self._reference = reference  # armed: keep the hold's first observation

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
        pushed = False
        before = None  # the true state before this tick's pushes, for their replay
        while self.pushes and self.pushes[0].at_us <= now:
            if before is None and self.push_replay is not None:
                before = self.world.state().copy()
            push = self.pushes.pop(0)
            self.world.push(push.target, push.impulse_ns)
            self.state.detection.pushed(self.state.ticks)
            if before is not None:
                self._replays.append(PendingReplay(self.state.ticks, before, push))
            pushed = True
        if self._replays:
            self._replay(action)
        # A quiescent hold (design.md §4.9) carries the world over unstepped.
        quiescent = held and not pushed and self.rest is not None
        if not (quiescent and self.world.hold_at_rest(action, self.rest)):
            self.world.apply(action)
            self.world.step()
        self.state.success, self.state.subgoals_done = self.world.evaluate()
        self.state.joint_vel.append(self.world.state()[self._joint_vel])
        force_n = self.world.peak_contact_force_n()
        self.state.peak_contact_force_n = max(self.state.peak_contact_force_n, force_n)

    def _replay(self, action: FloatArray) -> None:
        """Give each push's replay this tick's action; a full window is replayed (§5.6)."""
        replay, window = self.push_replay, self.state.detection.window_ticks
        still = []
        for pending in self._replays:
            pending.actions.append(action)
            if len(pending.actions) < window:
                still.append(pending)
                continue
            push = pending.push
            effect = replay.effect_m(pending.state, push.target, push.impulse_ns, pending.actions)
            self.state.detection.moved(pending.tick, effect)
        self._replays = still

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
