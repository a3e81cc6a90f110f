"""A live edge written from docs/live.md ("Wire format") alone, against a real `spo-des serve`.

This file is what a robot team writing its own edge (C++, ROS 2) would write: it uses
pyzmq, `struct` and numpy and nothing of spo_des. It starts `spo-des serve` as a
process, runs the requests of short episodes of three strategies (spo, pipelined spo
with queued actions and the state after the last action, blocking), and checks every
reply's size and content against the doc. Nothing here asserts a time.
"""

from __future__ import annotations

import itertools
import json
import struct
import subprocess
import sys
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import zmq

WAIT_MS = 30_000  # the longest an answer may take on a loaded machine, never a measure
START_S = 300  # the longest `spo-des serve` may take to load its models, never a measure
D_S, D_A = 46, 8  # stack_blocks (docs/tasks.md); d_a is 8 for every task

# the doc's message types, flags and header layouts
HELLO, READY, REQUEST, REPLY, BYE, ERROR, PULL = 1, 2, 3, 4, 5, 6, 7
FROM_HOLD, ROLLOUT, AWAITS_PULL, MUST_GO = 1, 2, 4, 16
POST_STATE = 1
CONTROL = struct.Struct("<cBBB")
REQUEST_HEADER = struct.Struct("<cBBBIHHHHqii")
REPLY_HEADER = struct.Struct("<cBBBIHHHHIIH6x")
PULL_HEADER = struct.Struct("<cBBBq20x")

SCENARIO = """\
name: conformance
task: stack_blocks
control: {rate_hz: 50, max_steps: 600, time_limit_s: 2}
network: {uplink: delay 20ms 5ms, downlink: delay 20ms 5ms}
model: {kind: oracle}
edge: {epsilon_base: 20}
strategies:
  spo: {k_min: 2, k_max: 10, beta: 1}
  spo_pipelined: {k_min: 2, k_max: 6, beta: 1}
  blocking: {}
  async_threshold: {actions_per_chunk: 4}
seed: 0
replicates: 1
"""


@pytest.fixture(scope="module")
def address(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    """`spo-des serve` on a free loopback port, stopped at the end."""
    path = tmp_path_factory.mktemp("conformance") / "conformance.yaml"
    path.write_text(SCENARIO, encoding="utf-8")
    command = [sys.executable, "-m", "spo_des.cli", "serve", str(path), "--bind",
               "tcp://127.0.0.1:*"]  # fmt: skip
    server = subprocess.Popen(command, stdout=subprocess.PIPE, text=True)
    stdout = server.stdout
    assert stdout is not None
    serving: list[str] = []

    def read() -> None:  # in a thread, so that a server that never serves is not waited on
        serving.extend(itertools.islice((x for x in stdout if x.startswith("serving ")), 1))

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    try:
        reader.join(START_S)  # returns at the address, or when the server exits
        assert serving, f"`spo-des serve` printed no address (exit status {server.poll()})"
        yield serving[0].rsplit(" on ", 1)[1].strip()
    finally:
        server.terminate()
    assert server.wait(timeout=60) == 0


class Edge:
    """One DEALER socket to the server, speaking the documented frames."""

    def __init__(self, address: str) -> None:
        self.context: zmq.Context[Any] = zmq.Context()
        self.socket = self.context.socket(zmq.DEALER)
        self.socket.setsockopt(zmq.LINGER, 0)
        self.socket.connect(address)

    def control(self, kind: int, document: dict[str, Any]) -> None:
        self.socket.send(CONTROL.pack(b"S", 1, kind, 0) + json.dumps(document).encode())

    def request(
        self, request_id: int, horizon: int, observation: np.ndarray, *, flags: int = ROLLOUT,
        queued: np.ndarray | None = None, label: int = 0,
    ) -> bytes:  # fmt: skip
        rows = np.zeros((0, D_A)) if queued is None else queued
        header = REQUEST_HEADER.pack(b"S", 1, REQUEST, flags, request_id, horizon, len(rows),
                                     D_S, D_A, 123_456, -1, label)  # fmt: skip
        frame = header + observation.astype("<f4").tobytes() + rows.astype("<f4").tobytes()
        assert len(frame) == 32 + 4 * (D_S + len(rows) * D_A)
        self.socket.send(frame)
        return frame

    def pull(self) -> None:
        frame = PULL_HEADER.pack(b"S", 1, PULL, 0, 654_321)
        assert len(frame) == 32
        self.socket.send(frame)

    def answer(self) -> bytes:
        assert self.socket.poll(WAIT_MS), "the server did not answer within 30 s"
        return self.socket.recv()

    def document(self, kind: int) -> dict[str, Any]:
        frame = self.answer()
        assert CONTROL.unpack_from(frame) == (b"S", 1, kind, 0), frame[:4]
        return json.loads(frame[4:].decode())

    def reply(self) -> dict[str, Any]:
        """A reply, checked against the doc's layout; its fields and arrays."""
        frame = self.answer()
        magic, version, kind, flags, request_id, k, n_s, d_s, d_a, service, queue, batch = (
            REPLY_HEADER.unpack_from(frame)
        )
        assert (magic, version, kind, d_s, d_a, frame[26:32]) == (b"S", 1, REPLY, D_S, D_A,
                                                                   bytes(6))  # fmt: skip
        assert n_s == k + (1 if flags & POST_STATE else 0)
        assert len(frame) == 32 + 4 * (n_s * d_s + k * d_a)
        body = np.frombuffer(frame, dtype="<f4", offset=32)
        states = body[: n_s * d_s].reshape(n_s, d_s)
        actions = body[n_s * d_s :].reshape(k, d_a)
        assert np.isfinite(states).all() and np.isfinite(actions).all()
        assert batch == 1 and service > 0
        return {"id": request_id, "flags": flags, "k": k, "states": states, "actions": actions,
                "queue_us": queue}  # fmt: skip

    def close(self) -> None:
        self.socket.close(0)
        self.context.term()


def _hello(strategy: str, predict_last: bool = False) -> dict[str, Any]:
    return {"scenario": "conformance", "point": 0, "replicate": 0, "strategy": strategy,
            "predict_last": predict_last, "weights": [1.0] * D_S}  # fmt: skip


def _observation(rng: np.random.Generator) -> np.ndarray:
    return rng.normal(scale=0.05, size=D_S)


def test_a_session_of_spo_requests_gets_the_documented_replies(address: str) -> None:
    rng = np.random.default_rng(0)
    edge = Edge(address)
    try:
        edge.request(0, 2, _observation(rng))
        assert edge.document(ERROR) == {"error": "request: before the episode's hello"}
        edge.control(HELLO, _hello("spo"))
        assert edge.document(READY) == {"servers": 1}
        for request_id, horizon in enumerate([2, 3, 4, 5, 6, 7, 8, 9, 10, 5], start=1):
            observation = _observation(rng)
            edge.request(request_id, horizon, observation)
            reply = edge.reply()
            assert (reply["id"], reply["k"], reply["flags"]) == (request_id, horizon, 0)
            # a plain request's chunk starts at the observation itself (as float32)
            np.testing.assert_array_equal(reply["states"][0], observation.astype("<f4"))
        edge.request(20, 4, _observation(rng), flags=ROLLOUT | FROM_HOLD)  # from a hold
        reply = edge.reply()
        assert (reply["id"], reply["k"], reply["states"].shape) == (20, 4, (4, D_S))
        edge.request(21, 11, _observation(rng))  # above spo's K_max: the session ends
        assert edge.document(ERROR) == {"error": "request: horizon 11; spo asks for 1 to 10 here"}
        edge.request(22, 2, _observation(rng))
        assert edge.document(ERROR) == {"error": "request: before the episode's hello"}
        edge.control(HELLO, _hello("spo"))
        assert edge.document(READY) == {"servers": 1}
        edge.control(BYE, {})  # no answer; the next hello opens the next episode
        edge.control(HELLO, _hello("blocking"))
        assert edge.document(READY) == {"servers": 1}
    finally:
        edge.close()


def test_a_prefetch_with_queued_actions_and_the_state_after_the_last_action(
    address: str,
) -> None:
    rng = np.random.default_rng(1)
    edge = Edge(address)
    try:
        edge.control(HELLO, _hello("spo_pipelined", predict_last=True))
        assert edge.document(READY) == {"servers": 1}
        observation = _observation(rng)
        edge.request(1, 4, observation)
        first = edge.reply()
        assert first["flags"] == POST_STATE and first["states"].shape == (5, D_S)
        np.testing.assert_array_equal(first["states"][0], observation.astype("<f4"))
        # queue the chunk's first three actions: the next chunk starts after them
        edge.request(2, 6, observation, queued=first["actions"][:3].astype(np.float64))
        second = edge.reply()
        assert (second["id"], second["k"], second["states"].shape) == (2, 6, (7, D_S))
        np.testing.assert_allclose(second["states"][0], first["states"][3], atol=1e-5)
        edge.request(3, 6, observation, queued=np.zeros((25, D_A)))  # above 4 * K_max
        assert edge.document(ERROR) == {
            "error": "request: 25 queued actions; spo_pipelined sends at most 24"
        }
    finally:
        edge.close()


def test_a_blocking_request_gets_one_action_for_the_observation_itself(address: str) -> None:
    rng = np.random.default_rng(2)
    edge = Edge(address)
    try:
        edge.control(HELLO, _hello("blocking"))
        assert edge.document(READY) == {"servers": 1}
        for request_id in range(3):
            observation = _observation(rng)
            edge.request(request_id, 1, observation, flags=0)  # no rollout flag
            reply = edge.reply()
            assert (reply["id"], reply["k"], reply["states"].shape) == (request_id, 1, (1, D_S))
            np.testing.assert_array_equal(reply["states"][0], observation.astype("<f4"))
        edge.control(BYE, {})
    finally:
        edge.close()


def test_observations_that_await_a_pull_are_served_one_per_pull(address: str) -> None:
    """The documented one-place queue: a newer observation replaces the waiting one, a pull
    serves what waits (or the next one that comes), an observation of a timestep already
    served is dropped unless it must go. One socket keeps the order, so every reply is the
    next frame."""
    rng = np.random.default_rng(3)
    edge = Edge(address)
    pulled = ROLLOUT | AWAITS_PULL
    try:
        edge.control(HELLO, _hello("spo"))
        assert edge.document(READY) == {"servers": 1}
        edge.pull()  # spo does not pull: the session ends
        assert edge.document(ERROR) == {"error": "pull: spo does not pull"}
        edge.control(HELLO, _hello("spo"))
        assert edge.document(READY) == {"servers": 1}
        edge.request(1, 4, _observation(rng), flags=pulled)
        assert edge.document(ERROR) == {
            "error": "request: flags 0x06 mark a pulled observation; spo does not pull"
        }
        edge.control(HELLO, _hello("async_threshold"))
        assert edge.document(READY) == {"servers": 1}
        edge.request(1, 4, _observation(rng), flags=pulled | MUST_GO, label=0)
        latest = _observation(rng)
        edge.request(2, 4, latest, flags=pulled, label=0)  # takes 1's place
        edge.pull()
        reply = edge.reply()
        assert (reply["id"], reply["k"]) == (2, 4)
        np.testing.assert_array_equal(reply["states"][0], latest.astype("<f4"))
        edge.pull()  # waits at the server for the next observation
        edge.request(3, 4, _observation(rng), flags=pulled, label=0)  # timestep 0 served: dropped
        edge.request(4, 4, _observation(rng), flags=pulled | MUST_GO, label=0)  # must go
        assert edge.reply()["id"] == 4
        edge.pull()
        edge.pull()  # a second pull while one waits asks for nothing more: one is served
        edge.request(5, 4, _observation(rng), flags=pulled, label=1)
        edge.request(6, 4, _observation(rng), flags=pulled, label=2)  # waits for a pull
        edge.request(7, 4, _observation(rng), flags=pulled, label=3)  # takes 6's place
        assert edge.reply()["id"] == 5  # (two pulls would have served 6 as well)
        edge.pull()  # after the reply, as an edge pulls: nothing else waits for a slot
        assert edge.reply()["id"] == 7
        frame = bytearray(PULL_HEADER.pack(b"S", 1, PULL, 0, 0))
        frame[3] = 1
        edge.socket.send(bytes(frame))
        assert edge.document(ERROR) == {"error": "pull: a pull with flags 0x01; a pull sets none"}
    finally:
        edge.close()


def test_this_file_uses_nothing_of_spo_des() -> None:
    source = Path(__file__).read_text(encoding="utf-8")
    imports = [line for line in source.splitlines() if line.startswith(("import ", "from "))]
    assert not any("spo_des" in line for line in imports)
