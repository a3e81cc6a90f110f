"""``spo-des serve``: the cloud as a process, answering live edges with real compute.

One ZeroMQ ROUTER socket takes every edge's messages; each edge (one live episode at a
time) is a *session*, opened by its hello. Requests queue in arrival order for one of
``cloud.servers`` slots, threads that each own their policy and world model (an
oracle's replica is a PyBullet client, which is not shared between threads). With
``cloud.batch_window_ms > 0`` the requests arriving within the window of a batch's
first are served together by one slot, one after another: a CPU has no lock-step
batching to offer, so a batch costs the sum of its rollouts. An observation that
awaits a pull (async inference) goes to the edge's policy server session, LeRobot's
one-place queue behind ``GetActions``, as in the DES cloud (design.md §3.8).

Each served request's real service time (µs, the rollout only) and queue wait are
sent back in the reply's header and, with ``--profile FILE``, recorded for the DES to
draw from (``cloud.service.samples_file``, design.md §2.8).
"""

from __future__ import annotations

import logging
import queue
import signal
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq
import zmq

from spo_des.core.messages import Request
from spo_des.core.seeding import episode_streams, stream_point
from spo_des.live import protocol
from spo_des.live.transport import HEARTBEAT_IVL_MS, HEARTBEAT_TIMEOUT_MS
from spo_des.models.runtime.prediction_noise import PredictionNoise
from spo_des.sim.cloud import rollout
from spo_des.sim.policy_server import PolicyServerSession
from spo_des.sim.safe_stop import make_safe_stop
from spo_des.study.resources import EpisodeResources

log = logging.getLogger(__name__)

_REPLIES = "inproc://spo-des-replies"


@dataclass
class Session:
    """One edge's episode: its scenario point and what its rollouts need."""

    identity: bytes
    point: int
    predict_last: bool
    noise: PredictionNoise | None
    #: LeRobot's policy server for the requests that await a pull (design.md §3.8)
    policy: PolicyServerSession = field(default_factory=PolicyServerSession)


@dataclass
class Job:
    """Requests served together (one, without batching), each with its arrival (ns)."""

    entries: list[tuple[Session, Request, int]] = field(default_factory=list)


class Server:
    """Serves ``scenario`` (its sweep points) on ``bind``; ``run`` until ``stop``."""

    def __init__(self, scenario: Any, bind: str, profile: Path | None = None) -> None:
        self.scenario = scenario
        self.points = {point.index: point.scenario for point in scenario.points()}
        self.profile_path = profile
        # a profile that exists is added to (a resumed live study's server records on)
        self.profile_rows: list[dict[str, int]] = (
            pq.read_table(profile).to_pylist() if profile is not None and profile.exists() else []
        )
        self.context = zmq.Context()
        self.router = self.context.socket(zmq.ROUTER)
        self.router.setsockopt(zmq.LINGER, 0)
        self.router.setsockopt(zmq.HEARTBEAT_IVL, HEARTBEAT_IVL_MS)
        self.router.setsockopt(zmq.HEARTBEAT_TIMEOUT, HEARTBEAT_TIMEOUT_MS)
        self.router.bind(bind)
        self.endpoint = self.router.getsockopt_string(zmq.LAST_ENDPOINT)
        self.replies = self.context.socket(zmq.PULL)
        self.replies.bind(_REPLIES)
        self.sessions: dict[bytes, Session] = {}
        self.jobs: queue.Queue[Job | None] = queue.Queue()
        self.lock = threading.Lock()
        self.stopping = threading.Event()
        cloud = scenario.cloud
        self.window_ns = int(cloud.batch_window_ms * 1e6)
        self._open: Job | None = None
        self._open_until_ns = 0
        self.slots = [Slot(self, i) for i in range(cloud.servers)]

    def start(self) -> None:
        """Start the slots and wait until each has loaded its models."""
        for slot in self.slots:
            slot.start()
        for slot in self.slots:
            slot.ready.wait()

    def run(self) -> None:
        """Answer edges until ``stopping`` is set; then close everything."""
        poller = zmq.Poller()
        poller.register(self.router, zmq.POLLIN)
        poller.register(self.replies, zmq.POLLIN)
        try:
            while not self.stopping.is_set():
                timeout = 100
                if self._open is not None:
                    timeout = max(0, (self._open_until_ns - time.monotonic_ns()) // 1_000_000)
                events = dict(poller.poll(timeout))
                if self.replies in events:
                    self._send_replies()
                if self.router in events:
                    self._receive()
                if self._open is not None and time.monotonic_ns() >= self._open_until_ns:
                    self.jobs.put(self._open)
                    self._open = None
        finally:
            self.close()

    def _receive(self) -> None:
        for identity, frame in _pending(self.router):
            try:
                self._handle(identity, frame, time.monotonic_ns())
            except Exception as error:  # a bad message ends that edge's session, not the server
                log.warning("edge %s: %s", identity.hex(), error)
                self.sessions.pop(identity, None)
                answer = protocol.encode_control(protocol.ERROR, {"error": str(error)})
                self.router.send_multipart([identity, answer])

    def _handle(self, identity: bytes, frame: bytes, arrived_ns: int) -> None:
        kind = protocol.message_type(frame)
        if kind == protocol.HELLO:
            self.sessions[identity] = self._session(identity, protocol.decode_control(frame))
            ready = protocol.encode_control(protocol.READY, {"servers": len(self.slots)})
            self.router.send_multipart([identity, ready])
        elif kind == protocol.BYE:
            self.sessions.pop(identity, None)
            self.write_profile()
        elif kind == protocol.REQUEST:
            session = self.sessions.get(identity)
            if session is None:
                raise protocol.ProtocolError("a request before the episode's hello")
            self._queue(session, protocol.decode_request(frame), arrived_ns)
        elif kind == protocol.PULL:
            session = self.sessions.get(identity)
            if session is None:
                raise protocol.ProtocolError("a pull before the episode's hello")
            protocol.decode_pull(frame)
            with self.lock:
                served = session.policy.pull()
            if served is not None:
                self._enqueue(session, served, arrived_ns)
        else:
            raise protocol.ProtocolError(f"unexpected message of type {kind}")

    def _session(self, identity: bytes, hello: dict[str, Any]) -> Session:
        point = self.points.get(int(hello["point"]))
        if point is None or hello.get("scenario") != self.scenario.name:
            raise ValueError(
                f"this server serves scenario {self.scenario.name!r} (points "
                f"{sorted(self.points)}); the edge runs {hello.get('scenario')!r} point "
                f"{hello.get('point')}"
            )
        noise = None
        cfg = point.model.prediction_noise
        if cfg is not None and cfg.size != 0:
            # the stream the DES cloud draws a degraded oracle's errors from (design.md §4.8)
            keyed = stream_point(point.seeding, int(hello["point"]))
            rng = episode_streams(point.seed, keyed, int(hello["replicate"]))
            weights = np.asarray(hello["weights"], dtype=np.float64)
            noise = PredictionNoise(
                rng["prediction_noise"], weights, size=cfg.size, growth=cfg.growth
            )
        return Session(identity, int(hello["point"]), bool(hello["predict_last"]), noise)

    def _queue(self, session: Session, request: Request, arrived_ns: int) -> None:
        if request.awaits_pull:
            with self.lock:
                served = session.policy.observe(request)
            if served is None:
                return
            request = served
        self._enqueue(session, request, arrived_ns)

    def _enqueue(self, session: Session, request: Request, arrived_ns: int) -> None:
        entry = (session, request, arrived_ns)
        if self.window_ns <= 0:
            self.jobs.put(Job([entry]))
        elif self._open is not None:
            self._open.entries.append(entry)
        else:
            self._open = Job([entry])
            self._open_until_ns = arrived_ns + self.window_ns

    def _send_replies(self) -> None:
        for identity, frame in _pending(self.replies):
            if identity in self.sessions:
                self.router.send_multipart([identity, frame])

    def record(self, row: dict[str, int]) -> None:
        with self.lock:
            self.profile_rows.append(row)

    def write_profile(self) -> None:
        if self.profile_path is None:
            return
        from spo_des.core.service_profile import write_profile

        with self.lock:
            rows = list(self.profile_rows)
        if rows:
            write_profile(self.profile_path, rows)

    def close(self) -> None:
        for _ in self.slots:
            self.jobs.put(None)
        for slot in self.slots:
            slot.join()
        self.write_profile()
        self.replies.close(0)
        self.router.close(0)
        self.context.term()


def _pending(socket: zmq.Socket[Any]) -> Iterator[list[bytes]]:
    """The multipart messages already waiting on ``socket``, without blocking."""
    while True:
        try:
            yield socket.recv_multipart(zmq.NOBLOCK)
        except zmq.Again:
            return


class Slot(threading.Thread):
    """One server slot: its own models; serves one job at a time."""

    def __init__(self, server: Server, index: int) -> None:
        super().__init__(name=f"slot-{index}", daemon=True)
        self.server = server
        self.ready = threading.Event()
        self._session: Session | None = None  # whose episode the replica last served

    def run(self) -> None:
        server = self.server
        out = server.context.socket(zmq.PUSH)
        out.connect(_REPLIES)
        with EpisodeResources() as resources:
            models = {}
            for index, point in server.points.items():
                task = resources.task(point.task)
                hold = make_safe_stop(
                    task, point.edge, 1.0 / point.control.rate_hz, point.control.quiescence
                )
                models[index] = (*resources.models(point), hold)
            self.ready.set()
            while (job := server.jobs.get()) is not None:
                self._serve(job, models, out)
        out.close(0)

    def _serve(self, job: Job, models: dict[int, Any], out: zmq.Socket[Any]) -> None:
        server = self.server
        started_ns = time.monotonic_ns()
        compute_ns = 0
        requests = [request for _, request, _ in job.entries]
        results = []
        for (session, _, arrived_ns), request in zip(job.entries, requests, strict=True):
            policy, world_model, hold = models[session.point]
            begin = getattr(world_model, "begin_episode", None)
            if begin is not None and self._session is not session:
                begin()  # a fresh replica for each episode it serves (design.md §4.7)
                self._session = session
            rollout_ns = time.monotonic_ns()
            states, actions = rollout(
                policy,
                world_model,
                hold,
                request,
                predict_last=session.predict_last,
                noise=session.noise,
            )
            compute_ns += time.monotonic_ns() - rollout_ns
            results.append((session, request, arrived_ns, states, actions))
        service_us = compute_ns // 1000  # the rollouts' own time, not the replica's reset
        # a batch is recorded at its longest request's steps, where the DES draws it (§2.8)
        steps = max(r.horizon + (0 if r.queued_actions is None else len(r.queued_actions))
                    for r in requests)  # fmt: skip
        for session, request, arrived_ns, states, actions in results:
            queue_us = (started_ns - arrived_ns) // 1000
            frame = protocol.encode_reply(
                request.request_id, states, actions,
                service_us=service_us, queue_us=queue_us, batch=len(results),
            )  # fmt: skip
            out.send_multipart([session.identity, frame])
            server.record({
                "steps": steps, "horizon": request.horizon,
                "batch": len(results), "service_us": service_us, "queue_us": queue_us,
            })  # fmt: skip


def serve(scenario: Any, bind: str, profile: Path | None = None) -> None:
    """Serve until SIGINT or SIGTERM; prints ``serving on ENDPOINT`` once ready."""
    server = Server(scenario, bind, profile)

    def stop(signum: int, frame: Any) -> None:
        server.stopping.set()

    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    server.start()
    print(f"serving {scenario.name} on {server.endpoint}", flush=True)
    server.run()
