"""`spo-des serve`'s own parts, with the real server in a thread (or a child process)
and raw edge sockets: batching, replacement and eviction, the slots' warm-up and their replica's
rebuilds, and what happens when a server cannot start. Edges ask in lock step wherever
an order matters, so the order is set here, not by timing; no time is asserted.
"""

from __future__ import annotations

import threading
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from helpers import live_scenario

from spo_des.core.messages import Pull, Request
from spo_des.live import protocol
from spo_des.live.transport import ServerLost
from spo_des.scenario import load_scenario
from spo_des.study.calibrate import Calibrator
from spo_des.study.episode import EpisodeKey
from spo_des.study.resources import EpisodeResources

CAP_S = 300  # the longest a child process may take to answer here, never a measure
SCENARIO = live_scenario(
    "live_server_test",
    strategies={
        "spo": {"k_min": 2, "k_max": 10, "beta": 1},
        "async_threshold": {"actions_per_chunk": 4},
    },
)


@pytest.fixture(scope="module")
def scenario_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("live_server") / "live_server_test.yaml"
    path.write_text(yaml.safe_dump(SCENARIO), encoding="utf-8")
    return path


def _job(path: Path, label: str = "spo") -> tuple[Any, Any, Any]:
    point = load_scenario(path).points()[0].scenario
    spec = point.strategy(label)
    return point, EpisodeKey(0, "", spec.label, spec.kind, 0), Calibrator()(point)


def _hello(scenario: Any, key: Any, tube: Any) -> bytes:
    from spo_des.live.edge import hello

    return protocol.encode_control(protocol.HELLO, hello(scenario, key, tube))


def _answers(sockets: list[Any], count: int) -> list[tuple[int, bytes]]:
    """The next ``count`` frames from any of ``sockets``, as (socket index, frame)."""
    import zmq

    poller = zmq.Poller()
    for socket in sockets:
        poller.register(socket, zmq.POLLIN)
    got: list[tuple[int, bytes]] = []
    while len(got) < count:
        events = dict(poller.poll(30_000))
        assert events, "the server did not answer within 30 s"
        for index, socket in enumerate(sockets):
            if socket in events:
                got.append((index, socket.recv()))
    return got


def test_the_server_batches_requests_of_two_edges_replaces_and_evicts_waiting_ones(
    scenario_file: Path,
) -> None:
    """The real server in a thread, two edge sockets; a batch window of 2 s holds every
    request sent here in one batch, so what is batched, replaced and evicted does not
    depend on timing. Edge 0 (spo) sends two requests: the second takes the first's place
    in the slots' queue. Edge 1 (async_threshold) sends two observations that await a
    pull: the second evicts the waiting first (must-go included), and its pull serves it."""
    import zmq

    from spo_des.live.server import Server

    scenario = load_scenario(scenario_file, ["cloud.batch_window_ms=2000"])
    point, key, tube = _job(scenario_file)
    pulling = _job(scenario_file, "async_threshold")[1]
    server = Server(scenario, "tcp://127.0.0.1:*")
    server.start()
    thread = threading.Thread(target=server.run)
    thread.start()
    context = zmq.Context()
    edges = [context.socket(zmq.DEALER) for _ in range(2)]
    try:
        for socket, strategy in zip(edges, (key, pulling), strict=True):
            socket.connect(server.endpoint)
            socket.send(_hello(point, strategy, tube))
        ready = _answers(edges, 2)
        assert sorted(i for i, _ in ready) == [0, 1]
        assert all(protocol.message_type(f) == protocol.READY for _, f in ready)
        with EpisodeResources() as resources:
            world = resources.edge_world(point)
            world.make_fresh()
            world.reset(np.random.default_rng(0))
            observation = world.state()

        def request(request_id: int, awaits_pull: bool = False, must_go: bool = False) -> bytes:
            message = Request(
                request_id, 0, observation, 4, False, awaits_pull=awaits_pull, must_go=must_go
            )
            return protocol.encode_request(message, 8)

        edges[0].send(request(0))
        edges[0].send(request(1))  # takes request 0's place in the slots' queue
        edges[1].send(request(0, awaits_pull=True, must_go=True))
        edges[1].send(request(1, awaits_pull=True))  # evicts the waiting must-go 0
        edges[1].send(protocol.encode_pull(Pull(0, 0)))  # LeRobot's GetActions: serves 1
        replies = _answers(edges, 2)
    finally:
        server.stopping.set()
        thread.join()
        for socket in edges:
            socket.close(0)
        context.term()
    decoded = {index: protocol.decode_reply(frame) for index, frame in replies}
    assert sorted(decoded) == [0, 1]
    assert decoded[0].request_id == 1 and decoded[1].request_id == 1  # each edge's 0 went
    assert decoded[0].batch == decoded[1].batch == 2
    assert server.stats.replaced == 1  # edge 0's; edge 1's was evicted before it queued
    for reply in decoded.values():  # a 4-step chunk rolled out from the observation sent
        assert reply.actions.shape[0] == 4
        np.testing.assert_array_equal(reply.states[0], observation.astype(np.float32))


def test_a_slot_warms_up_before_it_is_ready_and_rebuilds_its_replica_once_per_episode(
    scenario_file: Path,
) -> None:
    """The real server in a thread, one slot, three edges asking in lock step (so the
    order of what the slot serves is set here, not by timing). Each episode's first
    request gets a fresh replica, rebuilt if anything stepped it, and the first one's
    is rebuilt too: the warm-up stepped it before the slot was ready (without a warm-up
    the counts would be 0, 1, 1, 1, 1, 2). Coming back to an episode after serving
    another's does not rebuild it again (rebuilding at every switch: 1, 2, 3, 4, 5, 6)."""
    import zmq

    from spo_des.live.server import Server

    point, key, tube = _job(scenario_file)
    server = Server(load_scenario(scenario_file), "tcp://127.0.0.1:*")
    server.start()
    replica = server.slots[0].models[0][1].world
    assert replica.rebuilds == 0
    thread = threading.Thread(target=server.run)
    thread.start()
    context = zmq.Context()
    edges = [context.socket(zmq.DEALER) for _ in range(3)]
    rebuilds = []
    try:
        for socket in edges:
            socket.connect(server.endpoint)
            socket.send(_hello(point, key, tube))
        assert sorted(i for i, _ in _answers(edges, 3)) == [0, 1, 2]
        observation = server.first_states[point.task]
        for request_id, asking in enumerate([0, 1, 0, 1, 0, 2]):
            message = Request(request_id, 0, observation, 3, False)
            edges[asking].send(protocol.encode_request(message, 8))
            ((_, frame),) = _answers([edges[asking]], 1)
            assert protocol.decode_reply(frame).request_id == request_id
            rebuilds.append(replica.rebuilds)
    finally:
        server.stopping.set()
        thread.join()
        for socket in edges:
            socket.close(0)
        context.term()
    assert rebuilds == [1, 2, 2, 2, 2, 3]  # rebuilt for edges 1 and 2's first requests only


def test_a_slot_that_cannot_get_ready_stops_the_server_instead_of_a_hang(
    scenario_file: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import spo_des.live.slot as slot
    from spo_des.live.server import Server

    def broken(*args: Any, **kw: Any) -> Any:
        raise RuntimeError("no such model")

    monkeypatch.setattr(slot, "rollout", broken)  # the warm-up's rollout fails
    server = Server(load_scenario(scenario_file), "tcp://127.0.0.1:*")
    with pytest.raises(RuntimeError, match="slot 0 could not load its models: no such model"):
        server.start()
    assert server.context.closed


def test_a_local_server_that_prints_no_address_is_given_up_on_not_waited_for_forever() -> None:
    """`local_server`'s wait for the address: a child that never prints one (here, one
    that sleeps) is killed after the cap; one that exits says its status; once the
    address is read, what the child prints later is still the caller's to read."""
    import subprocess
    import sys

    from spo_des.live.study import _wait_for_address

    def child(code: str) -> subprocess.Popen[str]:
        return subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)

    silent = child("import time; time.sleep(600)")
    with pytest.raises(ServerLost, match=r"printed no address within 0\.5 s"):
        _wait_for_address(silent, within_s=0.5)
    assert silent.returncode is not None
    with pytest.raises(ServerLost, match=r"did not start \(exit status 3\)"):
        _wait_for_address(child("import sys; print('loading'); sys.exit(3)"))
    talking = child(
        "print('CURVE: ...'); print('serving x on tcp://127.0.0.1:7'); print('stopped')"
    )
    assert _wait_for_address(talking) == "tcp://127.0.0.1:7"
    assert talking.communicate(timeout=CAP_S)[0] == "stopped\n"
