"""The live edge: the DES's own episode (``assembly.simulate``) with a remote cloud, paced
by the host clock (docs/live.md).

Everything on the edge is the code the DES runs: ``EdgeNode``, the strategy, the cache,
the verifier, SafeStop, the trace, the links. Two parts differ:

- the cloud is :class:`RemoteCloud`, a path element that sends each request over the
  socket and puts each reply into the cloud's ``out`` when it arrives;
- the environment is paced by :class:`~spo_des.live.clock.RealTime`.

With the shaper on (``shaper: scenario``), the scenario's own seeded links delay, drop
and gate every message in real time, exactly as in the DES (the uplink holds a request
until its delivery µs, then sends it; a reply that arrives is put into the downlink at
that µs). With ``shaper: none`` messages go straight to the socket and back.
"""

from __future__ import annotations

import gc
import logging
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import pyarrow as pa
import simpy

from spo_des.core.messages import Pull, Request, reply_to
from spo_des.core.seeding import stream_point
from spo_des.live import protocol
from spo_des.live.auth import EdgeKeys
from spo_des.live.clock import RealTime
from spo_des.live.session import StrategyBounds, strategy_bounds
from spo_des.live.transport import Connection, ServerLost
from spo_des.network.path import Element, Unwired
from spo_des.sim.assembly import cache_alignment, robot_streams, simulate
from spo_des.sim.safe_stop import make_safe_stop
from spo_des.sim.verifier import Tube, nominal_weights

if TYPE_CHECKING:
    from spo_des.scenario.scenario import Scenario

log = logging.getLogger(__name__)

SHAPERS = ("scenario", "none")
#: After the server is lost, the episode ends once the robot has held this many ticks.
HOLD_TICKS_AFTER_LOSS = 10


@dataclass
class Slots:
    capacity: int


class RemoteCloud:
    """The cloud as a path element on the edge's side of the socket.

    It has the counters ``CloudServer`` keeps (``busy_us``, ``queue_delays_us``,
    ``batch_sizes``, ``generated``), filled from what the server reports with each
    reply, so the episode row is the DES's row. ``hops`` records each answered request
    as the edge saw it: from the real send to the reply's arrival, a service time that
    includes the socket, the loopback, the server's own I/O and its hand-over to a slot
    (docs/live.md, "The validity study").

    A request beyond the bounds the server holds the strategy to (``bounds``) is not
    sent, and the first is logged: the strategy then waits as for a lost reply, where
    the server would have ended the episode (docs/live.md, "Security").
    """

    def __init__(
        self,
        env: simpy.Environment,
        connection: Connection,
        servers: int,
        clock: Callable[[], int],
        shape: tuple[int, StrategyBounds],
    ) -> None:
        self.env = env
        self.connection = connection
        self.clock = clock
        self.d_a, self.bounds = shape
        self.sent = 0  # requests sent (resends included)
        self.unsent = 0  # requests beyond the bounds
        self.out: Element = Unwired("cloud")
        self.slots = Slots(servers)
        self.busy_us = 0
        self.generated = 0
        self.queue_delays_us: list[int] = []
        self.batch_sizes: list[int] = []
        self.hops: list[dict[str, int]] = []  # one profile row per answered request (§2.8)
        self._sent: dict[int, tuple[Request, int]] = {}

    def set_speed(self, at_us: int, factor: float) -> None:
        raise ValueError("a cloud_speed event cannot be applied to a live server")

    def put(self, request: Request | Pull) -> None:
        """A request (or a pull) reached the cloud's side of the link: send it now."""
        if isinstance(request, Pull):
            self.connection.send(protocol.encode_pull(request))
            return
        queued = 0 if request.queued_actions is None else len(request.queued_actions)
        if request.horizon > self.bounds.horizon or queued > self.bounds.queued:
            if not self.unsent:
                log.warning(
                    "request %d (horizon %d, %d queued) is beyond what the server serves "
                    "(%d, %d queued): not sent", request.request_id, request.horizon,
                    queued, self.bounds.horizon, self.bounds.queued,
                )  # fmt: skip
            self.unsent += 1
            return
        frame = protocol.encode_request(request, self.d_a)
        sent_us = self.clock()  # before the send: a stall after it is part of the hop
        if self.connection.send(frame):
            self.sent += 1
            self._sent[request.request_id] = request, sent_us

    def receive(self, frame: bytes) -> None:
        """A frame arrived (now): a reply becomes the chunk the DES cloud would send."""
        kind = protocol.message_type(frame)
        if kind == protocol.ERROR:
            self.connection.lost = f"the cloud server: {protocol.decode_control(frame)['error']}"
            return
        if kind != protocol.REPLY:
            raise protocol.ProtocolError(f"unexpected message of type {kind} from the cloud")
        reply = protocol.decode_reply(frame)
        sent = self._sent.pop(reply.request_id, None)
        if sent is None:
            return  # not ours (a reply the server sent as an earlier episode ended)
        request, sent_us = sent
        now = int(self.env.now)
        queued = 0 if request.queued_actions is None else len(request.queued_actions)
        self.hops.append({
            "steps": request.horizon + queued, "horizon": request.horizon,
            "batch": reply.batch, "service_us": max(1, now - sent_us),
            "queue_us": reply.queue_us,
        })  # fmt: skip
        chunk = reply_to(request, reply.states, reply.actions, now)
        self.generated += chunk.horizon
        self.busy_us += reply.service_us
        self.queue_delays_us.append(reply.queue_us)
        self.batch_sizes.append(reply.batch)
        self.out.put(chunk)


class LiveRuntime:
    """What ``assembly.simulate`` needs to run an episode live instead of simulated."""

    def __init__(
        self,
        connection: Connection,
        *,
        shaper: str,
        servers: int,
        shape: tuple[int, StrategyBounds],
    ) -> None:
        if shaper not in SHAPERS:
            raise ValueError(f"shaper must be one of {SHAPERS}, got {shaper!r}")
        self.connection = connection
        self.shaped = shaper == "scenario"
        self.servers = servers
        self.shape = shape  # the task's d_a and the strategy's bounds
        self.clock = RealTime(connection.poll)
        self.cloud: RemoteCloud | None = None
        self.lost_at_tick = -1

    def make_cloud(self, env: simpy.Environment) -> RemoteCloud:
        self.cloud = RemoteCloud(env, self.connection, self.servers, self.clock.now_us, self.shape)
        return self.cloud

    def run(self, env: simpy.Environment, done: simpy.Event, edge_state: Any) -> None:
        assert self.cloud is not None
        cloud = self.cloud

        def stop() -> bool:
            if not self.connection.lost:
                return False
            if self.lost_at_tick < 0:
                self.lost_at_tick = edge_state.ticks
            held = edge_state.held[-HOLD_TICKS_AFTER_LOSS:]
            return len(held) == HOLD_TICKS_AFTER_LOSS and all(held)

        self.clock.start()
        self.clock.run(env, done, cloud.receive, stop)
        if self.connection.lost:
            raise ServerLost(
                f"{self.connection.lost} at tick {self.lost_at_tick}; the robot was held "
                f"from tick {edge_state.ticks - HOLD_TICKS_AFTER_LOSS} on"
            )


@dataclass
class LiveEpisode:
    row: dict[str, Any]
    ticks: pa.Table
    hops: list[dict[str, int]]  # the cloud as the edge saw it, one row per reply
    sent: int = 0  # requests sent to the server, resends included


def run_live_episode(
    scenario: Scenario,
    key: Any,
    tube: Tube,
    resources: Any,
    address: str,
    *,
    shaper: str = "scenario",
    connect_timeout_s: float = 30.0,
    keys: EdgeKeys | None = None,
) -> LiveEpisode:
    """One episode of ``scenario`` live against the server at ``address``."""
    if scenario.cloud.robots != 1:
        raise ValueError("live mode runs one robot per edge process (cloud.robots: 1)")
    task = resources.task(scenario.task)
    streams = robot_streams(
        scenario.seed, stream_point(scenario.seeding, key.point), key.replicate, 0
    )
    world = resources.edge_world(scenario)
    world.make_fresh()
    world.reset(streams["task_init"])
    hold = make_safe_stop(
        task, scenario.edge, 1.0 / scenario.control.rate_hz, scenario.control.quiescence
    )
    shape = task.d_a, strategy_bounds(scenario.strategy(key.strategy))
    connection = Connection(address, keys=keys)
    try:
        connection.request_reply(protocol.HELLO, hello(scenario, key, tube), connect_timeout_s)
        runtime = LiveRuntime(
            connection, shaper=shaper, servers=scenario.cloud.servers, shape=shape
        )
        # A full collection can take tens of ms: none runs while the robot is paced.
        gc.collect()
        gc.disable()
        try:
            outcome = simulate(
                scenario, key, tube, [streams], task, [world], (None, None), hold,
                runtime=runtime,
            )  # fmt: skip
        finally:
            gc.enable()
        connection.send(protocol.encode_control(protocol.BYE, {}))
    finally:
        connection.close()
    edge = outcome.edges[0]
    ticks = outcome.ticks[0]
    late_ms = np.asarray(edge.tick_late_us, dtype=np.float64) / 1000.0
    busy_ms = np.asarray(edge.tick_busy_us, dtype=np.float64) / 1000.0
    ticks = ticks.append_column("tick_late_ms", pa.array(late_ms, pa.float64()))
    ticks = ticks.append_column("tick_busy_ms", pa.array(busy_ms, pa.float64()))
    assert runtime.cloud is not None
    return LiveEpisode(outcome.rows[0], ticks, runtime.cloud.hops, runtime.cloud.sent)


def hello(scenario: Scenario, key: Any, tube: Tube) -> dict[str, Any]:
    """What the server needs to serve the episode as the DES cloud would (a degraded
    oracle's noise is drawn in units of the tube's nominal W, design.md §4.8)."""
    return {
        "scenario": scenario.name,
        "point": key.point,
        "replicate": key.replicate,
        "strategy": key.strategy,
        "predict_last": cache_alignment(scenario, key.strategy) == "post",
        "weights": [float(w) for w in nominal_weights(tube.weights)],
    }
