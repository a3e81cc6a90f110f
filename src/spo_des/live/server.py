"""``spo-des serve``: the cloud as a process, answering live edges with real compute.

One ZeroMQ ROUTER socket takes every edge's messages; each edge (one live episode at a
time) is a *session*, opened by its hello. Requests queue in arrival order for one of
``cloud.servers`` slots, threads that each own their policy and world model (an
oracle's replica is a PyBullet client, which is not shared between threads). With
``cloud.batch_window_ms > 0`` the requests arriving within the window of a batch's
first are served together by one slot, one after another: a CPU has no lock-step
batching to offer, so a batch costs the sum of its rollouts. An edge has at most one
request waiting for a slot: a newer one takes its place. An observation that awaits a
pull (async inference) first goes to the edge's policy server session, LeRobot's
one-place queue behind ``GetActions``, as in the DES cloud (design.md §3.8), and
reaches the slots' queue when a pull lets it.

Every message is checked against the scenario's bounds before any of it reaches a slot
(``spo_des.live.session``; docs/live.md, "Security"); a refused message ends its
edge's session with an ``error`` and is logged once per edge. With keys, only the
listed edges complete the CURVE handshake (``spo_des.live.auth``).

Each served request's real service time (µs, the rollout only) and queue wait are
sent back in the reply's header and, with ``--profile FILE``, recorded for the DES to
draw from (``cloud.service.samples_file``, design.md §2.8).
"""

from __future__ import annotations

import itertools
import logging
import queue
import signal
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pyarrow.parquet as pq
import zmq

from spo_des.core.messages import Request
from spo_des.core.seeding import episode_streams, stream_point
from spo_des.live import protocol
from spo_des.live.auth import (
    CURVE_FRAME_OVERHEAD,
    EdgeList,
    HandshakeLog,
    ServerKeys,
    curve_server,
    start_authenticator,
)
from spo_des.live.session import (
    Hello,
    Refusals,
    Refused,
    check_hello,
    check_pull,
    check_request,
    largest_frame,
    scenario_bounds,
)
from spo_des.live.slot import REPLIES, Job, Session, Slot, first_states
from spo_des.live.transport import HEARTBEAT_IVL_MS, HEARTBEAT_TIMEOUT_MS
from spo_des.models.protocols import FloatArray
from spo_des.models.runtime.prediction_noise import PredictionNoise

if TYPE_CHECKING:
    from spo_des.scenario.scenario import Scenario

log = logging.getLogger(__name__)

#: Messages taken from the socket per turn of the loop, so replies go out between them.
RECEIVE_BATCH = 64


@dataclass
class ServerStats:
    """What a server did: served requests, refused messages and handshakes."""

    served: int = 0
    replaced: int = 0  # waiting requests a newer one of the same edge took the place of
    refused: int = 0
    refused_edges: int = 0
    refused_handshakes: int = 0

    def line(self) -> str:
        return (
            f"served {self.served} requests ({self.replaced} replaced while waiting); "
            f"refused {self.refused} messages from {self.refused_edges} edge(s) and "
            f"{self.refused_handshakes} handshakes"
        )


class Server:
    """Serves ``scenario`` (its sweep points) on ``bind``; ``run`` until ``stop``."""

    def __init__(
        self,
        scenario: Scenario,
        bind: str,
        profile: Path | None = None,
        keys: ServerKeys | None = None,
    ) -> None:
        self.scenario = scenario
        self.points = {point.index: point.scenario for point in scenario.points()}
        self.first_states: dict[str, FloatArray] = {}  # per task, the slots' warm-up state
        self.bounds = scenario_bounds(scenario)
        self.profile_path = profile
        # a profile that exists is added to (a resumed live study's server records on)
        self.profile_rows: list[dict[str, int]] = (
            pq.read_table(profile).to_pylist() if profile is not None and profile.exists() else []
        )
        self.context = zmq.Context()
        self.authenticator: Any = None
        self.edge_list: EdgeList | None = None
        if keys is not None:
            self.authenticator, self.edge_list = start_authenticator(self.context, keys)
        self.router = self._router(bind, keys)
        self.endpoint = self.router.getsockopt_string(zmq.LAST_ENDPOINT)
        self.replies = self.context.socket(zmq.PULL)
        self.replies.bind(REPLIES)
        self.sessions: dict[bytes, Session] = {}
        self.refusals = Refusals()
        self.stats = ServerStats()
        self._serials = itertools.count()
        self.jobs: queue.Queue[Job | None] = queue.Queue()
        self.lock = threading.Lock()
        self.stopping = threading.Event()
        cloud = scenario.cloud
        self.window_ns = int(cloud.batch_window_ms * 1e6)
        self._open: Job | None = None
        self._open_until_ns = 0
        self.slots = [Slot(self, i) for i in range(cloud.servers)]

    def _router(self, bind: str, keys: ServerKeys | None) -> zmq.Socket[Any]:
        router = self.context.socket(zmq.ROUTER)
        router.setsockopt(zmq.LINGER, 0)
        router.setsockopt(zmq.HEARTBEAT_IVL, HEARTBEAT_IVL_MS)
        router.setsockopt(zmq.HEARTBEAT_TIMEOUT, HEARTBEAT_TIMEOUT_MS)
        # a bigger frame closes its connection before it is read (docs/live.md, "Security")
        largest = self.largest_frame = largest_frame(self.bounds)
        if keys is not None:
            curve_server(router, keys)
            largest += CURVE_FRAME_OVERHEAD  # the limit counts the encrypted frame
        router.setsockopt(zmq.MAXMSGSIZE, largest)
        self.handshakes = HandshakeLog(router)
        router.bind(bind)
        return router

    def start(self) -> None:
        """Start the slots and wait until each has loaded and warmed up its models."""
        self.first_states = first_states(self.points)
        for slot in self.slots:
            slot.start()
        for slot in self.slots:
            slot.ready.wait()
        failed = [slot for slot in self.slots if slot.failed is not None]
        if failed:
            self.stopping.set()
            self.close()
            raise RuntimeError(f"server slot {failed[0].index} could not load its models: "
                               f"{failed[0].failed}")  # fmt: skip

    def run(self) -> None:
        """Answer edges until ``stopping`` is set; then close everything."""
        poller = zmq.Poller()
        poller.register(self.router, zmq.POLLIN)
        poller.register(self.replies, zmq.POLLIN)
        poller.register(self.handshakes.monitor, zmq.POLLIN)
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
                if self.handshakes.monitor in events:
                    self.handshakes.read()
                if self._open is not None and time.monotonic_ns() >= self._open_until_ns:
                    self.jobs.put(self._open)
                    self._open = None
        finally:
            self.close()

    def _receive(self) -> None:
        for parts in _pending(self.router, RECEIVE_BATCH):
            identity = parts[0]
            try:
                if len(parts) != 2:
                    raise Refused(f"a message of {len(parts) - 1} frames; every message is one")
                self._handle(identity, parts[1], time.monotonic_ns())
            except (Refused, protocol.ProtocolError) as error:
                self._refuse(identity, str(error))
            except Exception as error:  # a bad message ends that edge's session, not the server
                log.exception("edge %s: a message the checks let through failed", identity.hex())
                self._refuse(identity, f"{type(error).__name__}: {error}")

    def _refuse(self, identity: bytes, reason: str) -> None:
        session = self.sessions.pop(identity, None)
        if session is not None:
            self._end(session)
        self.refusals.refuse(identity, reason)
        self.router.send_multipart([identity, protocol.error_frame(reason)])

    def _handle(self, identity: bytes, frame: bytes, arrived_ns: int) -> None:
        kind = protocol.message_type(frame)
        if kind == protocol.HELLO:
            hello = check_hello(protocol.decode_control(frame), self.scenario.name, self.bounds)
            old = self.sessions.pop(identity, None)
            if old is not None:
                self._end(old)
            self.sessions[identity] = self._session(identity, hello)
            ready = protocol.encode_control(protocol.READY, {"servers": len(self.slots)})
            self.router.send_multipart([identity, ready])
        elif kind == protocol.BYE:
            session = self.sessions.pop(identity, None)
            if session is not None:  # a bye outside a session changes nothing
                self._end(session)
                self.write_profile()
        elif kind == protocol.REQUEST:
            session = self.sessions.get(identity)
            if session is None:
                raise Refused("request: before the episode's hello")
            bounds = self.bounds[session.hello.point]
            self._queue(session, check_request(frame, bounds, session.hello.strategy), arrived_ns)
        elif kind == protocol.PULL:
            session = self.sessions.get(identity)
            if session is None:
                raise Refused("pull: before the episode's hello")
            check_pull(frame, self.bounds[session.hello.point], session.hello.strategy)
            with self.lock:
                served = session.policy.pull()
            if served is not None:
                self._enqueue(session, served, arrived_ns)
        else:
            raise Refused(f"a message of type {kind}; an edge sends hello, request, pull or bye")

    def _session(self, identity: bytes, hello: Hello) -> Session:
        noise = None
        point = self.points[hello.point]
        cfg = point.model.prediction_noise
        if cfg is not None and cfg.size != 0:
            # the stream the DES cloud draws a degraded oracle's errors from (design.md §4.8)
            keyed = stream_point(point.seeding, hello.point)  # design.md §6.3
            rng = episode_streams(point.seed, keyed, hello.replicate)
            noise = PredictionNoise(
                rng["prediction_noise"], hello.weights, size=cfg.size, growth=cfg.growth
            )
        return Session(identity, next(self._serials), hello, noise)

    def _end(self, session: Session) -> None:
        """A session is over: its waiting request, if any, is never served."""
        with self.lock:
            if session.waiting is not None:
                session.waiting[0] = None
                session.waiting = None

    def _queue(self, session: Session, request: Request, arrived_ns: int) -> None:
        if request.awaits_pull:  # LeRobot's one-place queue behind its pulls (§3.8)
            with self.lock:
                served = session.policy.observe(request)
            if served is None:
                return
            request = served
        self._enqueue(session, request, arrived_ns)

    def _enqueue(self, session: Session, request: Request, arrived_ns: int) -> None:
        with self.lock:
            if session.waiting is not None:  # one waiting request per edge: the newest
                session.waiting[0] = request
                self.stats.replaced += 1
                return
            holder: list[Request | None] = [request]
            session.waiting = holder
        entry = (session, holder, arrived_ns)
        if self.window_ns <= 0:
            self.jobs.put(Job([entry]))
        elif self._open is not None:
            self._open.entries.append(entry)
        else:
            self._open = Job([entry])
            self._open_until_ns = arrived_ns + self.window_ns

    def _send_replies(self) -> None:
        for identity, serial, frame in _pending(self.replies, RECEIVE_BATCH):
            session = self.sessions.get(identity)
            if session is None or session.serial != int.from_bytes(serial, "little"):
                continue  # its session ended while the slot served it
            if protocol.message_type(frame) == protocol.ERROR:
                self.sessions.pop(identity)
                self._end(session)
            self.router.send_multipart([identity, frame])

    def record(self, row: dict[str, int]) -> None:
        with self.lock:
            self.profile_rows.append(row)
            self.stats.served += 1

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
        self.stats.refused = self.refusals.messages
        self.stats.refused_edges = self.refusals.edges
        self.stats.refused_handshakes = self.handshakes.failed + (
            self.edge_list.refused if self.edge_list is not None else 0
        )
        self.handshakes.close()
        if self.authenticator is not None:
            self.authenticator.stop()
        self.replies.close(0)
        self.router.close(0)
        self.context.term()


def _pending(socket: zmq.Socket[Any], most: int) -> Iterator[list[bytes]]:
    """Up to ``most`` multipart messages already waiting on ``socket``, without blocking."""
    for _ in range(most):
        try:
            yield socket.recv_multipart(zmq.NOBLOCK)
        except zmq.Again:
            return


def serve(
    scenario: Scenario,
    bind: str,
    profile: Path | None = None,
    keys: ServerKeys | None = None,
    ready: Callable[[str], None] = lambda endpoint: None,
) -> ServerStats:
    """Serve until SIGINT or SIGTERM; ``ready(endpoint)`` once the models are loaded."""
    server = Server(scenario, bind, profile, keys)

    def stop(signum: int, frame: Any) -> None:
        server.stopping.set()

    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    server.start()
    ready(server.endpoint)
    server.run()
    return server.stats
