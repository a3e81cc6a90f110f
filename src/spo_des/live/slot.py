"""A server slot: a thread with its own policy and world model, serving one job at a time.

A job is the requests one slot serves together (one, without batching; design.md §2.6).
A rollout that fails ends its edge's episode with an ``error``; the slot serves on.

Before it says it is ready, a slot rolls out one request per model from the state an
episode starts from (replicate 0's): what a model loads on first use (the expert's
kinematics client: 0.15 to 0.25 s at a load average of 12, 0.5 s at 14 to 15) is then
never charged to an edge's first request, nor recorded in the profile as a service time
(design.md §6.7; docs/live.md, "The server").
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass, field
from typing import Any

import zmq

from spo_des.core.messages import Request
from spo_des.core.seeding import stream_point
from spo_des.live import protocol
from spo_des.live.session import Hello
from spo_des.models.protocols import Episodic, FloatArray
from spo_des.models.runtime.prediction_noise import PredictionNoise
from spo_des.sim.assembly import robot_streams
from spo_des.sim.cloud import rollout
from spo_des.sim.policy_server import PolicyServerSession
from spo_des.sim.safe_stop import make_safe_stop
from spo_des.study.resources import EpisodeResources

log = logging.getLogger(__name__)

#: Where the slots send their replies, for the server's socket thread to pass on.
REPLIES = "inproc://spo-des-replies"


@dataclass
class Session:
    """One edge's episode: its scenario point, its strategy and what its rollouts need."""

    identity: bytes
    serial: int  # tells a reply for this session from one for an earlier session
    hello: Hello
    noise: PredictionNoise | None
    waiting: list[Request | None] | None = None  # its request still queued (None: cancelled)
    #: LeRobot's policy server for the requests that await a pull (design.md §3.8)
    policy: PolicyServerSession = field(default_factory=PolicyServerSession)
    fresh_on: set[int] = field(default_factory=set)  # slots that made their replica fresh for it


@dataclass
class Job:
    """Requests served together (one, without batching), each with its arrival (ns)."""

    entries: list[tuple[Session, list[Request | None], int]] = field(default_factory=list)


class StepBudget:
    """A world model that steps at most ``steps`` times: one rollout's, so that a hold
    that never comes to rest ends that edge's episode, not the slot's time."""

    def __init__(self, model: Any, steps: int) -> None:
        self.model = model
        self.steps = steps
        self.left = steps

    def step(self, states: Any, actions: Any) -> Any:
        self.left -= 1
        if self.left < 0:
            raise RuntimeError(f"the rollout needs more than its {self.steps} world-model steps")
        return self.model.step(states, actions)


def first_states(points: dict[int, Any]) -> dict[str, FloatArray]:
    """Per task, the state an episode starts from (its first point's replicate 0): the
    slots' warm-up rollouts start there."""
    states: dict[str, FloatArray] = {}
    with EpisodeResources() as resources:
        for index, point in points.items():
            if point.task not in states:
                world = resources.edge_world(point)
                keyed = stream_point(point.seeding, index)  # design.md §6.3
                world.reset(robot_streams(point.seed, keyed, 0, 0)["task_init"])
                states[point.task] = world.state()
    return states


class Slot(threading.Thread):
    """One server slot: its own models; serves one job at a time."""

    def __init__(self, server: Any, index: int) -> None:
        super().__init__(name=f"slot-{index}", daemon=True)
        self.server = server
        self.index = index
        self.ready = threading.Event()
        self.failed: Exception | None = None  # why it could not get ready, if it could not
        #: Each sweep point's policy, world model and hold (loaded by the thread).
        self.models: dict[int, tuple[Any, Any, Any]] = {}

    def run(self) -> None:
        server = self.server
        out = server.context.socket(zmq.PUSH)
        out.connect(REPLIES)
        try:
            with EpisodeResources() as resources:
                try:
                    self._load(resources)
                except Exception as error:  # the server says so rather than wait forever
                    log.exception("slot %d could not load its models", self.index)
                    self.failed = error
                    return
                finally:
                    self.ready.set()
                while (job := server.jobs.get()) is not None:
                    self._serve(job, self.models, out)
        finally:
            out.close(0)

    def _load(self, resources: EpisodeResources) -> None:
        """Each point's policy, world model and hold, each model warmed up by one rollout."""
        warmed: set[tuple[int, int]] = set()
        for index, point in self.server.points.items():
            task = resources.task(point.task)
            hold = make_safe_stop(
                task, point.edge, 1.0 / point.control.rate_hz, point.control.quiescence
            )
            policy, world_model = resources.models(point)
            self.models[index] = policy, world_model, hold
            if (id(policy), id(world_model)) not in warmed:
                warmed.add((id(policy), id(world_model)))
                request = Request(0, 0, self.server.first_states[point.task], 1, False)
                # the first episode's first request rebuilds the replica it stepped
                rollout(policy, world_model, hold, request, predict_last=True)

    def _take(self, job: Job) -> list[tuple[Session, Request, int]]:
        """The job's requests still to serve (a session that ended cancelled its own)."""
        taken = []
        with self.server.lock:
            for session, holder, arrived_ns in job.entries:
                if session.waiting is holder:
                    session.waiting = None
                if holder[0] is not None:
                    taken.append((session, holder[0], arrived_ns))
        return taken

    def _rollout(self, session: Session, request: Request, models: dict[int, Any]) -> Any:
        policy, world_model, hold = models[session.hello.point]
        if isinstance(world_model, Episodic) and self.index not in session.fresh_on:
            # a fresh replica before the first request of each episode it serves (design.md
            # §4.7); not again when it comes back to an episode after serving another's
            world_model.begin_episode()
            session.fresh_on.add(self.index)
        budget = self.server.bounds[session.hello.point].most_steps(request)
        started_ns = time.monotonic_ns()
        states, actions = rollout(
            policy,
            StepBudget(world_model, budget),
            hold,
            request,
            predict_last=session.hello.predict_last,
            noise=session.noise,
        )
        return states, actions, time.monotonic_ns() - started_ns

    def _serve(self, job: Job, models: dict[int, Any], out: zmq.Socket[Any]) -> None:
        started_ns = time.monotonic_ns()
        compute_ns = 0
        results = []
        for session, request, arrived_ns in self._take(job):
            serial = session.serial.to_bytes(8, "little")
            try:
                states, actions, took_ns = self._rollout(session, request, models)
            except Exception as error:  # that edge's episode ends; the slot serves on
                log.warning("edge %s: its rollout failed: %s", session.identity.hex(), error)
                message = f"the rollout failed: {type(error).__name__}: {error}"
                out.send_multipart([session.identity, serial, protocol.error_frame(message)])
                continue
            compute_ns += took_ns
            results.append((session, serial, request, arrived_ns, states, actions))
        if not results:
            return
        service_us = compute_ns // 1000  # the rollouts' own time, not the replica's reset
        # a batch is recorded at its longest request's steps, where the DES draws it (§2.8)
        steps = max(r.horizon + (0 if r.queued_actions is None else len(r.queued_actions))
                    for _, _, r, *_ in results)  # fmt: skip
        for session, serial, request, arrived_ns, states, actions in results:
            queue_us = (started_ns - arrived_ns) // 1000
            frame = protocol.encode_reply(
                request.request_id, states, actions,
                service_us=service_us, queue_us=queue_us, batch=len(results),
            )  # fmt: skip
            self.server.record({  # before the reply leaves: a reply's request is counted
                "steps": steps, "horizon": request.horizon,
                "batch": len(results), "service_us": service_us, "queue_us": queue_us,
            })  # fmt: skip
            out.send_multipart([session.identity, serial, frame])
