"""`spo-des serve` lets in only its own edges and computes only within its scenario.

Real parts throughout: the server (in a thread, or a `spo-des serve` process), ZeroMQ
over loopback, CURVE keys made by `spo-des keys`. Every wait has a generous cap and
nothing asserts a time: what is checked is what the server answered, refused, counted
and computed (docs/live.md, "Security").
"""

from __future__ import annotations

import json
import logging
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
import zmq
import zmq.utils.monitor
from helpers import live_scenario

from spo_des.core.messages import Pull, Request
from spo_des.live import protocol
from spo_des.live.server import Server
from spo_des.live.session import (
    MAX_JOINT_SPEED_RAD_S,
    Refused,
    check_hello,
    check_pull,
    check_request,
    largest_frame,
    scenario_bounds,
)
from spo_des.scenario import load_scenario

WAIT_MS = 30_000  # the longest any answer may take (a loaded machine), never a measure
SCENARIO = live_scenario(
    "security_test",
    strategies={
        "spo": {"k_min": 2, "k_max": 10, "beta": 1},
        "spo_pipelined": {"k_min": 2, "k_max": 6, "beta": 1},
        "blocking": {},
    },
)
D_S, D_A = 46, 8


@pytest.fixture(scope="module")
def scenario_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("security") / "security_test.yaml"
    path.write_text(yaml.safe_dump(SCENARIO), encoding="utf-8")
    return path


def _hello(**changes: Any) -> dict[str, Any]:
    document = {
        "scenario": "security_test",
        "point": 0,
        "replicate": 0,
        "strategy": "spo",
        "predict_last": False,
        "weights": [1.0] * D_S,
    }
    return {**document, **changes}


def _request(horizon: int = 4, *, from_hold: bool = False, request_id: int = 0, **kw: Any) -> bytes:
    observation = kw.pop("observation", np.linspace(-0.1, 0.1, D_S))
    message = Request(request_id, 0, observation, horizon, from_hold, **kw)
    return protocol.encode_request(message, D_A)


# -- the bounds a scenario sets --------------------------------------------------------


def test_a_scenario_bounds_each_strategy_by_its_own_parameters(scenario_file: Path) -> None:
    bounds = scenario_bounds(load_scenario(scenario_file))
    point = bounds[0]
    assert (point.task, point.d_s, point.d_a, point.hold_ticks) == ("stack_blocks", D_S, D_A, 1)
    assert {k: (b.horizon, b.queued) for k, b in point.strategies.items()} == {
        "spo": (10, 0), "spo_pipelined": (6, 24), "blocking": (1, 0),
    }  # fmt: skip
    # the largest legal frame is a control message; the largest request is far below it
    assert largest_frame(bounds) == 4 + protocol.MAX_CONTROL_BYTES
    assert point.largest_request() == 32 + 4 * (D_S + 24 * D_A)


def test_a_rollout_is_budgeted_the_hold_and_its_settling_only_from_a_hold(
    scenario_file: Path,
) -> None:
    """The slot's step budget (``PointBounds.most_steps``): K, the queued actions, and for
    a request from a hold the hold to rest and the ticks the world settles after it
    (``hold_until_rest``); the conformance edge's request from a hold overran it without
    the settling."""
    from spo_des.sim.safe_stop import MAX_SETTLE_TICKS

    point = scenario_bounds(load_scenario(scenario_file))[0]
    observation = np.zeros(D_S)
    queued = np.zeros((3, D_A))
    assert point.most_steps(Request(0, 0, observation, 4, False)) == 4
    assert point.most_steps(Request(0, 0, observation, 4, False, queued_actions=queued)) == 7
    held = point.hold_ticks + MAX_SETTLE_TICKS
    assert point.most_steps(Request(0, 0, observation, 4, True)) == 4 + held
    assert point.most_steps(Request(0, 0, observation, 4, True, from_rest=True)) == 4


def test_every_built_in_strategy_asks_within_the_bounds_it_declares(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """DES episodes of every kind, on a jittery link with outages (pipelined SPO queues
    more then): no request the DES cloud is asked for exceeds its strategy's bounds."""
    from helpers import run, scenario

    import spo_des.sim.cloud as cloud
    from spo_des.live.session import strategy_bounds

    asked: list[tuple[int, int]] = []
    rollout_steps = cloud.rollout_steps

    def recording(policy: Any, world_model: Any, hold: Any, request: Request, **kw: Any) -> Any:
        queued = 0 if request.queued_actions is None else len(request.queued_actions)
        asked.append((request.horizon, queued))
        return rollout_steps(policy, world_model, hold, request, **kw)

    monkeypatch.setattr(cloud, "rollout_steps", recording)
    document = {
        "task": "stack_blocks",
        "control": {"rate_hz": 50, "max_steps": 150, "time_limit_s": 4},
        "network": {"rtt_ms": 60, "jitter_ms": 20, "distribution": "normal"},
        "outages": {"mode": "buffer", "sources": [{"kind": "poisson", "rate_hz": 1.0,
                                                   "duration_ms": 100}]},
        "cloud": {"base_ms": 2.0, "per_step_ms": 0.5},
        "edge": {"epsilon_base": 1e9},
        "strategies": {
            "blocking": {}, "t1sc": {}, "nftc": {"k": 6}, "open_loop_chunk": {"k": 5},
            "spo": {"k_min": 2, "k_max": 8}, "spo_uncertain": {"k_min": 2, "k_max": 7},
            "spo_pipelined": {"k_min": 2, "k_max": 4},
            "async_threshold": {"actions_per_chunk": 8}, "temporal_ensemble": {"k": 6},
            "frozen_prefix_blend": {"k": 8, "s": 4},
        },
        "replicates": 1,
    }  # fmt: skip
    scn = scenario(document)
    most = {}
    for spec in scn.strategies:
        asked.clear()
        run(scn, spec.label)
        bound = strategy_bounds(spec)
        most[spec.label] = (max(h for h, _ in asked), max(q for _, q in asked))
        assert most[spec.label][0] <= bound.horizon and most[spec.label][1] <= bound.queued
    assert most["spo_pipelined"][1] > 0  # the prefetch queued actions, within its bound
    assert most["spo"][0] == 8 and most["blocking"] == (1, 0)
    assert most["spo_uncertain"][0] == 7  # the oracle's spread is 0: K_max once it has one


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"weights": [1.0] * 3}, "hello: weights has 3 values; task stack_blocks has d_s = 46"),
        ({"scenario": "other"}, "hello: scenario 'other'; this server serves 'security_test'"),
        ({"point": 3}, "hello: point 3; security_test has points 0"),
        ({"point": True}, "hello: point True is not an integer from 0 to 2147483647"),
        ({"strategy": "nftc"}, "hello: strategy 'nftc'; point 0 runs blocking, spo, spo_pipelined"),
        ({"replicate": -1}, "hello: replicate -1 is not an integer from 0 to 2147483647"),
        ({"predict_last": 1}, "hello: predict_last 1 is not true or false"),
        ({"weights": [0.0] * D_S}, "hello: weights holds a value that is not a finite number"),
        ({"extra": 1}, "hello: unknown field 'extra'"),
    ],
)
def test_a_hello_out_of_bounds_is_refused_at_its_first_bad_field(
    scenario_file: Path, changes: dict[str, Any], message: str
) -> None:
    bounds = scenario_bounds(load_scenario(scenario_file))
    with pytest.raises(Refused) as refused:
        check_hello(_hello(**changes), "security_test", bounds)
    assert str(refused.value).startswith(message)


def _header(frame: bytes, **fields: int) -> bytes:
    """``frame`` with header fields rewritten (offsets of docs/live.md's table)."""
    offsets = {"flags": (3, "B"), "horizon": (8, "H"), "queued": (10, "H"), "d_s": (12, "H"),
               "d_a": (14, "H")}  # fmt: skip
    out = bytearray(frame)
    for name, value in fields.items():
        offset, code = offsets[name]
        out[offset : offset + np.dtype(code).itemsize] = np.array(value, f"<{code}").tobytes()
    return bytes(out)


@pytest.mark.parametrize(
    ("frame", "message"),
    [
        (_header(_request(), horizon=65535), "request: horizon 65535; spo asks for 1 to 10 here"),
        (_header(_request(), horizon=0), "request: horizon 0; spo asks for 1 to 10 here"),
        (_header(_request(), queued=1), "request: 1 queued actions; spo sends at most 0"),
        (_header(_request(), d_s=45), "request: d_s 45; task stack_blocks has d_s = 46"),
        (_header(_request(), d_a=7), "request: d_a 7; task stack_blocks has d_a = 8"),
        (_header(_request(), flags=32), "request: flags 0x20 set a bit"),
        (_header(_request(), flags=16), "request: flags 0x10 mark a pulled observation; spo does"),
        (_request()[:-4], "request: a 212-byte frame, its header says 216"),
        (_request(observation=np.full(D_S, np.nan)), "request: the observation holds a value"),
        # every field out of bounds: the first, the horizon, is the one named
        (_header(_request(), horizon=65535, queued=65535, d_s=65535), "request: horizon 65535"),
    ],
)
def test_a_request_out_of_bounds_is_refused_at_its_first_bad_field(
    scenario_file: Path, frame: bytes, message: str
) -> None:
    point = scenario_bounds(load_scenario(scenario_file))[0]
    with pytest.raises(Refused) as refused:
        check_request(frame, point, "spo")
    assert str(refused.value).startswith(message)
    legal = check_request(_request(10), point, "spo")
    assert legal.horizon == 10


def test_a_hold_from_a_joint_faster_than_any_arm_is_refused_under_a_jerk_limited_stop(
    scenario_file: Path,
) -> None:
    """Its hold's length grows with the speed (10,000 ticks at most): refused before."""
    scenario = load_scenario(scenario_file, ["edge.safe_stop=jerk_limited"])
    point = scenario_bounds(scenario)[0]
    assert point.hold_ticks == 351  # the default limits, from MAX_JOINT_SPEED_RAD_S
    fast = np.zeros(D_S)
    fast[point.joint_vel] = 1e6
    with pytest.raises(Refused, match="a joint at 1e\\+06 rad/s"):
        check_request(_request(4, from_hold=True, observation=fast), point, "spo")
    check_request(_request(4, from_hold=False, observation=fast), point, "spo")  # no hold
    fast[point.joint_vel] = MAX_JOINT_SPEED_RAD_S
    check_request(_request(4, from_hold=True, observation=fast), point, "spo")


# -- a real server: what reaches a slot -------------------------------------------------


class Running:
    """A real server in a thread, and edge sockets to it."""

    def __init__(self, scenario: Any, keys: Any = None) -> None:
        self.server = Server(scenario, "tcp://127.0.0.1:*", keys=keys)
        self.server.start()
        self.thread = threading.Thread(target=self.server.run)
        self.thread.start()
        self.context: zmq.Context[Any] = zmq.Context()
        self.sockets: list[zmq.Socket[Any]] = []

    def edge(self) -> zmq.Socket[Any]:
        socket = self.context.socket(zmq.DEALER)
        socket.setsockopt(zmq.LINGER, 0)
        socket.connect(self.server.endpoint)
        self.sockets.append(socket)
        return socket

    def stop(self) -> None:
        self.server.stopping.set()
        self.thread.join()
        for socket in self.sockets:
            socket.close(0)
        self.context.term()


@pytest.fixture
def running(scenario_file: Path) -> Iterator[Running]:
    served = Running(load_scenario(scenario_file))
    yield served
    served.stop()


def _ask(socket: zmq.Socket[Any], *frames: bytes) -> tuple[int, Any]:
    """Send one message; its answer's type and document (or the decoded reply)."""
    socket.send_multipart(list(frames))
    assert socket.poll(WAIT_MS), "the server did not answer within 30 s"
    answer = socket.recv()
    kind = protocol.message_type(answer)
    if kind == protocol.REPLY:
        return kind, protocol.decode_reply(answer)
    return kind, protocol.decode_control(answer)


def _hello_frame(**changes: Any) -> bytes:
    return protocol.encode_control(protocol.HELLO, _hello(**changes))


def test_the_strangers_session_is_refused_and_nothing_it_sent_reaches_a_slot(
    running: Running, caplog: pytest.LogCaptureFixture
) -> None:
    """The issue's stranger: a hello with three weights, then a request of horizon
    65,535. Each is refused at its first out-of-bounds field; the server serves on."""
    stranger, edge = running.edge(), running.edge()
    with caplog.at_level(logging.WARNING, logger="spo_des.live.session"):
        assert _ask(stranger, _hello_frame(weights=[1.0, 1.0, 1.0])) == (
            protocol.ERROR,
            {"error": "hello: weights has 3 values; task stack_blocks has d_s = 46"},
        )
        assert _ask(stranger, _header(_request(), horizon=65535))[1] == {
            "error": "request: before the episode's hello"
        }
        assert _ask(stranger, _hello_frame())[0] == protocol.READY
        assert _ask(stranger, _header(_request(), horizon=65535))[1] == {
            "error": "request: horizon 65535; spo asks for 1 to 10 here"
        }
        # the refusal ended its session: the next request is before a hello again
        assert _ask(stranger, _request())[1] == {"error": "request: before the episode's hello"}
        assert _ask(edge, _hello_frame())[0] == protocol.READY
        kind, reply = _ask(edge, _request(4, request_id=7))
    assert kind == protocol.REPLY and reply.request_id == 7 and reply.actions.shape == (4, D_A)
    assert running.server.stats.served == 1  # the good edge's, and nothing of the stranger's
    assert running.server.refusals.messages == 4 and running.server.refusals.edges == 1
    refusals = [r.getMessage() for r in caplog.records if "refused edge" in r.getMessage()]
    assert len(refusals) == 1 and "weights has 3 values" in refusals[0]  # once per edge


def test_messages_an_edge_never_sends_are_refused(running: Running) -> None:
    peer = running.edge()
    assert _ask(peer, _hello_frame(), b"more")[1] == {
        "error": "a message of 2 frames; every message is one"
    }
    ready = protocol.encode_control(protocol.READY, {})
    assert _ask(peer, ready)[1] == {
        "error": "a message of type 2; an edge sends hello, request, pull or bye"
    }
    assert "not an spo-des live message" in _ask(peer, b"\x00" * 7)[1]["error"]
    deep = b"S\x01\x01\x00" + b"[" * 5000 + b"]" * 5000
    assert "not JSON" in _ask(peer, deep)[1]["error"]
    assert running.server.stats.served == 0


def test_only_a_strategy_that_pulls_sends_pulls_and_pulled_observations(
    scenario_file: Path,
) -> None:
    """A pull is its header alone, from a session whose strategy pulls; the flags that mark
    an observation for a pull come only from such a session (docs/live.md, "Pull")."""
    pulling = ["strategies.async_threshold={actions_per_chunk: 4}"]
    point = scenario_bounds(load_scenario(scenario_file, pulling))[0]
    assert point.strategies["async_threshold"].pulls and not point.strategies["spo"].pulls
    pull = protocol.encode_pull(Pull(0, 12_345))
    check_pull(pull, point, "async_threshold")
    flagged, padded = bytearray(pull), bytearray(pull)
    flagged[3], padded[31] = 2, 1
    for frame, message in [
        (pull, "pull: spo does not pull"),
        (bytes(flagged), "pull: a pull with flags 0x02; a pull sets none"),
        (bytes(padded), "pull: a pull whose padding is not zero"),
        (pull + bytes(4), "pull: a 36-byte pull, expected 32"),
    ]:
        with pytest.raises(Refused) as refused:
            check_pull(frame, point, "spo" if frame is pull else "async_threshold")
        assert str(refused.value) == message
    for kw in ({"awaits_pull": True}, {"must_go": True}):
        with pytest.raises(Refused, match="mark a pulled observation; spo does not pull"):
            check_request(_request(4, **kw), point, "spo")
        got = check_request(_request(4, **kw), point, "async_threshold")
        assert (got.awaits_pull, got.must_go) == (kw.get("awaits_pull", False), "must_go" in kw)


def test_an_edge_has_at_most_one_waiting_request_and_an_ended_session_none(
    scenario_file: Path,
) -> None:
    """A batch window of 2 s holds every request sent here in one batch: what waits and
    what is replaced does not depend on timing."""
    served = Running(load_scenario(scenario_file, ["cloud.batch_window_ms=2000"]))
    try:
        busy, leaving, other = served.edge(), served.edge(), served.edge()
        for socket in (busy, leaving, other):
            assert _ask(socket, _hello_frame())[0] == protocol.READY
        for request_id in range(3):  # every request, not only a pulled one: still one waits
            busy.send(_request(3, request_id=request_id))
        leaving.send(_request(3, request_id=9))
        leaving.send(protocol.encode_control(protocol.BYE, {}))  # its request is cancelled
        kind, reply = _ask(other, _request(2, request_id=5))
        assert kind == protocol.REPLY and reply.request_id == 5
        assert busy.poll(WAIT_MS)
        last = protocol.decode_reply(busy.recv())
    finally:
        served.stop()
    assert last.request_id == 2 and last.batch == 2  # the newest, served with `other`'s
    assert served.server.stats.replaced == 2 and served.server.stats.served == 2


def _disconnected(monitor: zmq.Socket[Any]) -> bool:
    while monitor.poll(WAIT_MS):
        if zmq.utils.monitor.recv_monitor_message(monitor)["event"] == zmq.EVENT_DISCONNECTED:
            return True
    return False


def test_the_largest_legal_frame_is_read_and_one_byte_more_closes_its_connection(
    running: Running,
) -> None:
    largest = running.server.largest_frame
    assert running.server.router.getsockopt(zmq.MAXMSGSIZE) == largest
    padding = "x" * (protocol.MAX_CONTROL_BYTES - len(json.dumps(_hello(pad=""))))
    document = json.dumps(_hello(pad=padding)).encode()
    frame = b"S\x01\x01\x00" + document
    assert len(frame) == largest
    peer = running.edge()
    assert _ask(peer, frame)[1]["error"].startswith("hello: unknown field 'pad'")  # it was read
    monitor = peer.get_monitor_socket(zmq.EVENT_DISCONNECTED)
    peer.send(frame[:-2] + b' "}')  # one byte more
    assert _disconnected(monitor)  # ZeroMQ closed it before the server saw a byte
    peer.disable_monitor()
    monitor.close(0)
    assert running.server.refusals.messages == 1
